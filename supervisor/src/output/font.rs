//! The one font the charts draw with, built into the binary (DejaVu Sans, from the `dejavu`
//! crate, through plotters' `ab_glyph`): no fontconfig or FreeType at run time, the same glyphs
//! on every machine, and a `supervisor` that starts on a cluster node without those libraries
//! (docs/cluster.md).

use plotters::style::{register_font, FontStyle};
use std::sync::Once;

/// The family every chart names.
pub const FAMILY: &str = "sans-serif";

/// Registers the font once per process, before the first chart draws text. A font that does
/// not parse (it is ours, built in: never) leaves the charts to fail with plotters' own error.
pub fn ensure() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        for style in [FontStyle::Normal, FontStyle::Bold] {
            let bytes = match style {
                FontStyle::Bold => dejavu::sans::bold(),
                _ => dejavu::sans::regular(),
            };
            let _ = register_font(FAMILY, style, bytes);
        }
    });
}
