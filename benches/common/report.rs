//! Criterion with its HTML report and plots on any machine. Criterion draws its plots
//! through plotters, which in this build has no system-font backend (only `ab_glyph`,
//! enabled by snowkey's own plots): it knows only the fonts registered with it, so the
//! first plot panicked with `FontUnavailable`, installed fonts or not (issue 20). Register
//! snowkey's bundled DejaVu as `sans-serif` first.

#![allow(dead_code)]

use criterion::Criterion;

/// `Criterion::default()` once the bundled font is registered.
pub fn criterion() -> Criterion {
    snowkey::stats::plots::ensure_font().expect("registering the bundled DejaVu font");
    Criterion::default()
}
