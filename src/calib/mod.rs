//! Calibration: DSEC's `cam_to_cam.yaml` parsed into typed cameras and extrinsics, and the
//! infinite-depth homography between the rectified frame camera (`camRect1`, 1440 x 1080)
//! and the rectified event camera (`camRect0`, 640 x 480) of uzh-rpg/DSEC issue #25.
//!
//! Rectification of raw events through `rectify_map.h5` lives in `io::dsec`.

mod warp;
mod yaml;

pub use warp::{
    event_view_homography, events_to_frame_view, frame_view_homography, map_point, warp_bilinear,
    warp_to_event_view, warp_to_frame_view, WarpSource,
};

use nalgebra::{Matrix3, Matrix4};
use serde::Serialize;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Errors of the calibration layer; every variant names the file and the key.
#[derive(Debug, Error)]
pub enum CalibError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not valid YAML: {message}")]
    Yaml { path: PathBuf, message: String },
    #[error("{path}: missing key `{key}` (DSEC cam_to_cam.yaml layout expected)")]
    MissingKey { path: PathBuf, key: String },
    #[error("{path}: key `{key}`: {message}")]
    BadValue {
        path: PathBuf,
        key: String,
        message: String,
    },
    #[error("{path}: `{key}` is not invertible (determinant {det:e}); check the calibration")]
    Singular {
        path: PathBuf,
        key: String,
        det: f64,
    },
}

/// A pinhole camera from `intrinsics.<name>`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Camera {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    /// `(width, height)` in pixels.
    pub resolution: (u32, u32),
    /// `distortion_coeffs` of raw cameras (empty for rectified ones).
    pub distortion_coeffs: Vec<f64>,
    /// `distortion_model` of raw cameras (e.g. `radtan`).
    pub distortion_model: Option<String>,
}

impl Camera {
    /// The intrinsic matrix `K`.
    pub fn k(&self) -> Matrix3<f64> {
        Matrix3::new(
            self.fx, 0.0, self.cx, //
            0.0, self.fy, self.cy, //
            0.0, 0.0, 1.0,
        )
    }
}

/// The contents of a DSEC `cam_to_cam.yaml`.
#[derive(Debug, Clone, PartialEq)]
pub struct CamToCam {
    /// The file it was read from (for error messages).
    pub path: PathBuf,
    /// Raw event camera (left).
    pub cam0: Camera,
    /// Raw frame camera (left).
    pub cam1: Camera,
    /// Rectified event camera: the target frame.
    pub cam_rect0: Camera,
    /// Rectified frame camera.
    pub cam_rect1: Camera,
    /// `extrinsics.R_rect0`: cam0 -> camRect0 rotation.
    pub r_rect0: Matrix3<f64>,
    /// `extrinsics.R_rect1`: cam1 -> camRect1 rotation.
    pub r_rect1: Matrix3<f64>,
    /// `extrinsics.T_10`: maps cam0 points into cam1.
    pub t_10: Matrix4<f64>,
    /// `disparity_to_depth.cams_03` (event cameras), if present.
    pub q_events: Option<Matrix4<f64>>,
    /// `disparity_to_depth.cams_12` (frame cameras), if present.
    pub q_frames: Option<Matrix4<f64>>,
}

impl CamToCam {
    /// Read and validate a `cam_to_cam.yaml` (flow- or block-style matrices).
    pub fn from_file(path: &Path) -> Result<Self, CalibError> {
        let text = std::fs::read_to_string(path).map_err(|source| CalibError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_yaml_str(&text, path)
    }

    /// Parse from text; `path` only names the source in errors.
    pub fn from_yaml_str(text: &str, path: &Path) -> Result<Self, CalibError> {
        yaml::parse(text, path)
    }

    /// The rotation part `R_10` of `T_10`.
    pub fn r_10(&self) -> Matrix3<f64> {
        self.t_10.fixed_view::<3, 3>(0, 0).into_owned()
    }
}

/// Depth `Z` (metres) of a disparity `d` (pixels) through a Q matrix:
/// `Q (x, y, d, 1)^T = (X, Y, Z, W)` with `Z = Q[2][3]` and `W = Q[3][2] d + Q[3][3]`, i.e.
/// `Z = f b / d` for DSEC's Q. `None` where `W = 0` (zero disparity: infinitely far).
pub fn depth_from_disparity(q: &Matrix4<f64>, disparity: f64) -> Option<f64> {
    let w = q[(3, 2)] * disparity + q[(3, 3)];
    let z = q[(2, 3)] / w;
    (w != 0.0 && z.is_finite()).then_some(z)
}
