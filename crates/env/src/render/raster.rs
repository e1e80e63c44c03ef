//! Raster output with tiny-skia: PNG of a frame, a strobe PNG of a rollout, an animated GIF.

use super::{BACKGROUND, GROUND, GROUND_LINE, INK, LIMBS, RenderError, Rgb, START, Shape, TORSO, View};
use super::{body_segments, frame_shapes, ground_shapes, playback};
use crate::{Frame, Rollout};
use tiny_skia::{Color, LineCap, Paint, PathBuilder, Pixmap, Rect, Stroke, Transform};

const PNG_SIZE: (u32, u32) = (640, 320);
const GIF_SIZE: (u32, u32) = (480, 240);
/// GIF playback rate (frames per second of simulated time); 20 fps gives exact 5 cs delays at
/// the 0.0165 s step.
const GIF_FPS: f32 = 20.0;
/// The widest strobe picture (px); longer runs are drawn at a smaller scale.
const STROBE_MAX_WIDTH: f32 = 2400.0;
/// Bodies drawn in a strobe picture.
const STROBE_GHOSTS: usize = 12;
/// Every colour a GIF frame can hold (drawn without anti-aliasing, so nothing else appears).
const PALETTE: [Rgb; 8] = [BACKGROUND, GROUND, GROUND_LINE, INK, START, TORSO, LIMBS[0], LIMBS[1]];

/// One frame as PNG bytes, the camera on the torso (no caption: raster output has no font).
pub fn frame_png(frame: &Frame) -> Result<Vec<u8>, RenderError> {
    let view = View::fit(std::slice::from_ref(frame), PNG_SIZE.0, PNG_SIZE.1);
    let mut pixmap = canvas(&view)?;
    draw(&mut pixmap, &frame_shapes(&view, frame, 0.0), true);
    pixmap.encode_png().map_err(|e| RenderError::Encode(e.to_string()))
}

/// A rollout as one PNG: the whole path with the body drawn every few frames, older bodies
/// paler, and the distance covered at the top left.
pub fn rollout_png(rollout: &Rollout) -> Result<Vec<u8>, RenderError> {
    let (first, last) = match (rollout.frames.first(), rollout.frames.last()) {
        (Some(a), Some(b)) => (a, b),
        _ => return Err(RenderError::NoFrames),
    };
    let mut view = View::fit(&rollout.frames, PNG_SIZE.0, PNG_SIZE.1);
    let (lo, hi) = rollout.frames.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), f| (lo.min(f.torso_x), hi.max(f.torso_x)));
    let body = PNG_SIZE.0 as f32 / view.scale;
    let needed = (hi - lo + body) * view.scale;
    if needed > STROBE_MAX_WIDTH {
        view.scale *= STROBE_MAX_WIDTH / needed;
    }
    view.width = needed.clamp(PNG_SIZE.0 as f32, STROBE_MAX_WIDTH) as u32;
    let cam_x = (lo + hi) / 2.0;
    let mut shapes = ground_shapes(&view, cam_x, view.visible(cam_x), first.torso_x);
    let stride = (rollout.frames.len() / STROBE_GHOSTS).max(1);
    let ghosts: Vec<&Frame> = rollout.frames.iter().step_by(stride).chain([last]).collect();
    for (k, frame) in ghosts.iter().enumerate() {
        let fade = 0.8 * (1.0 - (k + 1) as f32 / ghosts.len() as f32);
        for mut seg in body_segments(&view, cam_x, frame) {
            seg.color = mix(seg.color, BACKGROUND, fade);
            shapes.push(seg.into());
        }
    }
    shapes.push(distance_label(rollout.distance()));
    let mut pixmap = canvas(&view)?;
    draw(&mut pixmap, &shapes, true);
    pixmap.encode_png().map_err(|e| RenderError::Encode(e.to_string()))
}

/// A rollout as an animated GIF at 20 fps: the camera follows the torso, the distance from
/// the start is shown live at the top left.
pub fn rollout_gif(rollout: &Rollout) -> Result<Vec<u8>, RenderError> {
    let first = rollout.frames.first().ok_or(RenderError::NoFrames)?;
    let view = View::fit(&rollout.frames, GIF_SIZE.0, GIF_SIZE.1);
    let (frames, period) = playback(&rollout.frames, rollout.dt, GIF_FPS);
    let palette: Vec<u8> = PALETTE.iter().flatten().copied().collect();
    let mut bytes = Vec::new();
    {
        let encode = |e: gif::EncodingError| RenderError::Encode(e.to_string());
        let mut encoder = gif::Encoder::new(&mut bytes, GIF_SIZE.0 as u16, GIF_SIZE.1 as u16, &palette).map_err(encode)?;
        encoder.set_repeat(gif::Repeat::Infinite).map_err(encode)?;
        let mut pixmap = canvas(&view)?;
        for frame in frames {
            pixmap.fill(color(BACKGROUND));
            let mut shapes = frame_shapes(&view, frame, first.torso_x);
            shapes.push(distance_label(frame.torso_x - first.torso_x));
            draw(&mut pixmap, &shapes, false);
            let mut gif_frame = gif::Frame::from_indexed_pixels(GIF_SIZE.0 as u16, GIF_SIZE.1 as u16, indices(&pixmap), None);
            gif_frame.delay = (period * 100.0).round() as u16;
            encoder.write_frame(&gif_frame).map_err(encode)?;
        }
    }
    Ok(bytes)
}

fn distance_label(distance: f32) -> Shape {
    Shape::Text { at: [10.0, 24.0], size: 16.0, text: format!("{distance:.2} m"), color: INK }
}

fn canvas(view: &View) -> Result<Pixmap, RenderError> {
    let mut pixmap = Pixmap::new(view.width, view.height)
        .ok_or_else(|| RenderError::Encode(format!("bad image size {}x{}", view.width, view.height)))?;
    pixmap.fill(color(BACKGROUND));
    Ok(pixmap)
}

fn color([r, g, b]: Rgb) -> Color {
    Color::from_rgba8(r, g, b, 255)
}

/// `a` moved a fraction `t` of the way to `b`.
fn mix(a: Rgb, b: Rgb, t: f32) -> Rgb {
    std::array::from_fn(|i| (a[i] as f32 + (b[i] as f32 - a[i] as f32) * t).round() as u8)
}

/// Palette index of every pixel (exact, as GIF frames are drawn without anti-aliasing).
fn indices(pixmap: &Pixmap) -> Vec<u8> {
    pixmap.data().chunks_exact(4).map(|p| PALETTE.iter().position(|c| c[..] == p[..3]).unwrap_or(0) as u8).collect()
}

fn draw(pixmap: &mut Pixmap, shapes: &[Shape], anti_alias: bool) {
    for s in shapes {
        match s {
            Shape::Rect { x, y, w, h, color: c } => {
                if let Some(rect) = Rect::from_xywh(*x, *y, *w, *h) {
                    pixmap.fill_rect(rect, &paint(*c, anti_alias), Transform::identity(), None);
                }
            }
            Shape::Line { a, b, width, color: c, round } => {
                let cap = if *round { LineCap::Round } else { LineCap::Butt };
                stroke(pixmap, &[[*a, *b]], *width, cap, *c, anti_alias);
            }
            Shape::Text { at, size, text, color: c } => {
                let segments = seven_segment(text, *at, *size);
                stroke(pixmap, &segments, (size / 7.0).max(1.5), LineCap::Round, *c, anti_alias);
            }
        }
    }
}

fn paint(c: Rgb, anti_alias: bool) -> Paint<'static> {
    let mut paint = Paint::default();
    paint.set_color(color(c));
    paint.anti_alias = anti_alias;
    paint
}

fn stroke(pixmap: &mut Pixmap, lines: &[[[f32; 2]; 2]], width: f32, line_cap: LineCap, c: Rgb, anti_alias: bool) {
    let mut pb = PathBuilder::new();
    for [a, b] in lines {
        pb.move_to(a[0], a[1]);
        pb.line_to(b[0], b[1]);
    }
    if let Some(path) = pb.finish() {
        let stroke = Stroke { width, line_cap, ..Stroke::default() };
        pixmap.stroke_path(&path, &paint(c, anti_alias), &stroke, Transform::identity(), None);
    }
}

/// Line segments drawing `text` (digits, '.', '-', 'm'; other characters leave a gap) as a
/// seven-segment display with its baseline at `at`: raster output needs no font.
fn seven_segment(text: &str, at: [f32; 2], size: f32) -> Vec<[[f32; 2]; 2]> {
    let (w, h) = (0.5 * size, size);
    let mut out = Vec::new();
    let mut x = at[0];
    for ch in text.chars() {
        let (x0, y0) = (x, at[1] - h);
        let p = |u: f32, v: f32| [x0 + u * w, y0 + v * h];
        // Segments a..g: top, top right, bottom right, bottom, bottom left, top left, middle.
        let segs = [
            [p(0.0, 0.0), p(1.0, 0.0)],
            [p(1.0, 0.0), p(1.0, 0.5)],
            [p(1.0, 0.5), p(1.0, 1.0)],
            [p(0.0, 1.0), p(1.0, 1.0)],
            [p(0.0, 0.5), p(0.0, 1.0)],
            [p(0.0, 0.0), p(0.0, 0.5)],
            [p(0.0, 0.5), p(1.0, 0.5)],
        ];
        let mask: u8 = match ch {
            '0' => 0b0111111,
            '1' => 0b0000110,
            '2' => 0b1011011,
            '3' => 0b1001111,
            '4' => 0b1100110,
            '5' => 0b1101101,
            '6' => 0b1111101,
            '7' => 0b0000111,
            '8' => 0b1111111,
            '9' => 0b1101111,
            '-' => 0b1000000,
            _ => 0,
        };
        out.extend((0..7).filter(|i| mask >> i & 1 == 1).map(|i| segs[i]));
        let advance = match ch {
            '.' => {
                out.push([p(0.1, 1.0), p(0.1, 1.0)]);
                0.5 * w
            }
            'm' => {
                out.extend([
                    [p(0.0, 0.5), p(1.0, 0.5)],
                    [p(0.0, 0.5), p(0.0, 1.0)],
                    [p(0.5, 0.5), p(0.5, 1.0)],
                    [p(1.0, 0.5), p(1.0, 1.0)],
                ]);
                1.6 * w
            }
            _ => 1.6 * w,
        };
        x += advance;
    }
    out
}
