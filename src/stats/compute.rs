//! Per-sample statistics read from a dataset's files, and their summaries.

use super::h5events::{read_dsec_window, read_sample_file, LabelledEvents};
use super::layout::{scan, DatasetIndex, EventsRef, Layout, SampleFiles};
use super::meta::SampleMeta;
use super::summary::{summarise, Summary};
use super::{read_rgb, StatsError};
use crate::eval::{self, Conventions};
use crate::events::Micros;
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A sample's time window `[t0, t1)` in absolute µs.
pub type Window = (Micros, Micros);

/// Number of bins of the occluded-pixel histogram (each 2 % wide, 0..100 %).
pub const HIST_BINS: usize = 50;
/// EVSnow's sample window when no other is known: the first 10 ms.
pub const DEFAULT_WINDOW_US: i64 = 10_000;

/// Statistics of one sample, all read from its files.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct SampleStats {
    pub split: String,
    pub sequence: String,
    pub name: String,
    pub width: u32,
    pub height: u32,
    /// Pixels set in the mask (> 127), when a mask is present.
    pub occluded_pixels: Option<u64>,
    /// Percentage of occluded pixels: from the mask, else from meta `occluded_fraction`.
    pub occluded_pct: Option<f64>,
    /// Histogram bin of `occluded_pct` (`min(49, occluded * 50 / pixels)`).
    pub occluded_bin: Option<usize>,
    pub background_kept: Option<u64>,
    pub background_dropped: Option<u64>,
    pub snow_kept: Option<u64>,
    /// Snow events pruned by the compositor (meta `counts.snow_dropped`).
    pub snow_pruned: Option<u64>,
    pub events_total: Option<u64>,
    pub snow_bg_ratio: Option<f64>,
    pub window_us: Option<i64>,
    pub event_rate_hz: Option<f64>,
    pub haze_a: Option<f64>,
    pub haze_beta: Option<f64>,
    pub snow_speed: Option<f64>,
    pub snow_density: Option<f64>,
    pub lighting: Option<String>,
    /// How the lighting was decided (meta `lighting_basis`), when known.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lighting_basis: Option<super::lighting::LightingBasis>,
    /// PSNR / SSIM of the snowy image against the ground truth (EVSnow conventions);
    /// `None` when infinite or the image is too small to crop.
    pub psnr: Option<f64>,
    pub ssim: Option<f64>,
}

/// Everything `snowkey stats` reports.
#[derive(Debug, Clone, Serialize)]
pub struct DatasetStats {
    pub dataset: PathBuf,
    pub layout: Layout,
    pub snowkey_version: String,
    pub conventions: Conventions,
    /// Edges of the occluded-pixel histogram in percent (`HIST_BINS + 1` values).
    pub histogram_edges_pct: Vec<f64>,
    pub overall: Summary,
    pub splits: BTreeMap<String, Summary>,
    /// The occluded-pixel percentage against reference bands: the paper's 13-22 %, then
    /// the recipe's `[report] bands` (recorded in `manifest.json`).
    pub occluded_bands: Vec<super::bands::BandStats>,
    /// Day / night: share of night samples per split, and per background sequence how its
    /// lighting was decided.
    pub lighting: super::lighting::LightingReport,
    pub samples: Vec<SampleStats>,
    /// The files each sample was read from (same order as `samples`).
    #[serde(skip)]
    pub files: Vec<SampleFiles>,
}

/// Statistics of the dataset at `root` (either layout).
pub fn compute(root: &Path) -> Result<DatasetStats, StatsError> {
    compute_with_progress(root, &|_, _| {})
}

/// [`compute`], calling `progress(done, total)` as samples finish (from worker threads).
pub fn compute_with_progress(
    root: &Path,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<DatasetStats, StatsError> {
    let index = scan(root)?;
    compute_index(&index, progress)
}

/// Statistics of an already-scanned dataset.
pub fn compute_index(
    index: &DatasetIndex,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<DatasetStats, StatsError> {
    let total = index.samples.len();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let samples = index
        .samples
        .par_iter()
        .map(|s| {
            let r = sample_stats(s);
            let d = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            progress(d, total);
            r
        })
        .collect::<Result<Vec<_>, _>>()?;
    let mut splits = BTreeMap::new();
    for split in index.splits() {
        let sel: Vec<&SampleStats> = samples.iter().filter(|s| s.split == split).collect();
        splits.insert(split, summarise(&sel));
    }
    let all: Vec<&SampleStats> = samples.iter().collect();
    let bands = super::bands::dataset_bands(&index.root);
    let occluded_bands = super::bands::band_stats(&bands, &samples);
    Ok(DatasetStats {
        dataset: index.root.clone(),
        layout: index.layout,
        snowkey_version: crate::VERSION.to_string(),
        conventions: Conventions::Evsnow,
        histogram_edges_pct: (0..=HIST_BINS)
            .map(|i| i as f64 * 100.0 / HIST_BINS as f64)
            .collect(),
        overall: summarise(&all),
        splits,
        occluded_bands,
        lighting: super::lighting::report(&samples),
        samples,
        files: index.samples.clone(),
    })
}

/// Occluded pixels of a mask PNG (values > 127) and its pixel count.
pub fn mask_occlusion(path: &Path) -> Result<(u64, u64), StatsError> {
    let img = super::read_image(path)?.into_luma8();
    let occ = img.as_raw().iter().filter(|&&v| v > 127).count() as u64;
    Ok((occ, img.as_raw().len() as u64))
}

/// The histogram bin of `occ` occluded pixels out of `n`.
pub fn occluded_bin(occ: u64, n: u64) -> usize {
    if n == 0 {
        return 0;
    }
    ((occ as u128 * HIST_BINS as u128 / n as u128) as usize).min(HIST_BINS - 1)
}

/// The window of a sample: meta `window`, else the exposure row of a DSEC-like sequence
/// (`[start, start + max(exposure, 10 ms))`), else none.
fn sample_window(
    s: &SampleFiles,
    meta: &SampleMeta,
) -> Result<Option<(Micros, Micros)>, StatsError> {
    if meta.window.is_some() {
        return Ok(meta.window);
    }
    if let EventsRef::Sequence {
        frame_index,
        exposures: Some(p),
        ..
    } = &s.events
    {
        let text = std::fs::read_to_string(p).map_err(|e| StatsError::io(p, e))?;
        let row = text
            .lines()
            .filter(|l| !l.trim_start().starts_with('#') && !l.trim().is_empty())
            .nth(*frame_index)
            .ok_or_else(|| {
                StatsError::format(
                    p,
                    format!("has no exposure row {frame_index} for frame {}", s.name),
                )
            })?;
        let v: Vec<i64> = row
            .split(',')
            .map(|f| f.trim().parse::<i64>())
            .collect::<Result<_, _>>()
            .map_err(|e| StatsError::format(p, format!("row {frame_index} `{row}`: {e}")))?;
        if v.len() != 2 || v[1] < v[0] {
            return Err(StatsError::format(
                p,
                format!("row {frame_index} `{row}`: expected `start_us, end_us`"),
            ));
        }
        return Ok(Some((
            Micros(v[0]),
            Micros(v[0] + (v[1] - v[0]).max(DEFAULT_WINDOW_US)),
        )));
    }
    Ok(None)
}

/// The events of a sample (in its window for DSEC-like sequences).
pub fn sample_events(
    s: &SampleFiles,
    meta: &SampleMeta,
) -> Result<Option<(LabelledEvents, Option<Window>)>, StatsError> {
    let window = sample_window(s, meta)?;
    match &s.events {
        EventsRef::None => Ok(None),
        EventsRef::PerSample(p) => Ok(Some((read_sample_file(p)?, window))),
        EventsRef::Sequence { path, .. } => match window {
            Some((t0, t1)) => Ok(Some((read_dsec_window(path, t0, t1)?, window))),
            None => Err(StatsError::format(
                path,
                format!("no window for sample {}: add meta/{}.json or images/left/exposure_timestamps.txt", s.name, s.name),
            )),
        },
    }
}

/// Statistics of one sample.
pub fn sample_stats(s: &SampleFiles) -> Result<SampleStats, StatsError> {
    let meta = match &s.meta {
        Some(p) => SampleMeta::read(p)?,
        None => SampleMeta::default(),
    };
    let snowy = read_rgb(&s.snowy)?;
    let gt = read_rgb(&s.gt)?;
    let (psnr, ssim) = match (
        eval::psnr(&snowy, &gt, Conventions::Evsnow),
        eval::ssim(&snowy, &gt, Conventions::Evsnow),
    ) {
        (Ok(p), Ok(q)) => (p, Some(q)),
        (Err(eval::EvalError::TooSmall { .. }), _) => (None, None),
        (Err(e), _) | (_, Err(e)) => {
            return Err(StatsError::format(
                &s.gt,
                format!("against {}: {e}", s.snowy.display()),
            ))
        }
    };
    let (occluded_pixels, occluded_pct, occluded_bin) = match &s.mask {
        Some(p) => {
            let (occ, n) = mask_occlusion(p)?;
            (
                Some(occ),
                Some(100.0 * occ as f64 / n.max(1) as f64),
                Some(occluded_bin(occ, n)),
            )
        }
        None => match meta.occluded_fraction {
            Some(f) => (
                None,
                Some(100.0 * f),
                Some(((f * HIST_BINS as f64) as usize).min(HIST_BINS - 1)),
            ),
            None => (None, None, None),
        },
    };
    let ev = sample_events(s, &meta)?;
    let (mut bg_kept, mut snow_kept) = (meta.background_kept, meta.snow_kept);
    let mut total = bg_kept.zip(snow_kept).map(|(a, b)| a + b);
    let mut window_us = meta.window.map(|(a, b)| (b - a).0);
    if let Some((le, win)) = &ev {
        total = Some(le.events.len() as u64);
        if let Some(l) = &le.label {
            let snow = l.iter().filter(|&&v| v == 1).count() as u64;
            snow_kept = Some(snow);
            bg_kept = Some(l.len() as u64 - snow);
        }
        window_us = win.map(|(a, b)| (b - a).0).or_else(|| {
            le.events
                .first_t()
                .zip(le.events.last_t())
                .map(|(a, b)| (b - a).0)
        });
    }
    let rate = total
        .zip(window_us)
        .and_then(|(n, w)| (w > 0).then(|| n as f64 / (w as f64 * 1e-6)));
    Ok(SampleStats {
        split: s.split.clone(),
        sequence: s.sequence.clone(),
        name: s.name.clone(),
        width: gt.width(),
        height: gt.height(),
        occluded_pixels,
        occluded_pct,
        occluded_bin,
        background_kept: bg_kept,
        background_dropped: meta.background_dropped,
        snow_kept,
        snow_pruned: meta.snow_dropped,
        events_total: total,
        snow_bg_ratio: snow_kept
            .zip(bg_kept)
            .and_then(|(s, b)| (b > 0).then(|| s as f64 / b as f64)),
        window_us,
        event_rate_hz: rate,
        haze_a: meta.haze_a,
        haze_beta: meta.haze_beta,
        snow_speed: meta.snow_speed,
        snow_density: meta.snow_density,
        lighting: meta.lighting.clone(),
        lighting_basis: meta.lighting_basis.clone(),
        psnr,
        ssim,
    })
}
