//! `snowkey eval`.

use snowkey::eval::{score_predictions, scores_csv, Conventions};
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Predictions: PRED/<split>/<sequence>/<name>.png, one per sample.
    #[arg(long)]
    pub pred: PathBuf,
    /// Dataset folder (EVSnow or DSEC-like layout).
    #[arg(long)]
    pub dataset: PathBuf,
    /// Print one JSON object (psnr, ssim, samples, splits) instead of a summary.
    #[arg(long)]
    pub json: bool,
    /// Metric conventions: evsnow (EVSnow's evaluate.py) or common (scikit-image).
    #[arg(long, default_value = "evsnow")]
    pub conventions: Conventions,
    /// Score only this split.
    #[arg(long)]
    pub split: Option<String>,
    /// Also write per-sample scores as CSV.
    #[arg(long)]
    pub csv: Option<PathBuf>,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let r = score_predictions(&a.pred, &a.dataset, a.conventions, a.split.as_deref())?;
    if let Some(p) = &a.csv {
        snowkey::stats::write_atomic(p, scores_csv(&r).as_bytes())?;
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
        return Ok(());
    }
    let f = |v: Option<f64>, d: usize| v.map(|x| format!("{x:.d$}")).unwrap_or("–".into());
    println!("conventions: {}", r.conventions);
    println!(
        "{:<12} {:>8} {:>10} {:>8}",
        "split", "samples", "PSNR (dB)", "SSIM"
    );
    for (k, s) in &r.splits {
        println!(
            "{:<12} {:>8} {:>10} {:>8}",
            k,
            s.samples,
            f(s.psnr, 2),
            f(s.ssim, 4)
        );
    }
    println!(
        "{:<12} {:>8} {:>10} {:>8}",
        "all",
        r.samples.len(),
        f(r.psnr, 2),
        f(r.ssim, 4)
    );
    if r.psnr_infinite > 0 {
        println!(
            "{} samples with infinite PSNR (identical images) left out of the PSNR mean",
            r.psnr_infinite
        );
    }
    Ok(())
}
