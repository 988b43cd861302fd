//! `snowkey merge OUT SHARD_DIR... [--move] [--no-stats]`.

use anyhow::{Context, Result};
use snowkey::pipeline::{self, MergeMode, Progress};
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The merged dataset's folder (new or empty).
    pub out: PathBuf,
    /// The shards' `generate --shard` output folders (all of them).
    #[arg(required = true, num_args = 1..)]
    pub shards: Vec<PathBuf>,
    /// Move the files instead of hard-linking them (the shard folders are emptied).
    #[arg(long = "move")]
    pub move_files: bool,
    /// Do not compute stats/ (then `snowkey stats OUT` later).
    #[arg(long)]
    pub no_stats: bool,
}

pub fn run(args: Args) -> Result<()> {
    let mode = if args.move_files {
        MergeMode::Move
    } else {
        MergeMode::Link
    };
    let progress = |p: Progress| {
        if let Progress::Finishing(w) = p {
            eprintln!("writing {w}");
        }
    };
    let r = pipeline::merge_shards(&args.out, &args.shards, mode, !args.no_stats, &progress)
        .with_context(|| format!("merging into {}", args.out.display()))?;
    println!(
        "merged {} shards ({} samples) into {}: {} files hard-linked, {} moved, {} copied (other file system)",
        r.shards,
        r.samples,
        args.out.display(),
        r.linked,
        r.moved,
        r.copied
    );
    println!("manifest: {}", r.manifest.display());
    if let Some(s) = r.stats {
        println!("stats: {}", s.display());
    }
    Ok(())
}
