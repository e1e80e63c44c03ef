//! Drawings: SVG structure, decodable PNG/GIF that show the body, output by extension.

use coadapt_env::{EnvKind, random_policy, render, rollout};

/// Colours of the torso and the two legs (render's palette).
const BODY: [[u8; 3]; 3] = [[55, 70, 90], [208, 140, 70], [80, 140, 195]];

fn cheetah_rollout(steps: usize) -> coadapt_env::Rollout {
    let mut env = EnvKind::HalfCheetah.build_with(&[1.2; 6]).unwrap();
    rollout(env.as_mut(), 1, steps, random_policy(1)).unwrap()
}

#[test]
fn frame_svg_draws_every_capsule_over_the_ground() {
    let mut env = EnvKind::Walker2d.build();
    env.reset(0);
    let frame = env.frame();
    assert_eq!(frame.capsules.len(), 7);
    let svg = render::frame_svg(&frame, "walker <1>");
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    assert_eq!(svg.matches(r#"stroke-linecap="round""#).count(), 7);
    assert!(svg.contains(">0 m</text>") && svg.contains("walker &lt;1&gt;"));
}

#[test]
fn rollout_svg_animates_each_capsule_and_the_camera() {
    let run = cheetah_rollout(60);
    let svg = render::rollout_svg(&run).unwrap();
    assert_eq!(svg.matches("<animate ").count(), 8 * 4, "torso, head and six limbs");
    assert_eq!(svg.matches("<animateTransform").count(), 1);
    // 61 frames at 60.6 fps shown at 30 fps: every 2nd frame, 31 values per attribute.
    let values = svg.split("values=\"").nth(2).unwrap().split('"').next().unwrap();
    assert_eq!(values.split(';').count(), 31);
    assert!(svg.contains(&format!("distance {:.2} m", run.distance())));
}

#[test]
fn gif_has_one_frame_per_shown_step_and_shows_the_body() {
    let run = cheetah_rollout(40);
    let bytes = render::rollout_gif(&run).unwrap();
    let mut options = gif::DecodeOptions::new();
    options.set_color_output(gif::ColorOutput::Indexed);
    let mut decoder = options.read_info(&bytes[..]).unwrap();
    assert_eq!((decoder.width(), decoder.height()), (480, 240));
    let palette = decoder.global_palette().unwrap().to_vec();
    let mut frames = Vec::new();
    while let Some(frame) = decoder.read_next_frame().unwrap() {
        assert_eq!(frame.delay, 5);
        frames.push(frame.buffer.to_vec());
    }
    // 41 frames, every 3rd shown at 20 fps.
    assert_eq!(frames.len(), 14);
    let body: Vec<u8> =
        (0..palette.len() / 3).filter(|&i| BODY.iter().any(|c| c[..] == palette[3 * i..3 * i + 3])).map(|i| i as u8).collect();
    assert_eq!(body.len(), 3);
    for frame in &frames {
        assert!(body.iter().all(|c| frame.contains(c)), "torso and both legs visible");
    }
    assert_ne!(frames[0], frames[13], "the body moves");
}

#[test]
fn png_frame_and_strobe_decode_and_show_the_body() {
    let mut env = EnvKind::HalfCheetah.build_with(&[1.0; 6]).unwrap();
    env.reset(0);
    let frame_png = render::frame_png(&env.frame()).unwrap();
    let strobe = render::rollout_png(&cheetah_rollout(100)).unwrap();
    for bytes in [frame_png, strobe] {
        let pixmap = tiny_skia::Pixmap::decode_png(&bytes).unwrap();
        assert!(pixmap.width() >= 640 && pixmap.height() == 320);
        for color in BODY {
            let count = pixmap.pixels().iter().filter(|p| [p.red(), p.green(), p.blue()] == color).count();
            assert!(count > 200, "{color:?} covers {count} px");
        }
    }
}

#[test]
fn output_format_follows_the_extension() {
    let dir = tempfile::tempdir().unwrap();
    let run = cheetah_rollout(10);
    for name in ["a.svg", "a.gif", "a.png"] {
        let path = dir.path().join(name);
        render::save_rollout(&path, &run).unwrap();
        assert!(std::fs::metadata(&path).unwrap().len() > 100);
    }
    let err = render::save_rollout(&dir.path().join("a.mp4"), &run).unwrap_err();
    assert!(err.to_string().contains(".svg, .gif or .png"));
    assert!(render::save_frame(&dir.path().join("a.gif"), &run.frames[0], "").is_err());
    render::save_frame(&dir.path().join("b.png"), &run.frames[0], "").unwrap();
}
