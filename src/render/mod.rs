//! The image side of a sample (spec/compositing.md §5, §7): haze, snow brightness, the
//! coverage matte and the snowy image. Pure functions over [`Rgb`] / [`Grey`] planes in
//! [0, 1] in the target frame; arithmetic in f64.

mod blur;
mod coverage;
mod frame;
mod haze;
mod snow;

pub use crate::io::images::{Grey, Rgb};
pub use blur::{gaussian_blur, gaussian_kernel};
pub use coverage::MatteStream;
pub use frame::{render_frame, FrameOutputs, FrameParams};
pub use haze::{haze, haze_pixel, normalised_depth, transmission, DepthKind, DEFAULT_Z_FAR_M};
pub use snow::{
    brightness, coverage_matte, occluded_luminance, snowy, Blend, Lighting, Matte, SnowLight,
};

use thiserror::Error;

/// Errors of the render layer: they name the map and say how to fix it. The caller adds
/// the file path (see [`RenderError::in_file`]).
#[derive(Debug, Error)]
pub enum RenderError {
    #[error("{what} is {got_w} x {got_h} but the frame is {want_w} x {want_h} (give maps in the target frame)")]
    Size {
        what: &'static str,
        got_w: usize,
        got_h: usize,
        want_w: usize,
        want_h: usize,
    },
    #[error("{what}: value {value} at pixel ({x}, {y}) is {problem} (fix or mask the map)")]
    BadValue {
        what: &'static str,
        x: usize,
        y: usize,
        value: f32,
        problem: &'static str,
    },
    #[error("parameter `{name}` = {value} is outside {range}")]
    Param {
        name: &'static str,
        value: f64,
        range: &'static str,
    },
    #[error("exposure [{t0}, {t1}] is empty: it needs t1 > t0 (µs)")]
    Exposure { t0: i64, t1: i64 },
    #[error("{path}: {source}")]
    File {
        path: std::path::PathBuf,
        source: Box<RenderError>,
    },
}

impl RenderError {
    /// Attach the file the offending map came from.
    pub fn in_file(self, path: &std::path::Path) -> Self {
        RenderError::File {
            path: path.to_path_buf(),
            source: Box::new(self),
        }
    }
}

pub(crate) fn check_size(
    what: &'static str,
    got: (usize, usize),
    want: (usize, usize),
) -> Result<(), RenderError> {
    if got != want {
        return Err(RenderError::Size {
            what,
            got_w: got.0,
            got_h: got.1,
            want_w: want.0,
            want_h: want.1,
        });
    }
    Ok(())
}

pub(crate) fn check_param(
    name: &'static str,
    value: f64,
    ok: bool,
    range: &'static str,
) -> Result<(), RenderError> {
    if !ok || value.is_nan() {
        return Err(RenderError::Param { name, value, range });
    }
    Ok(())
}
