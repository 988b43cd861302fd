//! Run the model-based baseline over a dataset, writing predictions `eval` scores.

use super::baseline::{desnow, BaselineParams};
use super::EvalError;
use crate::events::Micros;
use crate::stats::compute::sample_events;
use crate::stats::meta::SampleMeta;
use crate::stats::{layout::scan, read_rgb, save_png, SampleFiles};
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// Options of [`desnow_dataset`].
#[derive(Debug, Clone, Default)]
pub struct DesnowOptions {
    pub params: BaselineParams,
    /// Use this contrast for every sample instead of meta `composite.contrast`.
    pub contrast_override: Option<f64>,
    /// Only this split.
    pub split: Option<String>,
    /// Replace an existing, non-empty output folder.
    pub force: bool,
}

/// Predict one sample: its snowy image undone with the events after the window start.
pub fn desnow_sample(s: &SampleFiles, opts: &DesnowOptions) -> Result<image::RgbImage, EvalError> {
    let meta = match &s.meta {
        Some(p) => SampleMeta::read(p)?,
        None => SampleMeta::default(),
    };
    let snowy = read_rgb(&s.snowy)?;
    let mut params = opts.params;
    if let Some(c) = opts.contrast_override.or(meta.contrast) {
        params.contrast = c;
    }
    let Some((le, window)) = sample_events(s, &meta)? else {
        return Ok(snowy);
    };
    let t_r = window
        .map(|w| w.0)
        .or(le.events.first_t())
        .unwrap_or(Micros(0));
    Ok(desnow(&snowy, &le.events, t_r, &params))
}

/// De-snow every sample of `dataset` into `out/<split>/<sequence>/<name>.png`. The folder is
/// built under a temporary name beside `out` and renamed when every sample succeeded.
pub fn desnow_dataset(
    dataset: &Path,
    out: &Path,
    opts: &DesnowOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Vec<PathBuf>, EvalError> {
    if !(opts.params.contrast > 0.0 && opts.params.contrast.is_finite()) {
        return Err(EvalError::Parameter {
            key: "--contrast".into(),
            message: format!("{} must be a positive number", opts.params.contrast),
        });
    }
    if opts.params.window.0 <= 0 {
        return Err(EvalError::Parameter {
            key: "--window-us".into(),
            message: "must be positive".into(),
        });
    }
    let index = scan(dataset)?;
    let samples: Vec<SampleFiles> = index
        .samples
        .into_iter()
        .filter(|s| opts.split.as_ref().is_none_or(|w| &s.split == w))
        .collect();
    if samples.is_empty() {
        return Err(EvalError::Parameter {
            key: "--split".into(),
            message: format!("{}: no samples selected", dataset.display()),
        });
    }
    let non_empty = out.is_dir()
        && std::fs::read_dir(out)
            .map(|mut d| d.next().is_some())
            .unwrap_or(false);
    if non_empty && !opts.force {
        return Err(EvalError::File {
            path: out.to_path_buf(),
            message: "exists and is not empty (pass --force to replace it)".into(),
        });
    }
    let file_err = |p: &Path, e: std::io::Error| EvalError::File {
        path: p.to_path_buf(),
        message: e.to_string(),
    };
    let parent = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).map_err(|e| file_err(parent, e))?;
    let stage = tempfile::Builder::new()
        .prefix(".desnow-tmp-")
        .tempdir_in(parent)
        .map_err(|e| file_err(parent, e))?;
    let done = std::sync::atomic::AtomicUsize::new(0);
    let rel: Vec<PathBuf> = samples
        .par_iter()
        .map(|s| {
            let img = desnow_sample(s, opts)?;
            let rel = PathBuf::from(&s.split)
                .join(&s.sequence)
                .join(format!("{}.png", s.name));
            let dst = stage.path().join(&rel);
            if let Some(d) = dst.parent() {
                std::fs::create_dir_all(d).map_err(|e| file_err(d, e))?;
            }
            save_png(&dst, &img)?;
            progress(
                done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1,
                samples.len(),
            );
            Ok(rel)
        })
        .collect::<Result<_, EvalError>>()?;
    if out.exists() {
        let old = tempfile::Builder::new()
            .prefix(".desnow-old-")
            .tempdir_in(parent)
            .map_err(|e| file_err(parent, e))?;
        std::fs::rename(out, old.path().join("old")).map_err(|e| file_err(out, e))?;
    }
    let staged = stage.keep();
    std::fs::rename(&staged, out).map_err(|e| file_err(out, e))?;
    Ok(rel.into_iter().map(|r| out.join(r)).collect())
}
