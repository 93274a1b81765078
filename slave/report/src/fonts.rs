//! The font the figures draw their text with, built into the binary, so that drawing a figure
//! needs no system font, no fontconfig and no FreeType (plotters' `ab_glyph` feature).
//!
//! The font is DejaVu Sans 2.37 (`DejaVuSans.ttf`, unmodified), the face fontconfig picks for
//! `sans-serif` on Debian; its licence (Bitstream Vera and Arev licences, DejaVu changes in the
//! public domain) is `fonts/LICENSE-DejaVu.txt` in this crate.

use plotters::style::{register_font, FontStyle};
use std::sync::Once;

/// The family name every figure uses; plotters' defaults (axis labels, legends) use it too.
pub const FAMILY: &str = "sans-serif";

/// DejaVu Sans, the TrueType file itself.
pub const DEJAVU_SANS: &[u8] = include_bytes!("../fonts/DejaVuSans.ttf");

/// Registers the built-in font as [`FAMILY`] with plotters. Cheap and idempotent: every drawing
/// entry point calls it before it draws text. Bold and oblique requests fall back to this face.
pub fn register() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let ok = register_font(FAMILY, FontStyle::Normal, DEJAVU_SANS).is_ok();
        assert!(ok, "the built-in DejaVu Sans is a valid TrueType font");
    });
}

#[cfg(test)]
mod tests {
    use plotters::style::{FontDesc, FontFamily, FontStyle};

    #[test]
    fn the_built_in_font_measures_text() {
        super::register();
        let font = FontDesc::new(FontFamily::SansSerif, 20.0, FontStyle::Normal);
        let (w, h) = font.box_size("speed v [m/s]").expect("font registered");
        assert!(w > 50 && h > 5, "{w} x {h}");
    }
}
