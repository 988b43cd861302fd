//! Output layouts of a dataset: EVSnow (default) and DSEC-like; EVSnow's voxel grid; the
//! per-sample `meta/<name>.json`; atomic sample writes.

pub mod dsec;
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
    #[error(transparent)]
    Events(#[from] crate::io::IoError),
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

/// The files of one sample in the recipe's layout (paths relative to the sequence folder).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SampleNames {
    pub snowy: String,
    pub gt: String,
    pub mask: String,
    pub haze: String,
    pub depth: String,
    /// EVSnow: the per-sample events; DSEC-like: the sample's part of the sequence.
    pub events: String,
    /// EVSnow only.
    pub voxel: Option<String>,
    pub meta: String,
}

impl SampleNames {
    pub fn new(layout: crate::recipe::Layout, name: &str) -> Self {
        match layout {
            crate::recipe::Layout::Evsnow => Self {
                snowy: evsnow::masked(name),
                gt: evsnow::gt(name),
                mask: evsnow::mask(name),
                haze: evsnow::haze(name),
                depth: evsnow::depth(name),
                events: evsnow::events(name),
                voxel: Some(evsnow::voxel(name)),
                meta: evsnow::meta(name),
            },
            crate::recipe::Layout::Dsec => Self {
                snowy: dsec::snowy(name),
                gt: dsec::gt(name),
                mask: dsec::mask(name),
                haze: dsec::haze(name),
                depth: dsec::depth(name),
                events: dsec::part(name),
                voxel: None,
                meta: dsec::meta(name),
            },
        }
    }

    /// Every file but the meta.
    pub fn files(&self) -> Vec<&str> {
        let mut v = vec![
            self.snowy.as_str(),
            &self.gt,
            &self.mask,
            &self.haze,
            &self.depth,
            &self.events,
        ];
        v.extend(self.voxel.as_deref());
        v
    }
}
