//! Execution: claim the output folder, skip finished samples (resume), run the rest on a
//! rayon pool, write the manifest, the splits and the stats.

use super::manifest::{FailureEntry, InputEntry, Manifest, SampleEntry, SequenceEntry};
use super::plan::{self, Plan, SequencePlan};
use super::sample::{SampleHashes, SampleJob};
use super::sources::Sources;
use super::{thread_pool, write_file_atomic, Options, PipelineError, Progress};
use crate::dataset::dsec;
use crate::dataset::{sha256_file, SampleMeta, SampleNames};
use crate::recipe::{BackgroundKind, ClipKind, DepthCfg, Layout, Recipe};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

/// Result of one sample.
#[derive(Debug, Clone)]
pub enum Outcome {
    Done(SampleEntry),
    Skipped(SampleEntry),
    Failed(FailureEntry),
}

/// Summary of a run.
#[derive(Debug, Clone)]
pub struct Report {
    pub planned: usize,
    pub generated: usize,
    pub skipped: usize,
    pub failures: Vec<FailureEntry>,
    pub manifest: PathBuf,
    pub stats: Option<PathBuf>,
    pub cache: CacheReport,
}

/// What the shared cache did in a run, and what was cleaned up after a killed run.
#[derive(Debug, Clone, Default)]
pub struct CacheReport {
    pub root: PathBuf,
    /// `(hits, misses)` of prepared synthetic scenes, simulated clips and depth maps.
    pub scenes: (u64, u64),
    pub clips: (u64, u64),
    pub depth: (u64, u64),
    /// Temporaries of killed runs removed: under the output, and in the cache.
    pub swept_out: usize,
    pub swept_cache: usize,
}

/// Identity of the dataset in an output folder (`.snowkey/dataset.json`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
struct Identity {
    recipe_hash: String,
    recipe_name: String,
}

const STATE: &str = ".snowkey";

fn identity_of(out: &Path) -> Option<Identity> {
    let p = out.join(STATE).join("dataset.json");
    if let Ok(b) = std::fs::read(&p) {
        return serde_json::from_slice(&b).ok();
    }
    let m = Manifest::read(&out.join("manifest.json")).ok()?;
    Some(Identity {
        recipe_hash: m.recipe_hash,
        recipe_name: m.recipe_name,
    })
}

/// Check (and with `--force`, clear) the output folder, then mark it as this recipe's.
/// Errors before any work when the folder holds something else.
pub fn prepare_output(recipe: &Recipe, opts: &Options) -> Result<(), PipelineError> {
    if check_output(recipe, opts)? {
        clear_dataset(&opts.out)?;
    }
    claim_output(recipe, opts)
}

/// Whether the output folder may be used; `Ok(true)`: it must be cleared first (--force).
pub fn check_output(recipe: &Recipe, opts: &Options) -> Result<bool, PipelineError> {
    let out = &opts.out;
    let non_empty = std::fs::read_dir(out)
        .map(|mut d| d.next().is_some())
        .unwrap_or(false);
    if non_empty {
        match identity_of(out) {
            Some(id) if id.recipe_hash == recipe.hash => {}
            Some(id) if !opts.force => {
                return Err(PipelineError::Output {
                    path: out.clone(),
                    message: format!(
                        "holds a dataset of another recipe (`{}`, sha256 {}); choose another --out or pass --force to replace it",
                        id.recipe_name,
                        &id.recipe_hash[..12.min(id.recipe_hash.len())]
                    ),
                })
            }
            None if !opts.force => {
                return Err(PipelineError::Output {
                    path: out.clone(),
                    message: "exists, is not empty and holds no snowkey dataset; choose another --out or pass --force".into(),
                })
            }
            Some(_) | None => return Ok(true),
        }
    }
    Ok(false)
}

fn claim_output(recipe: &Recipe, opts: &Options) -> Result<(), PipelineError> {
    let out = &opts.out;
    let st = out.join(STATE);
    std::fs::create_dir_all(&st).map_err(|e| PipelineError::io(&st, e))?;
    let id = Identity {
        recipe_hash: recipe.hash.clone(),
        recipe_name: recipe.name.clone(),
    };
    let bytes = serde_json::to_vec_pretty(&id).map_err(|e| PipelineError::Stage(e.to_string()))?;
    write_file_atomic(&st.join("dataset.json"), &bytes)?;
    write_file_atomic(&out.join("recipe.toml"), recipe.text.as_bytes())?;
    let resolved =
        serde_json::to_vec_pretty(recipe).map_err(|e| PipelineError::Stage(e.to_string()))?;
    write_file_atomic(&st.join("recipe.resolved.json"), &resolved)
}

/// `--force`: remove what a previous dataset left (its split folders and root files).
fn clear_dataset(out: &Path) -> Result<(), PipelineError> {
    let rd = std::fs::read_dir(out).map_err(|e| PipelineError::io(out, e))?;
    for e in rd.flatten() {
        let p = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        let ours = name == STATE
            || name == "stats"
            || name == "splits"
            || name == "recipe.toml"
            || name.starts_with("manifest")
            || (p.is_dir() && looks_like_split(&p));
        if ours {
            let r = if p.is_dir() {
                std::fs::remove_dir_all(&p)
            } else {
                std::fs::remove_file(&p)
            };
            r.map_err(|e| PipelineError::io(&p, e))?;
        }
    }
    Ok(())
}

fn looks_like_split(p: &Path) -> bool {
    std::fs::read_dir(p)
        .map(|d| {
            d.flatten()
                .any(|s| s.path().join("meta").is_dir() || s.path().join("images").is_dir())
        })
        .unwrap_or(false)
}

/// Build the plan (metadata only).
pub fn build_plan(sources: &Sources) -> Result<Plan, PipelineError> {
    plan::build(sources.recipe, sources)
}

impl plan::BackgroundInfo for Sources<'_> {
    fn timing(
        &self,
        bg: &crate::recipe::Background,
    ) -> Result<plan::BackgroundTiming, PipelineError> {
        Sources::timing(self, bg)
    }
    fn lighting(
        &self,
        split: &str,
        bg: &crate::recipe::Background,
    ) -> Result<super::lighting::BackgroundLighting, PipelineError> {
        super::lighting::decide(self.recipe, split, bg, self.scene_night(bg), &|| {
            super::lighting::frames_of(&self.background_dir(bg))
        })
    }
}

fn seq_dir(out: &Path, s: &SequencePlan) -> PathBuf {
    out.join(&s.split).join(&s.name)
}

/// A finished sample: its meta exists, is of this recipe, and every hash matches.
fn finished(dir: &Path, names: &SampleNames, recipe_hash: &str) -> Option<SampleHashes> {
    let mp = dir.join(&names.meta);
    let bytes = std::fs::read(&mp).ok()?;
    let meta: SampleMeta = serde_json::from_slice(&bytes).ok()?;
    if meta.recipe_hash != recipe_hash {
        return None;
    }
    for (rel, h) in &meta.hashes {
        if sha256_file(&dir.join(rel)).ok()? != *h {
            return None;
        }
    }
    let mut all = meta.hashes.clone();
    all.insert(
        names.meta.clone(),
        crate::dataset::sample::sha256_bytes(&bytes),
    );
    Some(all)
}

/// Remove the files of a sample that has no meta (left by a killed run).
fn sweep_partial(dir: &Path, names: &SampleNames) {
    if dir.join(&names.meta).is_file() {
        return;
    }
    for rel in names.files() {
        let _ = std::fs::remove_file(dir.join(rel));
    }
}

fn env_usize(k: &str) -> Option<usize> {
    std::env::var(k).ok().and_then(|v| v.parse().ok())
}

/// Run the samples of this shard. Failure injection for tests: `SNOWKEY_CRASH_AT=k` aborts
/// the process in the middle of committing the k-th sample of the shard (as a kill
/// would); `SNOWKEY_FAIL_SAMPLE=<sequence>/<name>` makes that sample fail.
pub fn generate(
    recipe: &Recipe,
    opts: &Options,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<Report, PipelineError> {
    let clear = check_output(recipe, opts)?;
    let (si, sn) = opts.shard.map(|s| (s.index, s.count)).unwrap_or((0, 1));
    let tag = format!("shard-{si}-of-{sn}");
    let work = opts.out.join(STATE).join("tmp").join(&tag);
    let mut sources = Sources::new(recipe, &opts.out).with_workers(opts.jobs);
    if let Some(c) = &opts.cache {
        sources = sources.with_cache_root(c);
    }
    let plan = build_plan(&sources)?;
    for w in &plan.warnings {
        progress(Progress::Warning(w.clone()));
    }
    if clear {
        clear_dataset(&opts.out)?;
    }
    claim_output(recipe, opts)?;
    let _lock = lock_output(&opts.out)?;
    // A killed run's leftovers: temporaries anywhere under the output (the cache is swept
    // when opened, of dead processes' temporaries only, as other shards may share it).
    let swept_cache = sources.cache()?.swept;
    let swept_out = sweep_output(&opts.out, sources.cache_root())?;
    let seqs = plan.shard(si, sn);
    let tasks: Vec<(&SequencePlan, usize)> = seqs
        .iter()
        .flat_map(|s| (0..s.samples.len()).map(move |j| (*s, j)))
        .collect();
    prepare_backgrounds(&sources, &seqs, opts.jobs, progress)?;
    let _ = std::fs::remove_dir_all(&work);
    let mut done0 = 0;
    let mut pre: Vec<Option<SampleHashes>> = Vec::with_capacity(tasks.len());
    for (s, j) in &tasks {
        let dir = seq_dir(&opts.out, s);
        let names = SampleNames::new(recipe.layout, &s.samples[*j].name);
        sweep_partial(&dir, &names);
        let f = if opts.resume {
            finished(&dir, &names, &recipe.hash)
        } else {
            None
        };
        done0 += f.is_some() as usize;
        pre.push(f);
    }
    progress(Progress::Started {
        total: tasks.len(),
        done: done0,
    });
    let todo: Vec<&SequencePlan> = tasks
        .iter()
        .zip(&pre)
        .filter(|(_, p)| p.is_none())
        .map(|((s, _), _)| *s)
        .collect();
    prepare_clips(&sources, &todo, opts.jobs, progress)?;
    let crash_at = env_usize("SNOWKEY_CRASH_AT");
    let fail = std::env::var("SNOWKEY_FAIL_SAMPLE").ok();
    let stop = AtomicBool::new(false);
    let pool = thread_pool(opts.jobs)?;
    let outcomes: Vec<Outcome> = pool.install(|| {
        tasks
            .par_iter()
            .zip(pre.into_par_iter())
            .enumerate()
            .map(|(k, ((s, j), pre))| {
                let sp = &s.samples[*j];
                let entry = |hashes| SampleEntry {
                    split: s.split.clone(),
                    sequence: s.name.clone(),
                    name: sp.name.clone(),
                    hashes,
                };
                if let Some(h) = pre {
                    return Outcome::Skipped(entry(h));
                }
                let r = if stop.load(Ordering::Relaxed) {
                    Err(PipelineError::Stage(
                        "not run: an earlier sample failed (--fail-fast)".into(),
                    ))
                } else if fail.as_deref() == Some(&format!("{}/{}", s.name, sp.name)) {
                    Err(PipelineError::Stage(
                        "injected failure (SNOWKEY_FAIL_SAMPLE)".into(),
                    ))
                } else {
                    let job = SampleJob {
                        sources: &sources,
                        seq: s,
                        sample: sp,
                        draw_seed: recipe.seed,
                    };
                    let r = job.run(
                        &work,
                        &seq_dir(&opts.out, s),
                        (crash_at == Some(k)).then_some(3),
                    );
                    super::release_free_memory();
                    r
                };
                let out = match r {
                    Ok(h) => Outcome::Done(entry(h)),
                    Err(e) => {
                        if opts.fail_fast {
                            stop.store(true, Ordering::Relaxed);
                        }
                        Outcome::Failed(FailureEntry {
                            split: s.split.clone(),
                            sequence: s.name.clone(),
                            name: sp.name.clone(),
                            error: e.to_string(),
                        })
                    }
                };
                progress(Progress::Sample {
                    split: s.split.clone(),
                    sequence: s.name.clone(),
                    name: sp.name.clone(),
                    error: match &out {
                        Outcome::Failed(f) => Some(f.error.clone()),
                        _ => None,
                    },
                });
                out
            })
            .collect()
    });
    sources.release_clips();
    super::release_free_memory();
    let _ = std::fs::remove_dir_all(&work);
    let mut manifest = Manifest {
        snowkey_version: crate::VERSION.to_string(),
        recipe_hash: recipe.hash.clone(),
        recipe_name: recipe.name.clone(),
        layout: match recipe.layout {
            Layout::Evsnow => "evsnow".into(),
            Layout::Dsec => "dsec".into(),
        },
        shard: opts.shard,
        shard_from: opts.shard_from.clone(),
        inputs: input_entries(&sources, &seqs)?,
        samples: Vec::new(),
        sequences: Vec::new(),
        failures: Vec::new(),
        report_bands: recipe
            .report_bands
            .iter()
            .map(|b| crate::stats::bands::Band {
                name: b.name.clone(),
                lo_pct: b.min_pct,
                hi_pct: b.max_pct,
            })
            .collect(),
    };
    let (mut generated, mut skipped) = (0, 0);
    for o in outcomes {
        match o {
            Outcome::Done(e) => {
                generated += 1;
                manifest.samples.push(e)
            }
            Outcome::Skipped(e) => {
                skipped += 1;
                manifest.samples.push(e)
            }
            Outcome::Failed(f) => manifest.failures.push(f),
        }
    }
    if recipe.layout == Layout::Dsec {
        progress(Progress::Finishing("sequence files".into()));
        finish_sequences(&sources, &seqs, &opts.out, opts.jobs, &mut manifest)?;
    }
    manifest.normalise();
    let failures = manifest.failures.clone();
    let (mpath, stats) = if opts.shard.is_some() {
        progress(Progress::Finishing("shard manifest".into()));
        (manifest.write(&opts.out)?, None)
    } else {
        finalize(recipe, &opts.out, &manifest, !opts.no_stats, progress)?
    };
    let c = sources.opened_cache();
    let cache = CacheReport {
        root: sources.cache_root().to_path_buf(),
        scenes: c.map_or((0, 0), |c| c.scenes.get()),
        clips: c.map_or((0, 0), |c| c.clips.get()),
        depth: sources.depth_stats(),
        swept_out,
        swept_cache,
    };
    Ok(Report {
        planned: tasks.len(),
        generated,
        skipped,
        failures,
        manifest: mpath,
        stats,
        cache,
    })
}

/// Hold `<out>/.snowkey/lock` for the run: a second `generate` on the same folder is refused
/// (it would sweep the first one's temporaries).
fn lock_output(out: &Path) -> Result<std::fs::File, PipelineError> {
    let p = out.join(STATE).join("lock");
    let f = std::fs::File::create(&p).map_err(|e| PipelineError::io(&p, e))?;
    match crate::io::atomic::flock(&f, false) {
        Ok(true) => Ok(f),
        Ok(false) => Err(PipelineError::Output {
            path: out.to_path_buf(),
            message: "another `snowkey generate` is writing this folder (it holds .snowkey/lock); give each shard its own --out".into(),
        }),
        Err(e) => Err(PipelineError::io(&p, e)),
    }
}

/// Remove the temporaries a killed run left under `out`, except inside the cache folder.
fn sweep_output(out: &Path, cache_root: &Path) -> Result<usize, PipelineError> {
    let out = out.canonicalize().map_err(|e| PipelineError::io(out, e))?;
    let cache = cache_root.canonicalize().ok();
    let skip: Vec<&Path> = cache.iter().map(|p| p.as_path()).collect();
    super::cache::sweep_temporaries(&out, &skip)
}

/// DSEC-like layout: the sequence step of every sequence of the shard whose samples are
/// all complete (in parallel, one task per sequence); the others lose their sequence files.
fn finish_sequences(
    sources: &Sources,
    seqs: &[&SequencePlan],
    out: &Path,
    jobs: usize,
    manifest: &mut Manifest,
) -> Result<(), PipelineError> {
    let mut done: BTreeMap<(&str, &str), BTreeMap<String, SampleHashes>> = BTreeMap::new();
    for e in &manifest.samples {
        done.entry((&e.split, &e.sequence))
            .or_default()
            .insert(e.name.clone(), e.hashes.clone());
    }
    let pool = thread_pool(jobs)?;
    let results: Vec<_> = pool.install(|| {
        seqs.par_iter()
            .map(|s| {
                let dir = seq_dir(out, s);
                let hashes = done.get(&(s.split.as_str(), s.name.as_str()));
                let complete = hashes.is_some_and(|h| h.len() == s.samples.len());
                match hashes.filter(|_| complete) {
                    Some(h) => super::sequence::finish(sources, s, &dir, h).map(Some),
                    None => {
                        super::sequence::invalidate(&dir);
                        Ok(None)
                    }
                }
            })
            .collect()
    });
    for (s, r) in seqs.iter().zip(results) {
        match r {
            Ok(Some(hashes)) => manifest.sequences.push(SequenceEntry {
                split: s.split.clone(),
                sequence: s.name.clone(),
                hashes,
            }),
            Ok(None) => {}
            Err(e) => manifest.failures.push(FailureEntry {
                split: s.split.clone(),
                sequence: s.name.clone(),
                name: dsec::RECORD.into(),
                error: format!("sequence files: {e}"),
            }),
        }
    }
    Ok(())
}

/// Generate the synthetic scenes the shard needs (once each; cached in the output).
fn prepare_backgrounds(
    sources: &Sources,
    seqs: &[&SequencePlan],
    jobs: usize,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<(), PipelineError> {
    let mut seen = BTreeSet::new();
    let bgs: Vec<_> = seqs
        .iter()
        .map(|s| &s.background)
        .filter(|b| seen.insert(b.name.clone()))
        .collect();
    let pool = thread_pool(jobs)?;
    pool.install(|| {
        bgs.par_iter().try_for_each(|bg| {
            if matches!(bg.kind, BackgroundKind::Synthetic { .. }) {
                progress(Progress::Preparing(format!("synthetic scene {}", bg.name)));
            }
            sources.prepare(bg)
        })
    })
}

/// Simulate the snow clips the samples still to run need (once each, in parallel, before
/// any sample, so a simulator's buffers never sit next to a sample's). A clip that fails
/// here fails the samples that use it, as it would when loaded by the first of them.
fn prepare_clips(
    sources: &Sources,
    seqs: &[&SequencePlan],
    jobs: usize,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<(), PipelineError> {
    let mut seen = BTreeSet::new();
    let clips: Vec<_> = seqs
        .iter()
        .map(|s| &s.snow)
        .filter(|c| matches!(c.kind, ClipKind::Simulated { .. }) && seen.insert(c.name.clone()))
        .collect();
    let pool = thread_pool(jobs)?;
    pool.install(|| {
        clips.par_iter().for_each(|c| {
            progress(Progress::Preparing(format!("snow clip {}", c.name)));
            // The error (if any) stays cached and is reported by each sample of the clip.
            let _ = sources.clip(c);
        })
    });
    Ok(())
}

/// Inputs the shard's samples read, with sizes and sha256 (generated scenes excluded).
fn input_entries(
    sources: &Sources,
    seqs: &[&SequencePlan],
) -> Result<Vec<InputEntry>, PipelineError> {
    let mut files: BTreeSet<PathBuf> = BTreeSet::new();
    for s in seqs {
        if let BackgroundKind::Dsec { dir } = &s.background.kind {
            for rel in [
                "events/left/events.h5",
                "events/left/rectify_map.h5",
                "images/timestamps.txt",
                "images/left/exposure_timestamps.txt",
                "calibration/cam_to_cam.yaml",
            ] {
                files.insert(dir.join(rel));
            }
            for sp in &s.samples {
                files.insert(dir.join(format!("images/left/rectified/{:06}.png", sp.frame_index)));
            }
            // The frames `auto` classified the lighting from.
            for i in s.lighting.auto.iter().flat_map(|a| &a.frames) {
                files.insert(dir.join(format!("images/left/rectified/{i:06}.png")));
            }
        }
        if let ClipKind::Recording { path, .. } = &s.snow.kind {
            files.insert(path.clone());
        }
    }
    if let DepthCfg::Onnx { model, .. } = &sources.recipe.depth {
        files.insert(model.clone());
    }
    files
        .into_par_iter()
        .map(|p| {
            let size = std::fs::metadata(&p)
                .map_err(|e| PipelineError::io(&p, e))?
                .len();
            Ok(InputEntry {
                path: sources.display_path(&p),
                size,
                sha256: sha256_file(&p)?,
            })
        })
        .collect()
}

/// Root outputs of a complete dataset: `manifest.json`, `splits/<split>.txt`, `stats/`.
pub fn finalize(
    recipe: &Recipe,
    out: &Path,
    manifest: &Manifest,
    with_stats: bool,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<(PathBuf, Option<PathBuf>), PipelineError> {
    progress(Progress::Finishing("manifest".into()));
    let mpath = manifest.write(out)?;
    let mut per: BTreeMap<&str, BTreeSet<&str>> = BTreeMap::new();
    for sp in &recipe.splits {
        per.entry(&sp.name).or_default();
    }
    for s in &manifest.samples {
        per.entry(&s.split).or_default().insert(&s.sequence);
    }
    for (split, seqs) in per {
        let mut text = String::new();
        for s in seqs {
            text.push_str(s);
            text.push('\n');
        }
        write_file_atomic(
            &out.join("splits").join(format!("{split}.txt")),
            text.as_bytes(),
        )?;
    }
    if !with_stats || manifest.samples.is_empty() {
        return Ok((mpath, None));
    }
    progress(Progress::Finishing("stats".into()));
    let stats = crate::stats::compute(out)?;
    let dir = out.join("stats");
    crate::stats::write_report(&stats, &dir)?;
    Ok((mpath, Some(dir)))
}

/// `generate --merge-manifests`: union the shard manifests in `out`, then write the root
/// outputs as a single run would have.
pub fn merge_manifests(
    recipe: &Recipe,
    out: &Path,
    with_stats: bool,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<(PathBuf, Option<PathBuf>), PipelineError> {
    let m = super::manifest::merge(out)?;
    let m = super::manifest::Manifest {
        shard_from: None,
        ..m
    };
    if m.recipe_hash != recipe.hash {
        return Err(PipelineError::Output {
            path: out.to_path_buf(),
            message: format!(
                "shard manifests are of another recipe (sha256 {})",
                m.recipe_hash
            ),
        });
    }
    finalize(recipe, out, &m, with_stats, progress)
}
