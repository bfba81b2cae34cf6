//! The font that plots draw their text with: DejaVu Sans (`assets/fonts/DejaVuSans.ttf`,
//! Bitstream Vera licence with public-domain DejaVu changes, `assets/fonts/LICENSE-DejaVu.txt`),
//! compiled into the binary and registered with plotters' `ab_glyph` backend as `sans-serif`.
//!
//! Bundled rather than found on the system so that PNGs carry their titles, axis labels and
//! legends on any machine, with no font library (fontconfig, freetype) to install. The SVG
//! backend needs it too: plotters lays out every text (the label areas, the legend box) with
//! the registered font's metrics, and fails with `FontUnavailable` without one.

use std::sync::OnceLock;

/// The TTF file's bytes.
pub const DEJAVU_SANS: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");

/// Registers the bundled font as plotters' `sans-serif` (once per process; later calls
/// return the first call's outcome). Call before drawing any text.
pub fn register() -> anyhow::Result<()> {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok = *DONE.get_or_init(|| plotters::style::register_font("sans-serif", plotters::style::FontStyle::Normal, DEJAVU_SANS).is_ok());
    if ok { Ok(()) } else { Err(anyhow::anyhow!("the bundled font assets/fonts/DejaVuSans.ttf does not parse as a TrueType font")) }
}

#[cfg(test)]
mod tests {
    use plotters::style::{FontDesc, FontFamily, FontStyle};

    #[test]
    fn the_bundled_font_registers_and_lays_out_text() {
        super::register().unwrap();
        super::register().unwrap();
        let f = FontDesc::new(FontFamily::SansSerif, 20.0, FontStyle::Normal);
        let (w, h) = f.box_size("t [s] φx").unwrap();
        assert!(w > 40 && h > 10, "{w} x {h}");
        // Wider text, wider box: the metrics are the font's, not a placeholder's.
        assert!(f.box_size("t [s] φx and more").unwrap().0 > w + 40);
    }
}
