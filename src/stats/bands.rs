//! Reference bands of the occluded-pixel percentage: the paper's (DSEC-Snow, "most images
//! have occlusion levels concentrated between approximately 13 % and 22 %") and any a
//! recipe declares (`[report] bands`), with where the dataset's samples fall against them.

use super::compute::SampleStats;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// A reference band of occluded pixels, percent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Band {
    pub name: String,
    pub lo_pct: f64,
    pub hi_pct: f64,
}

impl Band {
    /// DSEC-Snow's band (Muglikar et al., supplementary material).
    pub fn paper() -> Band {
        Band {
            name: "DSEC-Snow (paper)".into(),
            lo_pct: 13.0,
            hi_pct: 22.0,
        }
    }
}

/// Where samples fall against a band (inside: `lo <= pct <= hi`).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct BandCount {
    pub samples: usize,
    pub below: usize,
    pub inside: usize,
    pub above: usize,
    /// `inside / samples`, in [0, 1]; none without samples.
    pub share_inside: Option<f64>,
    pub median_pct: Option<f64>,
}

/// A band with the whole dataset's counts and each split's.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BandStats {
    #[serde(flatten)]
    pub band: Band,
    pub overall: BandCount,
    pub splits: BTreeMap<String, BandCount>,
}

/// Median of finite values (mean of the two middle ones for an even count).
pub fn median(v: &[f64]) -> Option<f64> {
    let mut v: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    })
}

fn count(b: &Band, pct: &[f64]) -> BandCount {
    let below = pct.iter().filter(|&&p| p < b.lo_pct).count();
    let above = pct.iter().filter(|&&p| p > b.hi_pct).count();
    let inside = pct.len() - below - above;
    BandCount {
        samples: pct.len(),
        below,
        inside,
        above,
        share_inside: (!pct.is_empty()).then(|| inside as f64 / pct.len() as f64),
        median_pct: median(pct),
    }
}

/// Counts of `samples` (those with an occluded percentage) against each band.
pub fn band_stats(bands: &[Band], samples: &[SampleStats]) -> Vec<BandStats> {
    let pct = |split: Option<&str>| -> Vec<f64> {
        samples
            .iter()
            .filter(|s| split.is_none_or(|k| s.split == k))
            .filter_map(|s| s.occluded_pct)
            .collect()
    };
    let splits: std::collections::BTreeSet<&str> =
        samples.iter().map(|s| s.split.as_str()).collect();
    bands
        .iter()
        .map(|b| BandStats {
            band: b.clone(),
            overall: count(b, &pct(None)),
            splits: splits
                .iter()
                .map(|k| (k.to_string(), count(b, &pct(Some(k)))))
                .collect(),
        })
        .collect()
}

/// The paper's band, then those recorded in the dataset's `manifest.json`
/// (`report_bands`, written from the recipe's `[report] bands`), if the file has them.
pub fn dataset_bands(root: &Path) -> Vec<Band> {
    #[derive(Deserialize)]
    struct M {
        #[serde(default)]
        report_bands: Vec<Band>,
    }
    let mut out = vec![Band::paper()];
    let recorded = std::fs::read(root.join("manifest.json"))
        .ok()
        .and_then(|b| serde_json::from_slice::<M>(&b).ok())
        .map(|m| m.report_bands)
        .unwrap_or_default();
    for b in recorded {
        if !out.contains(&b) {
            out.push(b);
        }
    }
    out
}

/// One line per band for the reports.
pub fn describe(b: &BandStats) -> String {
    let o = &b.overall;
    format!(
        "{} band {}–{} %: median {} %, {} of {} samples inside ({}), {} below, {} above",
        b.band.name,
        b.band.lo_pct,
        b.band.hi_pct,
        o.median_pct
            .map(|m| format!("{m:.1}"))
            .unwrap_or_else(|| "–".into()),
        o.inside,
        o.samples,
        o.share_inside
            .map(|s| format!("{:.0} %", s * 100.0))
            .unwrap_or_else(|| "–".into()),
        o.below,
        o.above
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(split: &str, pct: f64) -> SampleStats {
        SampleStats {
            split: split.into(),
            occluded_pct: Some(pct),
            ..SampleStats::default()
        }
    }

    #[test]
    fn counts_edges_inclusive_and_median() {
        let v = [s("a", 12.9), s("a", 13.0), s("b", 22.0), s("b", 30.0)];
        let r = band_stats(&[Band::paper()], &v);
        let o = &r[0].overall;
        assert_eq!((o.below, o.inside, o.above, o.samples), (1, 2, 1, 4));
        assert_eq!(o.share_inside, Some(0.5));
        assert_eq!(o.median_pct, Some(17.5));
        assert_eq!(r[0].splits["a"].inside, 1);
        assert_eq!(r[0].splits["b"].above, 1);
        assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&[]), None);
    }
}
