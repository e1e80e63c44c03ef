//! SVG → PNG with resvg, so the PNG shows exactly what the page shows. Text uses the Ubuntu
//! font embedded in the binary (no installed font needed); it is also the generic sans-serif,
//! so every family in [`crate::chart::FONT`] resolves to it.

use resvg::tiny_skia::{Pixmap, Transform};
use resvg::usvg::{Options, Tree};
use std::sync::OnceLock;

/// Pixels per SVG unit in the PNGs (2: sharp in documents and on high-density screens).
pub const SCALE: f32 = 2.0;

/// Why an SVG could not be rasterised.
#[derive(Debug, thiserror::Error)]
pub enum PngError {
    /// The SVG does not parse (a bug in the figure that wrote it).
    #[error("invalid SVG: {0}")]
    Svg(String),
    /// The picture has no area or is too large.
    #[error("cannot make a {0}×{1} picture")]
    Size(u32, u32),
    /// PNG encoding failed.
    #[error("PNG encoding: {0}")]
    Encode(String),
}

fn options() -> &'static Options<'static> {
    static OPTIONS: OnceLock<Options<'static>> = OnceLock::new();
    OPTIONS.get_or_init(|| {
        let mut opt = Options::default();
        let db = opt.fontdb_mut();
        db.load_font_data(epaint_default_fonts::UBUNTU_LIGHT.to_vec());
        let family = db.faces().next().and_then(|f| f.families.first()).map(|(name, _)| name.clone());
        if let Some(family) = family {
            db.set_sans_serif_family(family.clone());
            opt.font_family = family;
        }
        opt
    })
}

/// The SVG document rasterised at [`SCALE`], as PNG bytes.
pub fn svg_to_png(svg: &str) -> Result<Vec<u8>, PngError> {
    let tree = Tree::from_str(svg, options()).map_err(|e| PngError::Svg(e.to_string()))?;
    let size = tree.size();
    let (w, h) = ((size.width() * SCALE).ceil() as u32, (size.height() * SCALE).ceil() as u32);
    let mut pixmap = Pixmap::new(w, h).ok_or(PngError::Size(w, h))?;
    pixmap.fill(resvg::tiny_skia::Color::WHITE);
    resvg::render(&tree, Transform::from_scale(SCALE, SCALE), &mut pixmap.as_mut());
    pixmap.encode_png().map_err(|e| PngError::Encode(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Text is drawn with the embedded font: a picture with a caption has more dark pixels
    /// than the same picture without it.
    #[test]
    fn text_is_rendered_without_system_fonts() {
        let page = |caption: &str| {
            format!(
                r#"<svg xmlns="http://www.w3.org/2000/svg" width="200" height="60" font-family="{}"><text x="10" y="40" font-size="24">{caption}</text></svg>"#,
                crate::chart::FONT
            )
        };
        let dark = |png: &[u8]| {
            let pixmap = Pixmap::decode_png(png).unwrap();
            pixmap.pixels().iter().filter(|p| p.red() < 128).count()
        };
        let with = svg_to_png(&page("μ σ ξ 123")).unwrap();
        let without = svg_to_png(&page("")).unwrap();
        assert_eq!(dark(&without), 0);
        assert!(dark(&with) > 200, "{} dark pixels", dark(&with));
        assert!(svg_to_png("<svg").is_err());
    }
}
