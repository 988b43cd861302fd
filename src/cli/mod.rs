//! One file per subcommand; no logic beyond argument handling.

use clap::{Parser, Subcommand};

pub mod composite;
pub mod convert;
pub mod desnow;
pub mod eval;
pub mod frame;
pub mod generate;
pub mod inspect;
pub mod merge;
pub mod render;
pub mod simulate;
pub mod stats;
pub mod validate;

#[derive(Debug, Parser)]
#[command(
    name = "snowkey",
    version,
    about = "Event-camera datasets for adverse weather by chroma-key compositing"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Summarise an event file or a DSEC sequence folder.
    Inspect(inspect::Args),
    /// Convert between event file formats, streaming.
    Convert(convert::Args),
    /// Simulate a snowfall recording or a driving scene.
    Simulate(simulate::Args),
    /// Merge an occluder stream into a background stream (Algorithm 2).
    Composite(composite::Args),
    /// Apply the frame side (haze, matte, snowy image) to one image.
    Frame(frame::Args),
    /// Statistics, plots and a report of a dataset.
    Stats(stats::Args),
    /// Render event frames, x-y-t views and sample sheets.
    Render(render::Args),
    /// Score predictions against a dataset (PSNR / SSIM).
    Eval(eval::Args),
    /// Run a de-snowing baseline over a dataset.
    Desnow(desnow::Args),
    /// Check a recipe without writing anything.
    Validate(validate::Args),
    /// Generate a dataset from a recipe.
    Generate(generate::Args),
    /// Merge shard folders into one dataset by hard links (no copies).
    Merge(merge::Args),
}

/// `--compression`, shared by every command that writes events.
#[derive(Debug, Clone, Copy, clap::Args)]
pub struct CompressionArg {
    /// Compression of HDF5 event outputs: zstd[:LEVEL], lz4[:LEVEL], gzip[:LEVEL] or none
    /// (LEVEL: Blosc clevel 1..=9, as hdf5plugin.Blosc takes it). Default: zstd:2 for the
    /// DSEC layout, gzip:4 for EVSnow files (docs/performance.md has the table).
    #[arg(long, value_parser = parse_compression)]
    pub compression: Option<snowkey::io::Compression>,
}

fn parse_compression(s: &str) -> Result<snowkey::io::Compression, String> {
    s.parse()
}

pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Inspect(a) => inspect::run(a),
        Command::Convert(a) => convert::run(a),
        Command::Simulate(a) => simulate::run(a),
        Command::Composite(a) => composite::run(a),
        Command::Frame(a) => frame::run(a),
        Command::Stats(a) => stats::run(a),
        Command::Render(a) => render::run(a),
        Command::Eval(a) => eval::run(a),
        Command::Desnow(a) => desnow::run(a),
        Command::Validate(a) => validate::run(a),
        Command::Generate(a) => generate::run(a),
        Command::Merge(a) => merge::run(a),
    }
}
