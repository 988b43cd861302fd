//! Image quality metrics (PSNR / SSIM) under two conventions, scoring of a prediction folder
//! against a dataset, and the paper's model-based de-snowing baseline.
//!
//! * [`Conventions::Evsnow`] follows uzh-rpg/EVSnow's `evaluate.py`: 8-bit images as float
//!   0..255, bottom 70 rows cropped, PSNR `20 log10(max(GT) / sqrt(MSE))`, SSIM from a 3-D
//!   Gaussian blur (sigma 1.5, truncate 4, mode reflect) over the whole H x W x 3 array.
//! * [`Conventions::Common`] follows scikit-image: `peak_signal_noise_ratio(data_range=255)`
//!   and `structural_similarity(gaussian_weights=True, sigma=1.5,
//!   use_sample_covariance=False, channel_axis=-1, data_range=255)`, full frame.

pub mod baseline;
pub mod predict;
pub mod psnr;
pub mod score;
pub mod ssim;

pub use psnr::psnr;
pub use score::{score_predictions, scores_csv, EvalReport, SampleScore, SplitScore};
pub use ssim::ssim;

use std::path::PathBuf;
use thiserror::Error;

/// Rows EVSnow's evaluation crops from the bottom of each image (the car's hood).
pub const EVSNOW_CROP_BOTTOM: u32 = 70;

/// Which metric conventions to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Conventions {
    /// EVSnow's `evaluate.py` (the default).
    #[default]
    Evsnow,
    /// scikit-image's `peak_signal_noise_ratio` / `structural_similarity`.
    Common,
}

impl std::str::FromStr for Conventions {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "evsnow" => Ok(Conventions::Evsnow),
            "common" => Ok(Conventions::Common),
            o => Err(format!("unknown conventions `{o}` (use evsnow or common)")),
        }
    }
}

impl std::fmt::Display for Conventions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Conventions::Evsnow => "evsnow",
            Conventions::Common => "common",
        })
    }
}

/// Errors of metrics, scoring and the baseline.
#[derive(Debug, Error)]
pub enum EvalError {
    #[error("images differ in size: prediction {pred_w} x {pred_h}, ground truth {gt_w} x {gt_h}")]
    SizeMismatch {
        pred_w: u32,
        pred_h: u32,
        gt_w: u32,
        gt_h: u32,
    },
    #[error("image of {width} x {height} is too small for the {conventions} conventions (needs at least {min_w} x {min_h})")]
    TooSmall {
        width: u32,
        height: u32,
        min_w: u32,
        min_h: u32,
        conventions: Conventions,
    },
    #[error("{path}: {message}")]
    File { path: PathBuf, message: String },
    #[error("{pred}: the prediction folder does not match the dataset {dataset}:\n  {}", problems.join("\n  "))]
    Mismatch {
        pred: PathBuf,
        dataset: PathBuf,
        problems: Vec<String>,
    },
    #[error(transparent)]
    Dataset(#[from] crate::stats::StatsError),
    #[error("{key}: {message}")]
    Parameter { key: String, message: String },
}

/// An 8-bit RGB image as float planes-interleaved H x W x 3 (the layout numpy uses).
#[derive(Debug, Clone, PartialEq)]
pub struct ImageF64 {
    pub width: usize,
    pub height: usize,
    /// Row-major, 3 channels interleaved.
    pub data: Vec<f64>,
}

impl ImageF64 {
    /// Convert an RGB image, keeping only the first `rows` rows.
    pub fn from_rgb_rows(img: &image::RgbImage, rows: u32) -> Self {
        let (w, h) = img.dimensions();
        let rows = rows.min(h);
        let n = w as usize * rows as usize * 3;
        let data = img.as_raw()[..n].iter().map(|&v| v as f64).collect();
        ImageF64 {
            width: w as usize,
            height: rows as usize,
            data,
        }
    }
}

/// Rows kept for evaluation under `conv`, or an error if the image is too small.
pub(crate) fn eval_rows(
    pred: &image::RgbImage,
    gt: &image::RgbImage,
    conv: Conventions,
) -> Result<u32, EvalError> {
    let (pw, ph) = pred.dimensions();
    let (gw, gh) = gt.dimensions();
    if (pw, ph) != (gw, gh) {
        return Err(EvalError::SizeMismatch {
            pred_w: pw,
            pred_h: ph,
            gt_w: gw,
            gt_h: gh,
        });
    }
    let (crop, min) = match conv {
        Conventions::Evsnow => (EVSNOW_CROP_BOTTOM, 1),
        Conventions::Common => (0, 11),
    };
    if gh < crop + min || gw < min {
        return Err(EvalError::TooSmall {
            width: gw,
            height: gh,
            min_w: min,
            min_h: crop + min,
            conventions: conv,
        });
    }
    Ok(gh - crop)
}
