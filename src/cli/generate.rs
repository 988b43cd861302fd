//! `snowkey generate RECIPE [--out DIR] [--jobs N] [--shard I/N|auto|auto/N] [--cache DIR]
//! [--resume] [--dry-run] [--force] [--keep-going] [--fail-fast] [--merge-manifests]`.

use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use snowkey::pipeline::shard::{self, ShardArg};
use snowkey::pipeline::{self, Options, Progress};
use snowkey::recipe::{self, inputs};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The recipe file (TOML, `version = 1`).
    pub recipe: PathBuf,
    /// Output folder (default: `<recipe name>-out` in the current folder).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Worker threads (results are identical for any value).
    #[arg(long, default_value_t = default_jobs())]
    pub jobs: usize,
    /// Generate only shard I of N (sequences with index % N == I), e.g. `--shard 0/4`;
    /// `auto` reads I/N from a SLURM job array or a Kubernetes Indexed Job (`auto/N`, or
    /// SNOWKEY_SHARD_COUNT, gives N there).
    #[arg(long, value_parser = shard::parse)]
    pub shard: Option<ShardArg>,
    /// The shared cache of scenes, snow clips and depth maps (default
    /// `[background.synthetic] cache`, else OUT/.snowkey/cache); shards may share one.
    #[arg(long)]
    pub cache: Option<PathBuf>,
    /// Skip samples that are already complete and whose hashes match.
    #[arg(long)]
    pub resume: bool,
    /// Print the plan (sequences, samples, splits) and write nothing.
    #[arg(long)]
    pub dry_run: bool,
    /// Replace an output folder that holds another recipe's dataset (or anything else).
    #[arg(long)]
    pub force: bool,
    /// Exit 0 even if some samples failed (they are still reported and listed in the
    /// manifest's `failures`).
    #[arg(long)]
    pub keep_going: bool,
    /// Stop starting new samples after the first failure.
    #[arg(long, conflicts_with = "keep_going")]
    pub fail_fast: bool,
    /// Merge the `manifest.shard-I-of-N.json` files in --out into `manifest.json`, then
    /// write splits/ and stats/ (after copying every shard's output into one folder).
    #[arg(long)]
    pub merge_manifests: bool,
    /// Do not compute stats/ at the end.
    #[arg(long)]
    pub no_stats: bool,
    /// Overrides the recipe's `[output] compression`.
    #[command(flatten)]
    pub compression: super::CompressionArg,
}

fn default_jobs() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
}

/// Draws progress: an indicatif bar with ETA on a terminal, plain lines otherwise.
struct Drawer {
    bar: Option<ProgressBar>,
    total: AtomicUsize,
    done: AtomicUsize,
    every: AtomicUsize,
    lock: Mutex<()>,
}

impl Drawer {
    fn new() -> Self {
        let bar = std::io::stderr().is_terminal().then(|| {
            let b = ProgressBar::with_draw_target(Some(0), ProgressDrawTarget::stderr());
            b.set_style(
                ProgressStyle::with_template(
                    "{bar:40} {pos}/{len} samples  {elapsed} elapsed, ETA {eta}  {msg}",
                )
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
            b
        });
        Self {
            bar,
            total: AtomicUsize::new(0),
            done: AtomicUsize::new(0),
            every: AtomicUsize::new(1),
            lock: Mutex::new(()),
        }
    }

    fn on(&self, p: Progress) {
        let _g = self.lock.lock().unwrap_or_else(|e| e.into_inner());
        match p {
            Progress::Started { total, done } => {
                self.total.store(total, Ordering::Relaxed);
                self.done.store(done, Ordering::Relaxed);
                self.every.store((total / 20).max(1), Ordering::Relaxed);
                match &self.bar {
                    Some(b) => {
                        b.set_length(total as u64);
                        b.set_position(done as u64);
                    }
                    None => eprintln!("generate: {total} samples planned, {done} already complete"),
                }
            }
            Progress::Preparing(what) => match &self.bar {
                Some(b) => b.set_message(what),
                None => eprintln!("preparing {what}"),
            },
            Progress::Sample {
                split,
                sequence,
                name,
                error,
            } => {
                let d = self.done.fetch_add(1, Ordering::Relaxed) + 1;
                let t = self.total.load(Ordering::Relaxed);
                if let Some(e) = &error {
                    let line = format!("FAILED {split}/{sequence}/{name}: {e}");
                    match &self.bar {
                        Some(b) => b.suspend(|| eprintln!("{line}")),
                        None => eprintln!("{line}"),
                    }
                }
                match &self.bar {
                    Some(b) => b.set_position(d as u64),
                    None if d % self.every.load(Ordering::Relaxed) == 0 || d == t => {
                        eprintln!("progress {d}/{t} samples")
                    }
                    None => {}
                }
            }
            Progress::Warning(w) => match &self.bar {
                Some(b) => b.suspend(|| eprintln!("warning: {w}")),
                None => eprintln!("warning: {w}"),
            },
            Progress::Finishing(what) => match &self.bar {
                Some(b) => b.set_message(format!("writing {what}")),
                None => eprintln!("writing {what}"),
            },
        }
    }
}

pub fn run(args: Args) -> Result<()> {
    let mut r = recipe::load(&args.recipe)?;
    if let Some(c) = args.compression.compression {
        r.compression = Some(c);
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("{}-out", r.name)));
    let resolved = match args.shard {
        Some(a) => Some(shard::resolve(a, &|k| std::env::var(k).ok())?),
        None => None,
    };
    if let Some(r) = &resolved {
        match &r.from {
            Some(f) => println!("shard {}/{} (from {f})", r.shard.index, r.shard.count),
            None => println!("shard {}/{}", r.shard.index, r.shard.count),
        }
    }
    let opts = Options {
        out: out.clone(),
        jobs: args.jobs.max(1),
        shard: resolved.as_ref().map(|r| r.shard),
        shard_from: resolved.and_then(|r| r.from),
        cache: args.cache.clone(),
        resume: args.resume,
        force: args.force,
        fail_fast: args.fail_fast,
        no_stats: args.no_stats,
    };
    let drawer = Drawer::new();
    let progress = |p: Progress| drawer.on(p);
    if args.merge_manifests {
        let (m, stats) = pipeline::merge_manifests(&r, &out, !args.no_stats, &progress)?;
        println!("merged shard manifests into {}", m.display());
        if let Some(s) = stats {
            println!("stats: {}", s.display());
        }
        return Ok(());
    }
    // Every input checked before any work starts.
    inputs::check(&r)?;
    if args.dry_run {
        return dry_run(&r, &out);
    }
    let rep = pipeline::generate(&r, &opts, &progress)
        .with_context(|| format!("generating {}", out.display()))?;
    if let Some(b) = &drawer.bar {
        b.finish_and_clear();
    }
    println!(
        "{}: {} samples planned, {} generated, {} already complete, {} failed",
        out.display(),
        rep.planned,
        rep.generated,
        rep.skipped,
        rep.failures.len()
    );
    println!("manifest: {}", rep.manifest.display());
    let c = &rep.cache;
    println!(
        "cache {}: scenes {} reused, {} made; snow clips {} reused, {} made; depth maps {} reused, {} computed",
        c.root.display(),
        c.scenes.0,
        c.scenes.1,
        c.clips.0,
        c.clips.1,
        c.depth.0,
        c.depth.1
    );
    if c.swept_out + c.swept_cache > 0 {
        println!(
            "removed temporaries of a killed run: {} under {}, {} in the cache",
            c.swept_out,
            out.display(),
            c.swept_cache
        );
    }
    if let Some(s) = &rep.stats {
        println!("stats: {}", s.display());
    }
    if !rep.failures.is_empty() {
        for f in &rep.failures {
            eprintln!("failed: {}/{}/{}: {}", f.split, f.sequence, f.name, f.error);
        }
        if !args.keep_going {
            bail!(
                "{} of {} samples failed (listed in {}; --resume retries them)",
                rep.failures.len(),
                rep.planned,
                rep.manifest.display()
            );
        }
    }
    Ok(())
}

fn dry_run(r: &recipe::Recipe, out: &std::path::Path) -> Result<()> {
    let sources = pipeline::sources::Sources::new(r, out);
    let plan = pipeline::build_plan(&sources)?;
    println!(
        "plan of `{}` -> {} ({} sequences, {} samples)",
        r.name,
        out.display(),
        plan.sequences.len(),
        plan.samples()
    );
    for l in &plan.lighting {
        let fixed = l
            .lighting
            .map_or("drawn per sequence".into(), |x| x.to_string());
        let auto = l.auto.as_ref().map_or(String::new(), |a| {
            format!(
                " (auto sees {}: upper-half median luma {:.3}, threshold {:.3})",
                a.lighting, a.value, a.threshold
            )
        });
        println!(
            "  lighting {}/{}: {fixed} [{}]{auto}",
            l.split,
            l.background,
            l.source.name()
        );
    }
    for w in &plan.warnings {
        eprintln!("warning: {w}");
    }
    for s in &plan.sequences {
        let d = &s.draw;
        println!(
            "  [{}] {}/{}: background {}, snow {}, {} samples ({}..), {} A={:.3} beta={:.3} speed={:.3} density={} flip={}",
            s.index,
            s.split,
            s.name,
            s.background.name,
            s.snow.name,
            s.samples.len(),
            s.samples.first().map(|x| x.name.as_str()).unwrap_or(""),
            d.lighting,
            d.haze_a,
            d.haze_beta,
            d.speed,
            d.density,
            d.flip
        );
    }
    Ok(())
}
