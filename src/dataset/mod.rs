//! Output layouts of a dataset: EVSnow (default) and DSEC-like; EVSnow's voxel grid; the
//! per-sample `meta/<name>.json`; atomic sample writes.

pub mod meta;
pub mod npy;
pub mod sample;
pub mod voxel;

pub use meta::SampleMeta;
pub use sample::{sha256_file, SampleStage};
pub use voxel::evsnow_voxel;

use std::path::{Path, PathBuf};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum DatasetError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: expected output file is missing (a stage did not write it)")]
    Missing { path: PathBuf },
    #[error("{path}: {message}")]
    Invalid { path: PathBuf, message: String },
}

impl DatasetError {
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        DatasetError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// File names of one sample in the EVSnow layout (relative to the sequence folder).
pub mod evsnow {
    pub fn masked(name: &str) -> String {
        format!("masked_images/{name}.png")
    }
    pub fn gt(name: &str) -> String {
        format!("gt_images/{name}.png")
    }
    pub fn mask(name: &str) -> String {
        format!("mask/{name}.png")
    }
    pub fn haze(name: &str) -> String {
        format!("haze_images/{name}.png")
    }
    pub fn events(name: &str) -> String {
        format!("events/events_{name}.h5")
    }
    pub fn voxel(name: &str) -> String {
        format!("voxel/events_{name}.npy")
    }
    pub fn depth(name: &str) -> String {
        format!("depth/{name}.exr")
    }
    pub fn meta(name: &str) -> String {
        format!("meta/{name}.json")
    }
}
