//! Dataset statistics, plots and reports, read from a dataset's files (either layout), and
//! the renderings `snowkey render` draws (event frames, x-y-t views, sample sheets).
//!
//! [`compute`] reads a dataset and returns [`DatasetStats`]; [`write_report`] writes
//! `stats.json`, `samples.csv`, `summary.csv`, `plots/*.png`, `contact_sheet.png`,
//! `report.md` and a self-contained `report.html` into a folder (atomically).

pub mod bands;
pub mod compute;
pub mod h5events;
pub mod layout;
pub mod lighting;
pub mod meta;
pub mod output;
pub mod plots;
pub mod report;
pub mod summary;
pub mod viz;

pub use compute::{compute, compute_with_progress, DatasetStats, SampleStats};
pub use layout::{scan, DatasetIndex, Layout, SampleFiles};
pub use output::write_report;
pub use summary::{Dist, Summary};

use std::path::{Path, PathBuf};
use thiserror::Error;

/// Errors of statistics, reports and renderings.
#[derive(Debug, Error)]
pub enum StatsError {
    #[error("{root}: not a dataset in the EVSnow or the DSEC-like layout:\n  {}", problems.join("\n  "))]
    NotADataset {
        root: PathBuf,
        problems: Vec<String>,
    },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: cannot read image: {message}")]
    Image { path: PathBuf, message: String },
    #[error("{path}: HDF5 object `{object}`: {message}")]
    Hdf5 {
        path: PathBuf,
        object: String,
        message: String,
    },
    #[error("{path}: key `{key}`: {message}")]
    Meta {
        path: PathBuf,
        key: String,
        message: String,
    },
    #[error("{path}: {message}")]
    Format { path: PathBuf, message: String },
    #[error("{path}: cannot draw plot: {message}")]
    Plot { path: PathBuf, message: String },
    #[error(transparent)]
    Events(#[from] crate::io::IoError),
    #[error("{what}: {message}")]
    Input { what: String, message: String },
}

impl StatsError {
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        StatsError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
    pub fn meta(path: &Path, key: &str, message: impl Into<String>) -> Self {
        StatsError::Meta {
            path: path.to_path_buf(),
            key: key.into(),
            message: message.into(),
        }
    }
    pub fn format(path: &Path, message: impl Into<String>) -> Self {
        StatsError::Format {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }
}

/// Decode an image file (PNG), with the image crate's default allocation limits.
pub fn read_image(path: &Path) -> Result<image::DynamicImage, StatsError> {
    let err = |m: String| StatsError::Image {
        path: path.to_path_buf(),
        message: m,
    };
    image::ImageReader::open(path)
        .map_err(|e| StatsError::io(path, e))?
        .with_guessed_format()
        .map_err(|e| StatsError::io(path, e))?
        .decode()
        .map_err(|e| err(e.to_string()))
}

/// Decode an image as 8-bit RGB. 16-bit or grey images are converted.
pub fn read_rgb(path: &Path) -> Result<image::RgbImage, StatsError> {
    Ok(read_image(path)?.into_rgb8())
}

/// Encode an RGB image as PNG bytes.
pub fn png_bytes(img: &image::RgbImage) -> Result<Vec<u8>, image::ImageError> {
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png)?;
    Ok(out.into_inner())
}

/// Write bytes to `path` through a temporary file in the same folder, renamed on success.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), StatsError> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let mut tmp = tempfile::NamedTempFile::new_in(dir).map_err(|e| StatsError::io(path, e))?;
    std::io::Write::write_all(&mut tmp, bytes).map_err(|e| StatsError::io(path, e))?;
    tmp.persist(path)
        .map_err(|e| StatsError::io(path, e.error))?;
    Ok(())
}

/// Save an RGB image as PNG, atomically.
pub fn save_png(path: &Path, img: &image::RgbImage) -> Result<(), StatsError> {
    let bytes = png_bytes(img).map_err(|e| StatsError::Image {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    write_atomic(path, &bytes)
}
