//! Recipes, `generate`, and the on-demand dataset (`snowkey.Dataset`'s native part).

use crate::errors::{guarded, value, Result};
use crate::events::Interleaved;
use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use snowkey::pipeline::{self, OnDemand, Options, Progress, ShardRef};
use snowkey::recipe;
use std::mem::ManuallyDrop;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

/// A validated recipe.
#[pyclass(module = "snowkey._native", frozen)]
pub struct Recipe {
    pub inner: Arc<recipe::Recipe>,
}

fn load(path: &std::path::Path) -> Result<recipe::Recipe> {
    let r = recipe::load(path)?;
    recipe::inputs::check(&r)?;
    Ok(r)
}

#[pymethods]
impl Recipe {
    #[new]
    fn new(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let r = guarded(py, || load(&path))?;
        Ok(Self { inner: Arc::new(r) })
    }

    #[getter]
    fn path(&self) -> PathBuf {
        self.inner.path.clone()
    }
    #[getter]
    fn name(&self) -> String {
        self.inner.name.clone()
    }
    #[getter]
    fn seed(&self) -> u64 {
        self.inner.seed
    }
    /// sha256 of the recipe text.
    #[getter]
    fn hash(&self) -> String {
        self.inner.hash.clone()
    }
    #[getter]
    fn text(&self) -> String {
        self.inner.text.clone()
    }
    /// Samples per split, in the recipe's order.
    #[getter]
    fn splits<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for s in &self.inner.splits {
            let n: u64 = (0..s.sequences)
                .map(|i| s.frames.frames_of(i, s.sequences) as u64)
                .sum();
            d.set_item(&s.name, n)?;
        }
        Ok(d)
    }
    /// The resolved recipe (defaults filled in) as a dict.
    fn resolved(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        let json = serde_json::to_string(&*self.inner).map_err(|e| value(e.to_string()))?;
        Ok(py.import("json")?.call_method1("loads", (json,))?.unbind())
    }
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, (PathBuf,))> {
        Ok((slf.get_type().into_any(), (slf.get().inner.path.clone(),)))
    }
    fn __repr__(&self) -> String {
        format!("Recipe({:?}, name={:?})", self.inner.path, self.inner.name)
    }
}

/// The augmentation draws `generate` makes for a sequence named `sequence` with seed
/// `seed` (the recipe's seed: exactly what it drew for that sequence; another seed: a
/// fresh draw within the recipe's bounds): speed, density, flip and one placement jitter
/// `(rotation_deg, scale, tx, ty)` per density layer.
#[pyfunction]
pub fn draw_augment<'py>(
    py: Python<'py>,
    recipe: &Recipe,
    seed: u64,
    sequence: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let d = pipeline::plan::draw_sequence_seeded(&recipe.inner, seed, sequence, None);
    let out = PyDict::new(py);
    out.set_item("speed", d.speed)?;
    out.set_item("density", d.density)?;
    out.set_item("flip", d.flip)?;
    out.set_item("jitter", d.jitter)?;
    Ok(out)
}

fn progress_dict<'py>(py: Python<'py>, p: &Progress) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    match p {
        Progress::Started { total, done } => {
            d.set_item("event", "started")?;
            d.set_item("total", total)?;
            d.set_item("done", done)?;
        }
        Progress::Preparing(w) => {
            d.set_item("event", "preparing")?;
            d.set_item("what", w)?;
        }
        Progress::Sample {
            split,
            sequence,
            name,
            error,
        } => {
            d.set_item("event", "sample")?;
            d.set_item("split", split)?;
            d.set_item("sequence", sequence)?;
            d.set_item("name", name)?;
            d.set_item("error", error)?;
        }
        Progress::Finishing(w) => {
            d.set_item("event", "finishing")?;
            d.set_item("what", w)?;
        }
        Progress::Warning(w) => {
            d.set_item("event", "warning")?;
            d.set_item("what", w)?;
        }
    }
    Ok(d)
}

/// `generate(recipe, out, jobs, shard, resume, force, no_stats, progress)` -> report dict.
#[pyfunction]
#[pyo3(signature = (recipe, out, jobs, shard, resume, force, no_stats, progress))]
#[allow(clippy::too_many_arguments)]
pub fn generate<'py>(
    py: Python<'py>,
    recipe: &Recipe,
    out: PathBuf,
    jobs: usize,
    shard: Option<(usize, usize)>,
    resume: bool,
    force: bool,
    no_stats: bool,
    progress: Option<Py<PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    if jobs == 0 {
        return Err(value("jobs = 0: must be >= 1").into());
    }
    let shard = match shard {
        Some((i, n)) if n == 0 || i >= n => {
            return Err(value(format!(
                "shard ({i}, {n}): expected (index, count) with index < count"
            ))
            .into())
        }
        Some((index, count)) => Some(ShardRef { index, count }),
        None => None,
    };
    let opts = Options {
        out,
        jobs,
        shard,
        shard_from: None,
        cache: None,
        resume,
        force,
        fail_fast: false,
        no_stats,
    };
    let r = recipe.inner.clone();
    let cb_err: Mutex<Option<PyErr>> = Mutex::new(None);
    let report = guarded(py, || {
        let cb = |p: Progress| {
            if let Some(f) = &progress {
                Python::attach(|py| {
                    let res = progress_dict(py, &p).and_then(|d| f.call1(py, (d,)).map(|_| ()));
                    if let Err(e) = res {
                        let mut g = cb_err.lock().unwrap_or_else(|e| e.into_inner());
                        g.get_or_insert(e);
                    }
                });
            }
        };
        Ok(pipeline::generate(&r, &opts, &cb)?)
    })?;
    if let Some(e) = cb_err.into_inner().unwrap_or_else(|e| e.into_inner()) {
        return Err(e);
    }
    let d = PyDict::new(py);
    d.set_item("planned", report.planned)?;
    d.set_item("generated", report.generated)?;
    d.set_item("skipped", report.skipped)?;
    let f: Vec<(String, String, String, String)> = report
        .failures
        .iter()
        .map(|f| {
            (
                f.split.clone(),
                f.sequence.clone(),
                f.name.clone(),
                f.error.clone(),
            )
        })
        .collect();
    d.set_item("failures", f)?;
    d.set_item("manifest", report.manifest)?;
    d.set_item("stats", report.stats)?;
    Ok(d)
}

self_cell::self_cell!(
    struct Planned {
        owner: Arc<recipe::Recipe>,
        #[covariant]
        dependent: OnDemand,
    }
);

/// The native part of `snowkey.Dataset`: the plan and input caches of one recipe.
#[pyclass(module = "snowkey._native", frozen)]
pub struct NativeDataset {
    /// Dropped only in the process that built it (see `Drop`).
    planned: ManuallyDrop<Planned>,
    /// The dataset's own rayon pool (a forked child must not touch the parent's global
    /// pool, whose threads it does not have; the Python side rebuilds this object after
    /// a fork).
    pool: ManuallyDrop<rayon::ThreadPool>,
    pid: u32,
    split: String,
    len: usize,
}

impl Drop for NativeDataset {
    /// A copy inherited through `fork` (a DataLoader worker replacing it with its own) is
    /// leaked, not dropped: its caches' files (scratch folders) and its pool's threads
    /// belong to the parent process, which still uses them.
    fn drop(&mut self) {
        if std::process::id() == self.pid {
            // SAFETY: dropped once, here, and never used again.
            unsafe {
                ManuallyDrop::drop(&mut self.planned);
                ManuallyDrop::drop(&mut self.pool);
            }
        }
    }
}

#[pymethods]
impl NativeDataset {
    /// `cache`: the folder in the role of `generate --out` (synthetic scenes, depth cache).
    /// `workers`: concurrent callers expected (ONNX depth sessions).
    #[new]
    #[pyo3(signature = (recipe, split, cache, threads=1, workers=1, prepare=true))]
    fn new(
        py: Python<'_>,
        recipe: &Recipe,
        split: String,
        cache: PathBuf,
        threads: usize,
        workers: usize,
        prepare: bool,
    ) -> PyResult<Self> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads.max(1))
            .build()
            .map_err(|e| value(format!("thread pool: {e}")))?;
        let r = recipe.inner.clone();
        let sp = split.clone();
        let (planned, len) = guarded(py, move || {
            let planned = Planned::try_new(r, |r| OnDemand::new(r, &cache, workers.max(1)))?;
            let od = planned.borrow_dependent();
            let len = od.samples(&sp)?.len();
            if prepare {
                od.prepare(&sp, threads)?;
            }
            Ok((planned, len))
        })?;
        Ok(Self {
            planned: ManuallyDrop::new(planned),
            pool: ManuallyDrop::new(pool),
            pid: std::process::id(),
            split,
            len,
        })
    }

    fn __len__(&self) -> usize {
        self.len
    }

    /// (sequence, sample name) of every sample, in index order.
    fn names(&self) -> PyResult<Vec<(String, String)>> {
        let od = self.planned.borrow_dependent();
        Ok(od
            .samples(&self.split)
            .map_err(crate::errors::Error::from)?
            .into_iter()
            .map(|(s, j)| (s.name.clone(), s.samples[j].name.clone()))
            .collect())
    }

    /// Sample `index` at `epoch` as a dict of arrays (+ `meta` as JSON text).
    #[pyo3(signature = (index, epoch, hashes, metrics=true))]
    fn get<'py>(
        &self,
        py: Python<'py>,
        index: usize,
        epoch: u64,
        hashes: bool,
        metrics: bool,
    ) -> PyResult<Bound<'py, PyDict>> {
        let od = self.planned.borrow_dependent();
        let split = self.split.as_str();
        let pool: &rayon::ThreadPool = &self.pool;
        let (s, meta) = guarded(py, || {
            let s = pool.install(|| od.compute(split, index, epoch, hashes, metrics))?;
            let meta = serde_json::to_string(&s.meta).map_err(|e| value(e.to_string()))?;
            Ok((s, meta))
        })?;
        let (w, h) = (s.size.width as usize, s.size.height as usize);
        let d = PyDict::new(py);
        d.set_item(
            "masked_image",
            PyArray1::from_vec(py, s.snowy).reshape([h, w, 3])?,
        )?;
        d.set_item("gt_image", PyArray1::from_vec(py, s.gt).reshape([h, w, 3])?)?;
        d.set_item(
            "haze_image",
            PyArray1::from_vec(py, s.haze).reshape([h, w, 3])?,
        )?;
        d.set_item("mask", PyArray1::from_vec(py, s.mask).reshape([h, w])?)?;
        d.set_item("depth", PyArray1::from_vec(py, s.depth).reshape([h, w])?)?;
        d.set_item(
            "events",
            Interleaved::new(&s.events, Some(&s.labels)).into_py(py),
        )?;
        if let Some(v) = s.voxel {
            let b = snowkey::dataset::voxel::BINS;
            d.set_item("voxel", PyArray1::from_vec(py, v).reshape([h, w, b])?)?;
        }
        d.set_item("meta", meta)?;
        Ok(d)
    }
}
