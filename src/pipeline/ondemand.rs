//! Samples on demand: sample `i` of a split at an epoch, computed in memory (the Python
//! `snowkey.Dataset`). Epoch 0 is what `generate` writes, array for array and meta for
//! meta; another epoch redraws every sequence-level draw (augmentation, placement, haze,
//! lighting, thinning) from [`plan::epoch_seed`], for the same backgrounds, frames and
//! snow clips.

use super::plan::{self, Plan, SequencePlan};
use super::sample::{SampleArrays, SampleJob};
use super::sources::Sources;
use super::PipelineError;
use crate::recipe::Recipe;
use rayon::prelude::*;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// The plan of a recipe and the caches of its inputs, for computing samples one by one.
pub struct OnDemand<'a> {
    sources: Sources<'a>,
    plan: Plan,
    work: PathBuf,
}

impl<'a> OnDemand<'a> {
    /// Plan `recipe` with `out` in the role of `generate --out`: its shared cache (the
    /// default of `generate --cache`, `OUT/.snowkey/cache` or `[background.synthetic] cache`)
    /// holds the synthetic scenes, the simulated snow clips and the depth maps, so that
    /// another process, a later run or `generate` itself reuses them; nothing else is
    /// written there. `jobs`: ONNX depth sessions (one per concurrent caller).
    pub fn new(recipe: &'a Recipe, out: &Path, jobs: usize) -> Result<Self, PipelineError> {
        let sources = Sources::new(recipe, out).with_workers(jobs);
        let plan = super::build_plan(&sources)?;
        Ok(Self {
            sources,
            plan,
            work: std::env::temp_dir(),
        })
    }

    /// Where temporary sample files go when hashes are asked for (default: the system's
    /// temporary folder).
    pub fn with_work_dir(mut self, work: &Path) -> Self {
        self.work = work.to_path_buf();
        self
    }

    pub fn recipe(&self) -> &Recipe {
        self.sources.recipe
    }

    pub fn plan(&self) -> &Plan {
        &self.plan
    }

    /// The split's samples in `generate`'s order: (sequence, sample index in it).
    pub fn samples(&self, split: &str) -> Result<Vec<(&SequencePlan, usize)>, PipelineError> {
        self.check_split(split)?;
        Ok(self
            .plan
            .sequences
            .iter()
            .filter(|s| s.split == split)
            .flat_map(|s| (0..s.samples.len()).map(move |j| (s, j)))
            .collect())
    }

    fn check_split(&self, split: &str) -> Result<(), PipelineError> {
        let names: Vec<&str> = self
            .recipe()
            .splits
            .iter()
            .map(|s| s.name.as_str())
            .collect();
        if names.contains(&split) {
            Ok(())
        } else {
            Err(PipelineError::Plan(format!(
                "split `{split}` is not in recipe {} (its splits: {})",
                self.recipe().path.display(),
                names.join(", ")
            )))
        }
    }

    /// Generate the synthetic scenes the split needs (once; kept in `out`), on `jobs`
    /// threads. A no-op for DSEC backgrounds and scenes already there.
    pub fn prepare(&self, split: &str, jobs: usize) -> Result<(), PipelineError> {
        self.check_split(split)?;
        let mut seen = BTreeSet::new();
        let bgs: Vec<_> = self
            .plan
            .sequences
            .iter()
            .filter(|s| s.split == split)
            .map(|s| &s.background)
            .filter(|b| seen.insert(b.name.clone()))
            .collect();
        let pool = super::thread_pool(jobs)?;
        pool.install(|| bgs.par_iter().try_for_each(|bg| self.sources.prepare(bg)))
    }

    /// Sample `index` of `split` at `epoch`. With `hashes`, the meta's `hashes` are those
    /// of the files `generate` would write (costs encoding them); else they are empty.
    /// With `metrics`, the meta's PSNR and SSIM (as `generate` writes them); else `null`.
    pub fn compute(
        &self,
        split: &str,
        index: usize,
        epoch: u64,
        hashes: bool,
        metrics: bool,
    ) -> Result<SampleArrays, PipelineError> {
        let samples = self.samples(split)?;
        let n = samples.len();
        let &(seq, j) = samples.get(index).ok_or_else(|| {
            PipelineError::Plan(format!(
                "sample {index} is out of range: split `{split}` has {n} samples"
            ))
        })?;
        let draw_seed = plan::epoch_seed(self.recipe().seed, epoch);
        let redrawn;
        let seq = if epoch == 0 {
            seq
        } else {
            let night = self.sources.scene_night(&seq.background);
            redrawn = SequencePlan {
                draw: plan::draw_sequence_seeded(self.recipe(), draw_seed, &seq.name, night),
                ..seq.clone()
            };
            &redrawn
        };
        self.sources.prepare(&seq.background)?;
        let job = SampleJob {
            sources: &self.sources,
            seq,
            sample: &seq.samples[j],
            draw_seed,
        };
        job.compute(&self.work, hashes, metrics)
    }
}
