//! The generation pipeline: plan (sequences, samples, splits, lighting; no event data) -> execute
//! (rayon, one task per sample, every draw seeded by (recipe seed, sequence, sample,
//! stage)) -> outputs (atomic samples, manifest, splits, stats). The library never prints:
//! progress goes to a callback the CLI draws.

pub mod cache;
pub mod clip;
pub mod lighting;
pub mod manifest;
pub mod merge;
pub mod ondemand;
pub mod plan;
mod run;
pub mod sample;
pub mod sequence;
pub mod shard;
pub mod snow;
pub mod sources;
pub mod streamed;

pub use manifest::{merge, Manifest, ShardRef};
pub use merge::{merge_shards, MergeMode, MergeReport};
pub use ondemand::OnDemand;
pub use plan::{epoch_seed, Plan, SamplePlan, SeqDraw, SequencePlan};
pub use run::{
    build_plan, finalize, generate, merge_manifests, prepare_output, CacheReport, Outcome, Report,
};

use std::path::{Path, PathBuf};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum PipelineError {
    #[error("{0}")]
    Plan(String),
    #[error("{0}")]
    Stage(String),
    #[error("{stage}: {what}")]
    Missing { stage: &'static str, what: String },
    #[error("{path}: {message}")]
    Output { path: PathBuf, message: String },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Recipe(#[from] crate::recipe::RecipeError),
    #[error(transparent)]
    InputIo(#[from] crate::io::IoError),
    #[error(transparent)]
    Calib(#[from] crate::calib::CalibError),
    #[error(transparent)]
    Render(#[from] crate::render::RenderError),
    #[error(transparent)]
    Composite(#[from] crate::composite::CompositeError),
    #[error(transparent)]
    Simulate(#[from] crate::simulate::SimError),
    #[error(transparent)]
    Dataset(#[from] crate::dataset::DatasetError),
    #[error(transparent)]
    Stats(#[from] crate::stats::StatsError),
    #[error(transparent)]
    Depth(#[from] crate::depth::DepthError),
}

impl PipelineError {
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        PipelineError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// Hand the pages of freed allocations back to the system (glibc keeps them in its
/// arenas: after a sample's buffers are freed, the holes between live allocations would
/// stay resident and add to the next sample's peak). A hint; nothing else changes.
pub(crate) fn release_free_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: malloc_trim only returns free memory of the allocator to the kernel; it is
    // thread-safe and leaves every live allocation alone.
    unsafe {
        libc::malloc_trim(0);
    }
}

/// How to run.
#[derive(Debug, Clone)]
pub struct Options {
    pub out: PathBuf,
    /// Worker threads (>= 1).
    pub jobs: usize,
    pub shard: Option<ShardRef>,
    /// Where the shard came from (`--shard auto`: the scheduler variables), for the manifest.
    pub shard_from: Option<String>,
    /// The shared cache folder (`None`: [`sources::default_cache`]).
    pub cache: Option<PathBuf>,
    /// Skip finished samples whose hashes match.
    pub resume: bool,
    /// Overwrite an output folder that holds something else.
    pub force: bool,
    /// Stop scheduling new samples after the first failure.
    pub fail_fast: bool,
    /// Skip `stats/` at the end.
    pub no_stats: bool,
}

/// What the pipeline reports while it runs.
#[derive(Debug, Clone)]
pub enum Progress {
    /// Planned samples of this run and how many of them are already complete.
    Started { total: usize, done: usize },
    /// A background or snow clip being prepared.
    Preparing(String),
    /// One sample finished (`error` set if it failed).
    Sample {
        split: String,
        sequence: String,
        name: String,
        error: Option<String>,
    },
    /// A final step (manifest, stats).
    Finishing(String),
    /// Something the user should know that does not stop the run (e.g. a forced lighting
    /// mode that contradicts what `auto` sees); sent once per cause.
    Warning(String),
}

/// Write `bytes` to `path` atomically (temp name in the same folder, then rename).
pub fn write_file_atomic(path: &Path, bytes: &[u8]) -> Result<(), PipelineError> {
    use std::io::Write;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    std::fs::create_dir_all(&dir).map_err(|e| PipelineError::io(&dir, e))?;
    let mut tmp = tempfile::Builder::new()
        .prefix(".snowkey.")
        .suffix(".partial")
        .tempfile_in(&dir)
        .map_err(|e| PipelineError::io(path, e))?;
    tmp.write_all(bytes)
        .map_err(|e| PipelineError::io(path, e))?;
    tmp.persist(path)
        .map_err(|e| PipelineError::io(path, e.error))?;
    Ok(())
}

/// The pipeline's rayon pool of `jobs` threads (at least one).
pub(crate) fn thread_pool(jobs: usize) -> Result<rayon::ThreadPool, PipelineError> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.max(1))
        .build()
        .map_err(|e| PipelineError::Stage(format!("thread pool: {e}")))
}
