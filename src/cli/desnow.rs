//! `snowkey desnow`.

use snowkey::eval::baseline::{BaselineParams, Motion};
use snowkey::eval::predict::{desnow_dataset, DesnowOptions};
use snowkey::Micros;
use std::path::PathBuf;

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Method {
    /// The paper's Algorithm 1 (events undo the flakes' log-intensity changes).
    ModelBased,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum MotionArg {
    /// Accumulate every event at its pixel (static background).
    Static,
    /// Accumulate only events on flake streaks found by the 8-orientation search.
    Streak,
}

#[derive(Debug, clap::Args)]
pub struct Args {
    /// De-snowing method.
    #[arg(long, value_enum, default_value = "model-based")]
    pub method: Method,
    /// Dataset folder (EVSnow or DSEC-like layout).
    pub dataset: PathBuf,
    /// Output folder: OUT/<split>/<sequence>/<name>.png (what `snowkey eval --pred` reads).
    #[arg(long)]
    pub out: PathBuf,
    /// Contrast threshold C (default: meta composite.contrast, else 0.2).
    #[arg(long)]
    pub contrast: Option<f64>,
    /// Accumulation window after the frame, in µs.
    #[arg(long, default_value_t = 5000)]
    pub window_us: i64,
    /// Static background or streak search (moving background).
    #[arg(long, value_enum, default_value = "streak")]
    pub motion: MotionArg,
    /// Neighbours on the winning streak line needed for an event to count as snow.
    #[arg(long, default_value_t = 2)]
    pub min_support: u32,
    /// Only this split.
    #[arg(long)]
    pub split: Option<String>,
    /// Replace a non-empty output folder.
    #[arg(long)]
    pub force: bool,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let Method::ModelBased = a.method;
    let params = BaselineParams {
        window: Micros(a.window_us),
        motion: match a.motion {
            MotionArg::Static => Motion::Static,
            MotionArg::Streak => Motion::Streak,
        },
        min_support: a.min_support,
        contrast: a.contrast.unwrap_or(BaselineParams::default().contrast),
        ..Default::default()
    };
    let opts = DesnowOptions {
        params,
        contrast_override: a.contrast,
        split: a.split.clone(),
        force: a.force,
    };
    let p = super::stats::progress("desnow");
    let files = desnow_dataset(&a.dataset, &a.out, &opts, &*p)?;
    println!("wrote {} predictions to {}", files.len(), a.out.display());
    Ok(())
}
