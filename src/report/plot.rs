//! Plot helpers shared by every stage: an embedded font (the machine may
//! have no system fonts; plotters is built without them) and a perceptual
//! colour map for maps and scale bars.

use plotters::style::{FontStyle, RGBColor};
use std::sync::Once;

static FONTS: Once = Once::new();

/// Registers the embedded Ubuntu Light font as plotters' `sans-serif`
/// (normal, bold and italic). Call before drawing any text; cheap and
/// idempotent.
pub fn init_fonts() {
    FONTS.call_once(|| {
        for style in [
            FontStyle::Normal,
            FontStyle::Bold,
            FontStyle::Italic,
            FontStyle::Oblique,
        ] {
            // The font is valid TrueType bundled by the crate; failure would be a packaging bug.
            let _ = plotters::style::register_font(
                "sans-serif",
                style,
                epaint_default_fonts::UBUNTU_LIGHT,
            );
        }
    });
}

/// Viridis-like colour for `t` in [0, 1] (clamped): dark blue (0) → green →
/// yellow (1). Piecewise-linear through nine anchor colours of matplotlib's
/// viridis map.
pub fn colormap_viridis(t: f64) -> RGBColor {
    const ANCHORS: [(u8, u8, u8); 9] = [
        (68, 1, 84),
        (71, 44, 122),
        (59, 81, 139),
        (44, 113, 142),
        (33, 144, 141),
        (39, 173, 129),
        (92, 200, 99),
        (170, 220, 50),
        (253, 231, 37),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * (ANCHORS.len() - 1) as f64;
    let i = (x.floor() as usize).min(ANCHORS.len() - 2);
    let f = x - i as f64;
    let lerp = |a: u8, b: u8| (a as f64 + f * (b as f64 - a as f64)).round() as u8;
    let (a, b) = (ANCHORS[i], ANCHORS[i + 1]);
    RGBColor(lerp(a.0, b.0), lerp(a.1, b.1), lerp(a.2, b.2))
}

#[cfg(test)]
mod tests {
    use super::*;
    use plotters::prelude::*;

    #[test]
    fn colormap_hits_its_end_anchors_and_clamps() {
        assert_eq!(colormap_viridis(0.0), RGBColor(68, 1, 84));
        assert_eq!(colormap_viridis(1.0), RGBColor(253, 231, 37));
        assert_eq!(colormap_viridis(-3.0), colormap_viridis(0.0));
        assert_eq!(colormap_viridis(f64::NAN), colormap_viridis(0.0));
    }

    #[test]
    fn text_renders_with_the_embedded_font() {
        init_fonts();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.png");
        {
            let root = BitMapBackend::new(&path, (120, 40)).into_drawing_area();
            root.fill(&WHITE).unwrap();
            root.draw_text(
                "tribo 1.0",
                &("sans-serif", 16).into_font().color(&BLACK),
                (5, 10),
            )
            .unwrap();
            root.present().unwrap();
        }
        assert!(std::fs::metadata(&path).unwrap().len() > 100);
    }
}
