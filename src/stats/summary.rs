//! Summaries (count, mean, std, min, median, max) of per-sample statistics.

use super::compute::{SampleStats, HIST_BINS};
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};

/// Distribution of one quantity over samples; `None` values are left out.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct Dist {
    pub count: usize,
    pub sum: f64,
    pub mean: Option<f64>,
    pub std: Option<f64>,
    pub min: Option<f64>,
    pub median: Option<f64>,
    pub max: Option<f64>,
}

impl Dist {
    pub fn of(values: impl IntoIterator<Item = Option<f64>>) -> Self {
        let mut v: Vec<f64> = values
            .into_iter()
            .flatten()
            .filter(|x| x.is_finite())
            .collect();
        if v.is_empty() {
            return Dist::default();
        }
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let sum: f64 = v.iter().sum();
        let mean = sum / n as f64;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        let median = if n % 2 == 1 {
            v[n / 2]
        } else {
            0.5 * (v[n / 2 - 1] + v[n / 2])
        };
        Dist {
            count: n,
            sum,
            mean: Some(mean),
            std: Some(var.sqrt()),
            min: v.first().copied(),
            median: Some(median),
            max: v.last().copied(),
        }
    }
}

/// Events per sample by source.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct BySource {
    pub background_kept: Dist,
    pub background_dropped: Dist,
    pub snow_kept: Dist,
    pub snow_pruned: Dist,
    pub total: Dist,
}

/// Statistics of a split (or of the whole dataset).
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct Summary {
    pub samples: usize,
    pub sequences: usize,
    pub occluded_pct: Dist,
    /// Counts per bin of `histogram_edges_pct` (samples with a mask or meta fraction).
    pub occluded_histogram: Vec<u64>,
    pub events: BySource,
    pub snow_bg_ratio: Dist,
    pub event_rate_hz: Dist,
    pub haze_a: Dist,
    pub haze_beta: Dist,
    pub snow_speed: Dist,
    pub snow_density: Dist,
    /// Samples per lighting value (`day`, `night`, ...; `unknown` without meta).
    pub lighting: BTreeMap<String, u64>,
    pub psnr: Dist,
    /// Samples whose PSNR is infinite or unavailable (left out of `psnr`).
    pub psnr_missing: usize,
    pub ssim: Dist,
}

fn u(v: Option<u64>) -> Option<f64> {
    v.map(|x| x as f64)
}

/// Summarise a selection of samples.
pub fn summarise(s: &[&SampleStats]) -> Summary {
    let mut hist = vec![0u64; HIST_BINS];
    for b in s.iter().filter_map(|x| x.occluded_bin) {
        hist[b.min(HIST_BINS - 1)] += 1;
    }
    let mut lighting = BTreeMap::new();
    for x in s {
        *lighting
            .entry(x.lighting.clone().unwrap_or_else(|| "unknown".into()))
            .or_insert(0) += 1;
    }
    let seqs: BTreeSet<(&str, &str)> = s
        .iter()
        .map(|x| (x.split.as_str(), x.sequence.as_str()))
        .collect();
    let psnr = Dist::of(s.iter().map(|x| x.psnr));
    Summary {
        samples: s.len(),
        sequences: seqs.len(),
        occluded_pct: Dist::of(s.iter().map(|x| x.occluded_pct)),
        occluded_histogram: hist,
        events: BySource {
            background_kept: Dist::of(s.iter().map(|x| u(x.background_kept))),
            background_dropped: Dist::of(s.iter().map(|x| u(x.background_dropped))),
            snow_kept: Dist::of(s.iter().map(|x| u(x.snow_kept))),
            snow_pruned: Dist::of(s.iter().map(|x| u(x.snow_pruned))),
            total: Dist::of(s.iter().map(|x| u(x.events_total))),
        },
        snow_bg_ratio: Dist::of(s.iter().map(|x| x.snow_bg_ratio)),
        event_rate_hz: Dist::of(s.iter().map(|x| x.event_rate_hz)),
        haze_a: Dist::of(s.iter().map(|x| x.haze_a)),
        haze_beta: Dist::of(s.iter().map(|x| x.haze_beta)),
        snow_speed: Dist::of(s.iter().map(|x| x.snow_speed)),
        snow_density: Dist::of(s.iter().map(|x| x.snow_density)),
        lighting,
        psnr_missing: s.len() - psnr.count,
        psnr,
        ssim: Dist::of(s.iter().map(|x| x.ssim)),
    }
}
