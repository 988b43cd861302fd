//! Depth sources for the haze model: monocular networks through ONNX Runtime ([`onnx`]),
//! DSEC's sparse disparity made dense ([`dsec_disparity`]), the true depth of synthetic
//! scenes ([`known`]), and an on-disk cache ([`cache`]).
//!
//! Call order: build a source, then call [`DepthSource::depth`] once per frame with the
//! clean image in the target frame; turn the map into `d` with
//! [`crate::render::normalised_depth`] using [`DepthMap::kind`].

pub mod cache;
pub mod dsec_disparity;
pub mod known;
pub mod onnx;
mod ortlib;
pub mod preset;

pub use cache::CachedDepth;
pub use dsec_disparity::{densify, DsecDisparityDepth, FillParams};
pub use known::KnownDepth;
pub use onnx::{OnnxDepth, OnnxOptions};
pub use ortlib::find_onnxruntime;
pub use preset::{OutputKind, Preset, PresetName};

use crate::io::images::Rgb;
use crate::io::IoError;
use crate::render::DepthKind;
use std::path::PathBuf;
use thiserror::Error;

/// A depth map in the target frame, with what its values mean.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthMap {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f32>,
    pub kind: DepthKind,
}

impl DepthMap {
    /// The normalised depth `d` of §7.
    pub fn normalised(&self) -> Result<Vec<f32>, crate::render::RenderError> {
        crate::render::normalised_depth(&self.data, (self.width, self.height), self.kind)
    }
}

/// Something that gives the depth of a frame.
pub trait DepthSource {
    /// The depth map for `image` (the clean frame in the target frame), same size.
    fn depth(&self, image: &Rgb) -> Result<DepthMap, DepthError>;
    /// A stable identity of the source's configuration (model content, preset), used as
    /// part of cache keys; `None` if the source is not worth caching.
    fn cache_identity(&self) -> Option<String> {
        None
    }
    /// What the values of [`DepthSource::depth`] mean.
    fn kind(&self) -> DepthKind;
    /// A short human-readable description (recorded in metadata).
    fn describe(&self) -> String;
}

/// Errors of depth sources; they name the file and say how to fix it.
#[derive(Debug, Error)]
pub enum DepthError {
    #[error(transparent)]
    Io(#[from] IoError),
    #[error(transparent)]
    Calib(#[from] crate::calib::CalibError),
    #[error("ONNX Runtime library not found (tried: {tried}). Install it with `pip install onnxruntime==1.31.1` (snowkey then finds it through python3), or set ORT_DYLIB_PATH=/path/to/libonnxruntime.so.<version>")]
    OrtNotFound { tried: String },
    #[error("{path}: cannot load ONNX Runtime: {message} (point ORT_DYLIB_PATH at a libonnxruntime.so >= 1.20)")]
    OrtLoad { path: PathBuf, message: String },
    #[error("{path}: {message}")]
    Model { path: PathBuf, message: String },
    #[error("{path}: inference failed: {message}")]
    Inference { path: PathBuf, message: String },
    #[error("{path}: depth map is {got_w} x {got_h} but the frame is {want_w} x {want_h}")]
    Size {
        path: PathBuf,
        got_w: usize,
        got_h: usize,
        want_w: usize,
        want_h: usize,
    },
    #[error("{path}: {source}")]
    Render {
        path: PathBuf,
        source: crate::render::RenderError,
    },
    #[error("preset: {0}")]
    Preset(String),
}

/// Bilinear resize of a single-channel plane with half-pixel centres (like
/// `cv2.resize(INTER_LINEAR)` and `F.interpolate(align_corners=False)`), edges clamped.
pub fn resize_bilinear(
    src: &[f32],
    (sw, sh): (usize, usize),
    (dw, dh): (usize, usize),
) -> Vec<f32> {
    let mut out = vec![0.0f32; dw * dh];
    if sw == 0 || sh == 0 || src.len() != sw * sh {
        return out;
    }
    let coords = |d: usize, s: usize| -> Vec<(usize, usize, f64)> {
        (0..d)
            .map(|i| {
                let x = ((i as f64 + 0.5) * s as f64 / d as f64 - 0.5).clamp(0.0, (s - 1) as f64);
                let x0 = x.floor() as usize;
                let x1 = (x0 + 1).min(s - 1);
                (x0, x1, x - x0 as f64)
            })
            .collect()
    };
    let (cx, cy) = (coords(dw, sw), coords(dh, sh));
    for (y, &(y0, y1, fy)) in cy.iter().enumerate() {
        let (r0, r1) = (&src[y0 * sw..(y0 + 1) * sw], &src[y1 * sw..(y1 + 1) * sw]);
        for (x, &(x0, x1, fx)) in cx.iter().enumerate() {
            let top = r0[x0] as f64 * (1.0 - fx) + r0[x1] as f64 * fx;
            let bot = r1[x0] as f64 * (1.0 - fx) + r1[x1] as f64 * fx;
            out[y * dw + x] = (top * (1.0 - fy) + bot * fy) as f32;
        }
    }
    out
}

/// A depth map computed ahead of time (known depth, DSEC disparity), served for an image
/// of the same size; `path` names the map's file in the error.
fn precomputed_for(
    path: &std::path::Path,
    map: &DepthMap,
    image: &Rgb,
) -> Result<DepthMap, DepthError> {
    if (map.width, map.height) != image.dims() {
        return Err(DepthError::Size {
            path: path.to_path_buf(),
            got_w: map.width,
            got_h: map.height,
            want_w: image.width,
            want_h: image.height,
        });
    }
    Ok(map.clone())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resize_identity_and_constant() {
        let src: Vec<f32> = (0..12).map(|i| i as f32).collect();
        assert_eq!(resize_bilinear(&src, (4, 3), (4, 3)), src);
        let c = resize_bilinear(&[2.0; 6], (3, 2), (7, 5));
        assert!(c.iter().all(|&v| v == 2.0));
        // Downscale by 2 of a ramp: the mean of each pair.
        let r = resize_bilinear(&[0.0, 1.0, 2.0, 3.0], (4, 1), (2, 1));
        assert_eq!(r, vec![0.5, 2.5]);
    }
}
