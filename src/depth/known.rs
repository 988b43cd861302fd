//! The true depth of synthetic scenes: `<seq>/depth/event/NNNNNN.exr`, one f32 channel
//! `Z` in metres, in the camRect0 (target) frame, sky = `+inf`.

use super::{precomputed_for, DepthError, DepthMap, DepthSource};
use crate::io::images::{read_exr_z, Rgb};
use crate::render::{normalised_depth, DepthKind};
use std::path::{Path, PathBuf};

/// A known metric depth map, loaded and validated.
#[derive(Debug, Clone)]
pub struct KnownDepth {
    path: PathBuf,
    map: DepthMap,
}

impl KnownDepth {
    /// `<seq>/depth/event/NNNNNN.exr` for frame `index`.
    pub fn frame_path(seq: &Path, index: usize) -> PathBuf {
        seq.join("depth")
            .join("event")
            .join(format!("{index:06}.exr"))
    }

    /// Load the known depth of frame `index` of a synthetic sequence.
    pub fn open(seq: &Path, index: usize, z_far_m: f64) -> Result<Self, DepthError> {
        Self::from_file(&Self::frame_path(seq, index), z_far_m)
    }

    /// Load a metric depth EXR; NaN or negative values are errors naming the file.
    pub fn from_file(path: &Path, z_far_m: f64) -> Result<Self, DepthError> {
        let m = read_exr_z(path)?;
        let kind = DepthKind::Metric { z_far_m };
        normalised_depth(&m.data, (m.width, m.height), kind).map_err(|source| {
            DepthError::Render {
                path: path.to_path_buf(),
                source,
            }
        })?;
        Ok(Self {
            path: path.to_path_buf(),
            map: DepthMap {
                width: m.width,
                height: m.height,
                data: m.data,
                kind,
            },
        })
    }

    pub fn map(&self) -> &DepthMap {
        &self.map
    }
}

impl DepthSource for KnownDepth {
    fn depth(&self, image: &Rgb) -> Result<DepthMap, DepthError> {
        precomputed_for(&self.path, &self.map, image)
    }

    fn kind(&self) -> DepthKind {
        self.map.kind
    }

    fn describe(&self) -> String {
        format!("known {}", self.path.display())
    }
}
