//! `snowkey validate RECIPE`: parse, resolve, check every input, estimate the output size.
//! Writes nothing.

use anyhow::Result;
use snowkey::recipe::{self, inputs};
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The recipe file (TOML, `version = 1`).
    pub recipe: PathBuf,
    /// Print the summary as one JSON object.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> Result<()> {
    let r = recipe::load(&args.recipe)?;
    let rep = inputs::check(&r)?;
    let bytes = inputs::estimate_bytes(&r, &rep);
    let splits: Vec<serde_json::Value> = r
        .splits
        .iter()
        .map(|s| {
            let samples: u64 = (0..s.sequences)
                .map(|i| s.frames.frames_of(i, s.sequences) as u64)
                .sum();
            serde_json::json!({"name": s.name, "sequences": s.sequences, "samples": samples,
                "backgrounds": s.backgrounds.len(), "snow_clips": s.snow.len()})
        })
        .collect();
    if args.json {
        let v = serde_json::json!({
            "recipe": r.path, "name": r.name, "hash": r.hash, "valid": true,
            "splits": splits, "input_files": rep.files.len(),
            "input_bytes": rep.files.iter().map(|f| f.size).sum::<u64>(),
            "estimated_output_bytes": bytes, "warnings": rep.warnings,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    println!(
        "{}: valid recipe `{}` (sha256 {})",
        r.path.display(),
        r.name,
        &r.hash[..12]
    );
    for s in &splits {
        println!(
            "  split {:<8} {:>5} sequences {:>6} samples  from {} backgrounds, {} snow clips",
            s["name"].as_str().unwrap_or(""),
            s["sequences"],
            s["samples"],
            s["backgrounds"],
            s["snow_clips"]
        );
    }
    println!(
        "  inputs: {} files, {:.1} MB; estimated output: {:.1} GB",
        rep.files.len(),
        rep.files.iter().map(|f| f.size).sum::<u64>() as f64 / 1e6,
        bytes as f64 / 1e9
    );
    for w in &rep.warnings {
        println!("  warning: {w}");
    }
    Ok(())
}
