//! SVG output: one frame, or a rollout animated with SMIL (plays in any browser).

use super::{RenderError, Rgb, Shape, View, body_segments, caption, frame_shapes, ground_shapes, playback, rollout_caption};
use crate::{Frame, Rollout};
use std::fmt::Write;

const WIDTH: u32 = 640;
const HEIGHT: u32 = 320;
/// Playback rate of animations (frames per second of simulated time).
const FPS: f32 = 30.0;

/// One frame as a standalone SVG, the camera on the torso, `title` as caption.
pub fn frame_svg(frame: &Frame, title: &str) -> String {
    let view = View::fit(std::slice::from_ref(frame), WIDTH, HEIGHT);
    let mut shapes = frame_shapes(&view, frame, 0.0);
    shapes.push(caption(title.to_string()));
    let mut out = header(&view);
    shapes.iter().for_each(|s| shape(&mut out, s));
    out.push_str("</svg>\n");
    out
}

/// A rollout as an animated SVG: the camera follows the torso over the ground and its metre
/// marks; the caption gives the distance covered and the return.
pub fn rollout_svg(rollout: &Rollout) -> Result<String, RenderError> {
    let first = rollout.frames.first().ok_or(RenderError::NoFrames)?;
    let view = View::fit(&rollout.frames, WIDTH, HEIGHT);
    let (frames, period) = playback(&rollout.frames, rollout.dt, FPS);
    let dur = format!("{:.3}s", frames.len() as f32 * period);
    // The world is drawn once around x = 0 and slid under a fixed camera.
    let (lo, hi) = frames.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), f| (lo.min(f.torso_x), hi.max(f.torso_x)));
    let half = WIDTH as f32 / (2.0 * view.scale);
    let mut out = header(&view);
    let slide: Vec<String> = frames.iter().map(|f| format!("{:.1},0", -f.torso_x * view.scale)).collect();
    writeln!(
        out,
        r#"<g><animateTransform attributeName="transform" type="translate" dur="{dur}" repeatCount="indefinite" values="{}"/>"#,
        slide.join(";")
    )
    .unwrap();
    ground_shapes(&view, 0.0, (lo - half, hi + half), first.torso_x).iter().for_each(|s| shape(&mut out, s));
    let tracks: Vec<Vec<super::Segment>> = frames.iter().map(|f| body_segments(&view, 0.0, f)).collect();
    for (i, start) in tracks[0].iter().enumerate() {
        let (x1, y1, x2, y2) = (start.a[0], start.a[1], start.b[0], start.b[1]);
        writeln!(
            out,
            r#"<line x1="{x1:.1}" y1="{y1:.1}" x2="{x2:.1}" y2="{y2:.1}" stroke="{}" stroke-width="{:.1}" stroke-linecap="round">"#,
            hex(start.color),
            start.width
        )
        .unwrap();
        let coords: [fn(&super::Segment) -> f32; 4] = [|s| s.a[0], |s| s.a[1], |s| s.b[0], |s| s.b[1]];
        for (attr, coord) in ["x1", "y1", "x2", "y2"].iter().zip(coords) {
            let values: Vec<String> = tracks.iter().map(|t| format!("{:.1}", coord(&t[i]))).collect();
            writeln!(out, r#"<animate attributeName="{attr}" dur="{dur}" repeatCount="indefinite" values="{}"/>"#, values.join(";"))
                .unwrap();
        }
        out.push_str("</line>\n");
    }
    out.push_str("</g>\n");
    shape(&mut out, &caption(rollout_caption(rollout)));
    out.push_str("</svg>\n");
    Ok(out)
}

fn header(view: &View) -> String {
    let (w, h) = (view.width, view.height);
    format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" font-family=\"sans-serif\">\n<rect width=\"{w}\" height=\"{h}\" fill=\"{}\"/>\n",
        hex(super::BACKGROUND)
    )
}

fn shape(out: &mut String, s: &Shape) {
    match s {
        Shape::Rect { x, y, w, h, color } => {
            writeln!(out, r#"<rect x="{x:.1}" y="{y:.1}" width="{w:.1}" height="{h:.1}" fill="{}"/>"#, hex(*color))
        }
        Shape::Line { a, b, width, color, round } => writeln!(
            out,
            r#"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{}" stroke-width="{width:.1}" stroke-linecap="{}"/>"#,
            a[0],
            a[1],
            b[0],
            b[1],
            hex(*color),
            if *round { "round" } else { "butt" }
        ),
        Shape::Text { at, size, text, color } => {
            writeln!(out, r#"<text x="{:.1}" y="{:.1}" font-size="{size}" fill="{}">{}</text>"#, at[0], at[1], hex(*color), escape(text))
        }
    }
    .unwrap();
}

fn hex([r, g, b]: Rgb) -> String {
    format!("#{r:02x}{g:02x}{b:02x}")
}

fn escape(text: &str) -> String {
    text.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}
