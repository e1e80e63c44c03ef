//! Drawing bodies and rollouts without OpenGL: SVG (static or SMIL-animated), PNG, GIF.
//!
//! Everything is drawn from [`Frame`]s: capsules as thick round-capped lines over a ground line
//! with a tick and label every metre, a start marker, and the distance covered. The body's
//! last six capsules are its limbs (back/right leg, then front/left leg); those before are the
//! torso.

mod raster;
mod svg;

use crate::{Frame, Rollout};
use std::path::Path;
use thiserror::Error;

pub use raster::{frame_png, rollout_gif, rollout_png};
pub use svg::{frame_svg, rollout_svg};

/// Why a drawing could not be written.
#[derive(Debug, Error)]
pub enum RenderError {
    /// The output extension is not one we can write.
    #[error("cannot write {path:?}: unknown extension, expected {expected}")]
    UnknownFormat {
        /// The path given.
        path: String,
        /// The extensions accepted there.
        expected: &'static str,
    },
    /// Nothing to draw.
    #[error("a rollout needs at least one frame")]
    NoFrames,
    /// The image encoder failed.
    #[error("encoding failed: {0}")]
    Encode(String),
    /// The file could not be written.
    #[error("cannot write {path:?}: {source}")]
    Io {
        /// The path given.
        path: String,
        /// The underlying error.
        source: std::io::Error,
    },
}

/// An RGB colour.
pub(crate) type Rgb = [u8; 3];

const BACKGROUND: Rgb = [250, 250, 247];
const GROUND: Rgb = [226, 232, 222];
const GROUND_LINE: Rgb = [90, 110, 90];
const INK: Rgb = [60, 60, 60];
const START: Rgb = [200, 60, 60];
const TORSO: Rgb = [55, 70, 90];
const LIMBS: [Rgb; 2] = [[208, 140, 70], [80, 140, 195]];

/// Pixel geometry of a picture: size, metres → pixels, and where the ground is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Pixels per metre.
    pub scale: f32,
    /// Height of the ground line above the image's bottom edge (px).
    pub ground: f32,
}

impl View {
    /// The largest scale at which every capsule of `frames` fits a `width` × `height` picture
    /// whose camera follows the torso.
    pub fn fit(frames: &[Frame], width: u32, height: u32) -> View {
        let ground = 0.18 * height as f32;
        let (mut top, mut half_width) = (0.5f32, 0.5f32);
        for f in frames {
            for c in &f.capsules {
                for p in [c.a, c.b] {
                    top = top.max(p[1] + c.radius);
                    half_width = half_width.max((p[0] - f.torso_x).abs() + c.radius);
                }
            }
        }
        let margin = 1.15;
        let scale = ((height as f32 - ground) / (top * margin)).min(width as f32 / (2.0 * half_width * margin));
        View { width, height, scale, ground }
    }

    /// World (x, z) → pixel (x, y) for a camera centred at `cam_x`.
    fn px(&self, cam_x: f32, p: [f32; 2]) -> [f32; 2] {
        [(p[0] - cam_x) * self.scale + self.width as f32 / 2.0, self.height as f32 - self.ground - p[1] * self.scale]
    }

    /// World x range visible with the camera at `cam_x`.
    fn visible(&self, cam_x: f32) -> (f32, f32) {
        let half = self.width as f32 / (2.0 * self.scale);
        (cam_x - half, cam_x + half)
    }
}

/// One drawing primitive, in pixels.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Shape {
    Rect { x: f32, y: f32, w: f32, h: f32, color: Rgb },
    Line { a: [f32; 2], b: [f32; 2], width: f32, color: Rgb, round: bool },
    Text { at: [f32; 2], size: f32, text: String, color: Rgb },
}

/// Colour of capsule `i` of `n`: limbs by side, the rest torso.
fn capsule_color(i: usize, n: usize) -> Rgb {
    let limbs_from = n.saturating_sub(6);
    if i < limbs_from { TORSO } else { LIMBS[(i - limbs_from) / 3 % 2] }
}

/// Ground over world x in `range`, metre ticks and labels, and the start marker, for a camera
/// at `cam_x`.
fn ground_shapes(view: &View, cam_x: f32, range: (f32, f32), start_x: f32) -> Vec<Shape> {
    let ([x_lo, y0], [x_hi, _]) = (view.px(cam_x, [range.0, 0.0]), view.px(cam_x, [range.1, 0.0]));
    let mut shapes = vec![
        Shape::Rect { x: x_lo, y: y0, w: x_hi - x_lo, h: view.height as f32 - y0, color: GROUND },
        Shape::Line { a: [x_lo, y0], b: [x_hi, y0], width: 2.0, color: GROUND_LINE, round: false },
    ];
    // Label every metre, or every 5 m when metres are too close to read.
    let every = if view.scale < 40.0 { 5 } else { 1 };
    for m in (range.0.floor() as i64)..=(range.1.ceil() as i64) {
        let x = view.px(cam_x, [m as f32, 0.0])[0];
        let long = m % every == 0;
        let depth = if long { 10.0 } else { 5.0 };
        shapes.push(Shape::Line { a: [x, y0], b: [x, y0 + depth], width: 1.5, color: GROUND_LINE, round: false });
        if long {
            shapes.push(Shape::Text { at: [x - 6.0, y0 + 24.0], size: 12.0, text: format!("{m} m"), color: INK });
        }
    }
    let sx = view.px(cam_x, [start_x, 0.0])[0];
    shapes.push(Shape::Line { a: [sx, y0], b: [sx, 0.25 * y0], width: 1.5, color: START, round: false });
    shapes
}

/// Ground and body of one frame, the camera on its torso.
fn frame_shapes(view: &View, frame: &Frame, start_x: f32) -> Vec<Shape> {
    let cam_x = frame.torso_x;
    let mut shapes = ground_shapes(view, cam_x, view.visible(cam_x), start_x);
    shapes.extend(body_segments(view, cam_x, frame).into_iter().map(Shape::from));
    shapes
}

/// One capsule in pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Segment {
    pub(crate) a: [f32; 2],
    pub(crate) b: [f32; 2],
    pub(crate) width: f32,
    pub(crate) color: Rgb,
}

impl From<Segment> for Shape {
    fn from(s: Segment) -> Shape {
        Shape::Line { a: s.a, b: s.b, width: s.width, color: s.color, round: true }
    }
}

/// The capsules of `frame` for a camera at `cam_x`.
fn body_segments(view: &View, cam_x: f32, frame: &Frame) -> Vec<Segment> {
    let n = frame.capsules.len();
    frame
        .capsules
        .iter()
        .enumerate()
        .map(|(i, c)| Segment {
            a: view.px(cam_x, c.a),
            b: view.px(cam_x, c.b),
            width: 2.0 * c.radius * view.scale,
            color: capsule_color(i, n),
        })
        .collect()
}

/// A caption line at the top left.
fn caption(text: String) -> Shape {
    Shape::Text { at: [10.0, 20.0], size: 14.0, text, color: INK }
}

fn rollout_caption(r: &Rollout) -> String {
    format!(
        "distance {:.2} m in {:.1} s, return {:.2}, design [{}]",
        r.distance(),
        r.steps() as f32 * r.dt,
        r.episode_return,
        join(&r.design)
    )
}

fn join(xi: &[f32]) -> String {
    xi.iter().map(|x| format!("{x:.2}")).collect::<Vec<_>>().join(", ")
}

/// Frames to show for a playback at about `fps`, and the resulting seconds per shown frame.
fn playback(frames: &[Frame], dt: f32, fps: f32) -> (Vec<&Frame>, f32) {
    let stride = ((1.0 / (fps * dt)).round() as usize).max(1);
    (frames.iter().step_by(stride).collect(), stride as f32 * dt)
}

fn write(path: &Path, bytes: &[u8]) -> Result<(), RenderError> {
    std::fs::write(path, bytes).map_err(|source| RenderError::Io { path: path.display().to_string(), source })
}

fn extension(path: &Path) -> String {
    path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase()
}

/// Writes one frame as `.svg` (with `title` as caption) or `.png`, chosen by the extension of
/// `path`.
pub fn save_frame(path: &Path, frame: &Frame, title: &str) -> Result<(), RenderError> {
    match extension(path).as_str() {
        "svg" => write(path, frame_svg(frame, title).as_bytes()),
        "png" => write(path, &frame_png(frame)?),
        _ => Err(RenderError::UnknownFormat { path: path.display().to_string(), expected: ".svg or .png" }),
    }
}

/// Writes a rollout as an animated `.svg`, an animated `.gif` or a strobe `.png`.
pub fn save_rollout(path: &Path, rollout: &Rollout) -> Result<(), RenderError> {
    match extension(path).as_str() {
        "svg" => write(path, rollout_svg(rollout)?.as_bytes()),
        "gif" => write(path, &rollout_gif(rollout)?),
        "png" => write(path, &rollout_png(rollout)?),
        _ => Err(RenderError::UnknownFormat { path: path.display().to_string(), expected: ".svg, .gif or .png" }),
    }
}
