//! `snowkey stats`.

use anyhow::Context;
use std::io::IsTerminal;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Dataset folder (EVSnow or DSEC-like layout).
    pub dataset: PathBuf,
    /// Output folder (default DATASET/stats); replaced atomically.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// A progress callback: an indicatif bar on a terminal, plain lines otherwise.
pub fn progress(what: &'static str) -> Box<dyn Fn(usize, usize) + Sync> {
    if std::io::stderr().is_terminal() {
        let bar = indicatif::ProgressBar::new(0);
        bar.set_message(what);
        Box::new(move |d, n| {
            bar.set_length(n as u64);
            bar.set_position(d as u64);
            if d == n {
                bar.finish_and_clear();
            }
        })
    } else {
        Box::new(move |d, n| {
            if d == n || d % 50 == 0 {
                eprintln!("{what}: {d}/{n}");
            }
        })
    }
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let out = a.out.clone().unwrap_or_else(|| a.dataset.join("stats"));
    let p = progress("stats");
    let stats = snowkey::stats::compute_with_progress(&a.dataset, &*p)?;
    let files = snowkey::stats::write_report(&stats, &out)
        .with_context(|| format!("{}: cannot write the report", out.display()))?;
    let o = &stats.overall;
    println!(
        "{} samples, {} sequences; occluded {:.2} % (mean); snowy vs GT PSNR {} dB, SSIM {}",
        o.samples,
        o.sequences,
        o.occluded_pct.mean.unwrap_or(f64::NAN),
        o.psnr.mean.map(|v| format!("{v:.2}")).unwrap_or("–".into()),
        o.ssim.mean.map(|v| format!("{v:.4}")).unwrap_or("–".into()),
    );
    println!("wrote {} files to {}", files.len(), out.display());
    Ok(())
}
