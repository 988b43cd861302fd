//! Score a prediction folder (`<pred>/<split>/<sequence>/<name>.png`, one per sample)
//! against a dataset in either layout.

use super::{psnr, ssim, Conventions, EvalError};
use crate::stats::{layout::scan, read_rgb, SampleFiles};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Scores of one sample. `psnr` is `None` when infinite (identical images).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SampleScore {
    pub split: String,
    pub sequence: String,
    pub name: String,
    pub psnr: Option<f64>,
    pub ssim: f64,
}

/// Means over a split (or all samples); infinite PSNR is left out and counted.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SplitScore {
    pub samples: usize,
    pub psnr: Option<f64>,
    pub psnr_infinite: usize,
    pub ssim: Option<f64>,
}

/// The result of `snowkey eval`.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct EvalReport {
    pub dataset: PathBuf,
    pub predictions: PathBuf,
    pub conventions: Conventions,
    pub psnr: Option<f64>,
    pub ssim: Option<f64>,
    pub psnr_infinite: usize,
    pub splits: BTreeMap<String, SplitScore>,
    pub samples: Vec<SampleScore>,
}

/// Means of a set of scores.
pub fn mean_scores(s: &[&SampleScore]) -> SplitScore {
    let ps: Vec<f64> = s.iter().filter_map(|x| x.psnr).collect();
    SplitScore {
        samples: s.len(),
        psnr: (!ps.is_empty()).then(|| ps.iter().sum::<f64>() / ps.len() as f64),
        psnr_infinite: s.len() - ps.len(),
        ssim: (!s.is_empty()).then(|| s.iter().map(|x| x.ssim).sum::<f64>() / s.len() as f64),
    }
}

/// Where a sample's prediction is expected.
pub fn prediction_path(pred: &Path, s: &SampleFiles) -> PathBuf {
    pred.join(&s.split)
        .join(&s.sequence)
        .join(format!("{}.png", s.name))
}

fn pngs_under(dir: &Path, out: &mut BTreeSet<PathBuf>) -> Result<(), EvalError> {
    let rd = match std::fs::read_dir(dir) {
        Ok(r) => r,
        Err(e) => {
            return Err(EvalError::File {
                path: dir.to_path_buf(),
                message: e.to_string(),
            })
        }
    };
    for entry in rd {
        let p = entry
            .map_err(|e| EvalError::File {
                path: dir.to_path_buf(),
                message: e.to_string(),
            })?
            .path();
        if p.is_dir() {
            pngs_under(&p, out)?;
        } else if p.extension().and_then(|e| e.to_str()) == Some("png") {
            out.insert(p);
        }
    }
    Ok(())
}

/// Check that `pred` holds exactly one correctly sized PNG per sample; every problem is
/// listed in the error.
pub fn check_predictions(
    pred: &Path,
    dataset: &Path,
    samples: &[SampleFiles],
    split: Option<&str>,
) -> Result<(), EvalError> {
    let mut problems = Vec::new();
    if !pred.is_dir() {
        problems.push(format!("{}: is not a folder", pred.display()));
    } else {
        let mut found = BTreeSet::new();
        match split {
            Some(s) if pred.join(s).is_dir() => pngs_under(&pred.join(s), &mut found)?,
            Some(_) => {}
            None => pngs_under(pred, &mut found)?,
        }
        let expected: BTreeSet<PathBuf> =
            samples.iter().map(|s| prediction_path(pred, s)).collect();
        for s in samples {
            let p = prediction_path(pred, s);
            if !found.contains(&p) {
                problems.push(format!(
                    "{}: missing (prediction for sample {})",
                    p.display(),
                    s.id()
                ));
                continue;
            }
            match (image::image_dimensions(&p), image::image_dimensions(&s.gt)) {
                (Ok(a), Ok(b)) if a != b => problems.push(format!(
                    "{}: is {} x {}, the ground truth {} is {} x {}",
                    p.display(),
                    a.0,
                    a.1,
                    s.gt.display(),
                    b.0,
                    b.1
                )),
                (Err(e), _) => {
                    problems.push(format!("{}: cannot read PNG header: {e}", p.display()))
                }
                (_, Err(e)) => {
                    problems.push(format!("{}: cannot read PNG header: {e}", s.gt.display()))
                }
                _ => {}
            }
        }
        for p in found.difference(&expected) {
            problems.push(format!(
                "{}: extra file (no such sample in the dataset)",
                p.display()
            ));
        }
    }
    if problems.is_empty() {
        Ok(())
    } else {
        Err(EvalError::Mismatch {
            pred: pred.to_path_buf(),
            dataset: dataset.to_path_buf(),
            problems,
        })
    }
}

/// Score one prediction image against a sample's ground truth.
pub fn score_sample(
    pred_path: &Path,
    s: &SampleFiles,
    conv: Conventions,
) -> Result<SampleScore, EvalError> {
    let pred = read_rgb(pred_path)?;
    let gt = read_rgb(&s.gt)?;
    let wrap = |e: EvalError| EvalError::File {
        path: pred_path.to_path_buf(),
        message: format!("against {}: {e}", s.gt.display()),
    };
    Ok(SampleScore {
        split: s.split.clone(),
        sequence: s.sequence.clone(),
        name: s.name.clone(),
        psnr: psnr(&pred, &gt, conv).map_err(wrap)?,
        ssim: ssim(&pred, &gt, conv).map_err(wrap)?,
    })
}

/// Score `pred` against the dataset at `dataset` (only split `split` if given).
pub fn score_predictions(
    pred: &Path,
    dataset: &Path,
    conv: Conventions,
    split: Option<&str>,
) -> Result<EvalReport, EvalError> {
    let index = scan(dataset)?;
    let samples: Vec<SampleFiles> = index
        .samples
        .into_iter()
        .filter(|s| split.is_none_or(|w| s.split == w))
        .collect();
    if samples.is_empty() {
        return Err(EvalError::Parameter {
            key: "--split".into(),
            message: format!(
                "{}: no samples in split `{}`",
                dataset.display(),
                split.unwrap_or("")
            ),
        });
    }
    check_predictions(pred, dataset, &samples, split)?;
    let scores = samples
        .par_iter()
        .map(|s| score_sample(&prediction_path(pred, s), s, conv))
        .collect::<Result<Vec<_>, _>>()?;
    let mut splits = BTreeMap::new();
    let names: BTreeSet<&str> = scores.iter().map(|s| s.split.as_str()).collect();
    for n in names {
        let sel: Vec<&SampleScore> = scores.iter().filter(|s| s.split == n).collect();
        splits.insert(n.to_string(), mean_scores(&sel));
    }
    let all = mean_scores(&scores.iter().collect::<Vec<_>>());
    Ok(EvalReport {
        dataset: dataset.to_path_buf(),
        predictions: pred.to_path_buf(),
        conventions: conv,
        psnr: all.psnr,
        ssim: all.ssim,
        psnr_infinite: all.psnr_infinite,
        splits,
        samples: scores,
    })
}

/// Per-sample CSV (`split,sequence,name,psnr,ssim`; empty psnr when infinite).
pub fn scores_csv(r: &EvalReport) -> String {
    use crate::stats::output::csv_field;
    let mut out = String::from("split,sequence,name,psnr,ssim\n");
    for s in &r.samples {
        out.push_str(&format!(
            "{},{},{},{},{}\n",
            csv_field(&s.split),
            csv_field(&s.sequence),
            csv_field(&s.name),
            s.psnr.map(|v| v.to_string()).unwrap_or_default(),
            s.ssim
        ));
    }
    out
}
