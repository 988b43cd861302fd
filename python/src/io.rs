//! Event files and DSEC sequences: `read_events`, `iter_events`, `write_events`,
//! `DsecSequence`.

use crate::errors::{guarded, value, Result};
use crate::events::{Columns, Interleaved};
use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use snowkey::events::{Events, Micros, SensorSize};
use snowkey::io::dsec::{self, DsecEventFile, DsecWriteOptions, DsecWriter};
use snowkey::io::{self as skio, EventSource, Format, OpenOptions};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

fn size_of(width: Option<u16>, height: Option<u16>) -> Result<Option<SensorSize>> {
    match (width, height) {
        (Some(w), Some(h)) => Ok(Some(SensorSize::new(w, h))),
        (None, None) => Ok(None),
        _ => Err(value("give both width and height, or neither")),
    }
}

fn span(t0: Option<i64>, t1: Option<i64>) -> Result<(Micros, Micros)> {
    let (a, b) = (
        Micros(t0.unwrap_or(i64::MIN)),
        Micros(t1.unwrap_or(i64::MAX)),
    );
    if b < a {
        return Err(value(format!(
            "t1_us {} is before t0_us {}: the window is [t0_us, t1_us)",
            b.0, a.0
        )));
    }
    Ok((a, b))
}

/// Events, labels (if the file has them) and the sensor size of a file.
type Read = (Events, Option<Vec<u8>>, Option<SensorSize>);

fn read(path: &Path, t: (Micros, Micros), size: Option<SensorSize>) -> Result<Read> {
    let windowed = t.0 .0 != i64::MIN || t.1 .0 != i64::MAX;
    if snowkey::io::detect::is_hdf5_file(path)? {
        match snowkey::io::detect::hdf5_kind(path)? {
            "dsec" => {
                let mut f = DsecEventFile::open(path)?;
                if let Some(s) = size {
                    f.set_sensor_size(s);
                }
                let r = f.window_range(t.0, t.1)?;
                let ev = f.read_range(r.start, r.end)?;
                let labels = f.read_labels(r.start, r.end)?;
                return Ok((ev, labels, Some(f.sensor_size())));
            }
            "evsnow" => {
                let mut f = skio::evsnow_h5::EvsnowH5Reader::open(path)?;
                if let Some(s) = size {
                    f.set_sensor_size(s);
                }
                let (ev, labels) = f.read_all()?;
                let sz = f.sensor_size();
                return Ok(cut(ev, labels, sz, t, windowed));
            }
            _ => {}
        }
    }
    let opts = OpenOptions {
        size,
        ..Default::default()
    };
    let mut src = skio::open_events(path, &opts)?;
    let mut all = Events::new();
    while let Some(b) = src.next_batch(1 << 22)? {
        let r = b.window_range(t.0, t.1);
        all.extend_from(&b.slice(r));
        if b.t.last().is_some_and(|&l| l >= t.1 .0) {
            break;
        }
    }
    Ok((all, None, src.sensor_size()))
}

fn cut(
    ev: Events,
    labels: Option<Vec<u8>>,
    size: Option<SensorSize>,
    t: (Micros, Micros),
    windowed: bool,
) -> Read {
    if !windowed {
        return (ev, labels, size);
    }
    let r = ev.window_range(t.0, t.1);
    let l = labels.map(|l| l[r.clone()].to_vec());
    (ev.slice(r), l, size)
}

/// `read_events(path, t0_us=None, t1_us=None, *, width=None, height=None)`.
#[pyfunction]
#[pyo3(signature = (path, t0_us=None, t1_us=None, *, width=None, height=None))]
pub fn read_events<'py>(
    py: Python<'py>,
    path: PathBuf,
    t0_us: Option<i64>,
    t1_us: Option<i64>,
    width: Option<u16>,
    height: Option<u16>,
) -> PyResult<(Bound<'py, PyAny>, Size)> {
    let size = size_of(width, height)?;
    let t = span(t0_us, t1_us)?;
    let (ev, sz) = guarded(py, || {
        let (ev, labels, sz) = read(&path, t, size)?;
        Ok((Interleaved::new(&ev, labels.as_deref()), sz))
    })?;
    Ok((ev.into_py(py), sz.map(|s| (s.width, s.height))))
}

/// One window of `iter_events`: its start (µs) and its events.
type Window<'py> = (i64, Bound<'py, PyAny>);

/// A sensor size (width, height), if known.
type Size = Option<(u16, u16)>;

/// Streams a file window by window (`iter_events`): yields `(t0_us, events)` for every
/// window `[t0_us, t0_us + window_us)` from the first event's window to the last.
#[pyclass(module = "snowkey._native")]
pub struct EventIter {
    src: Mutex<Box<dyn EventSource>>,
    path: PathBuf,
    window: i64,
    buf: Events,
    next_t0: Option<i64>,
    end: Option<i64>,
    done: bool,
}

#[pymethods]
impl EventIter {
    #[new]
    #[pyo3(signature = (path, window_us, t0_us=None, t1_us=None, *, width=None, height=None))]
    fn new(
        path: PathBuf,
        window_us: i64,
        t0_us: Option<i64>,
        t1_us: Option<i64>,
        width: Option<u16>,
        height: Option<u16>,
    ) -> PyResult<Self> {
        if window_us <= 0 {
            return Err(value(format!("window_us = {window_us}: must be > 0 µs")).into());
        }
        let opts = OpenOptions {
            size: size_of(width, height)?,
            ..Default::default()
        };
        let src = skio::open_events(&path, &opts).map_err(crate::errors::Error::from)?;
        Ok(Self {
            src: Mutex::new(src),
            path,
            window: window_us,
            buf: Events::new(),
            next_t0: t0_us,
            end: t1_us,
            done: false,
        })
    }

    /// The sensor size the file declares, or None.
    #[getter]
    fn sensor_size(&self) -> Option<(u16, u16)> {
        let s = self.src.lock().ok()?;
        s.sensor_size().map(|s| (s.width, s.height))
    }

    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__<'py>(
        mut slf: PyRefMut<'py, Self>,
        py: Python<'py>,
    ) -> PyResult<Option<Window<'py>>> {
        let this = &mut *slf;
        let r = guarded(py, || this.step())?;
        Ok(r.map(|(t0, ev)| (t0, Interleaved::new(&ev, None).into_py(py))))
    }
}

impl EventIter {
    fn step(&mut self) -> Result<Option<(i64, Events)>> {
        let w = self.window;
        loop {
            if let Some(t0) = self.next_t0 {
                if self.end.is_some_and(|e| t0 >= e) {
                    return Ok(None);
                }
                let t1 = t0.saturating_add(w);
                let have = self.buf.t.last().is_some_and(|&l| l >= t1);
                if have || (self.done && !self.buf.is_empty()) {
                    let cut = self.buf.t.partition_point(|&t| t < t1);
                    let lo = self.buf.t.partition_point(|&t| t < t0);
                    let out = self.buf.slice(lo..cut);
                    self.buf = self.buf.slice(cut..self.buf.len());
                    self.next_t0 = Some(t1);
                    return Ok(Some((t0, out)));
                }
                if self.done {
                    return Ok(None);
                }
            } else if self.done {
                return Ok(None);
            }
            let mut src = self
                .src
                .lock()
                .map_err(|_| value(format!("{}: reader poisoned", self.path.display())))?;
            match src.next_batch(1 << 20)? {
                Some(b) => {
                    if self.next_t0.is_none() {
                        self.next_t0 = b.t.first().copied();
                    }
                    self.buf.extend_from(&b);
                }
                None => self.done = true,
            }
        }
    }
}

/// `write_events(path, x, y, t, p, label, width, height, layout, compression)`.
#[pyfunction]
#[pyo3(signature = (path, events, label, *, width, height, layout=None, compression=None))]
#[allow(clippy::too_many_arguments)]
pub fn write_events(
    py: Python<'_>,
    path: PathBuf,
    events: Columns<'_>,
    label: Option<numpy::PyReadonlyArray1<'_, u8>>,
    width: u16,
    height: u16,
    layout: Option<String>,
    compression: Option<Bound<'_, PyAny>>,
) -> PyResult<()> {
    // A string as `--compression` takes it, or (as before) an int: the zstd level.
    let compression = match compression {
        None => skio::Compression::DEFAULT,
        Some(c) => match c.extract::<u8>() {
            Ok(level) => format!("zstd:{level}").parse(),
            Err(_) => c.extract::<String>()?.parse::<skio::Compression>(),
        }
        .map_err(|e| value(format!("compression {e}")))?,
    };
    let ev = events.to_events()?;
    let labels: Option<Vec<u8>> = label.map(|l| l.as_array().to_vec());
    if let Some(l) = &labels {
        if l.len() != ev.len() {
            return Err(value(format!(
                "label has {} values for {} events",
                l.len(),
                ev.len()
            ))
            .into());
        }
    }
    let size = SensorSize::new(width, height);
    guarded(py, move || {
        ev.validate(size)?;
        let format = match layout.as_deref() {
            None => Format::from_extension(&path).unwrap_or(Format::DsecH5),
            Some("dsec") => Format::DsecH5,
            Some("evsnow") => Format::EvsnowH5,
            Some(name) => Format::ALL
                .into_iter()
                .find(|f| f.name() == name)
                .ok_or_else(|| {
                    value(format!(
                        "layout `{name}`: use dsec, evsnow, evt3, evt2, dat, csv, npy or npz"
                    ))
                })?,
        };
        match format {
            Format::DsecH5 => {
                let opts = DsecWriteOptions {
                    with_label: labels.is_some(),
                    compression,
                    ..Default::default()
                };
                let mut w = DsecWriter::create(&path, opts)?;
                w.write(&ev, labels.as_deref())?;
                w.finish()?;
            }
            Format::EvsnowH5 => skio::evsnow_h5::write_evsnow_h5(&path, &ev, labels.as_deref())?,
            f => {
                if labels.is_some() {
                    return Err(value(format!(
                        "layout `{}` has no labels; write dsec or evsnow",
                        f.name()
                    )));
                }
                let mut s = skio::create_sink(&path, Some(f), size)?;
                s.write(&ev)?;
                s.finish()?;
            }
        }
        Ok(())
    })
}

/// A DSEC sequence folder.
#[pyclass(module = "snowkey._native")]
pub struct DsecSequence {
    seq: dsec::DsecSequence,
    events: Mutex<Option<DsecEventFile>>,
}

#[pymethods]
impl DsecSequence {
    #[new]
    fn new(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let seq = guarded(py, || Ok(dsec::DsecSequence::open(&path)?))?;
        Ok(Self {
            seq,
            events: Mutex::new(None),
        })
    }

    /// Events of `[t0_us, t1_us)` (absolute µs), read through `ms_to_idx`.
    fn events<'py>(&self, py: Python<'py>, t0_us: i64, t1_us: i64) -> PyResult<Bound<'py, PyAny>> {
        let t = span(Some(t0_us), Some(t1_us))?;
        let ev = guarded(py, || {
            let mut g = self
                .events
                .lock()
                .map_err(|_| value("events file poisoned"))?;
            if g.is_none() {
                *g = Some(self.seq.open_events()?);
            }
            let f = g.as_ref().expect("opened above");
            Ok(Interleaved::new(&f.read_window(t.0, t.1)?, None))
        })?;
        Ok(ev.into_py(py))
    }

    /// Frame `i` (rectified RGB, H x W x 3 uint8), or warped into the event camera's
    /// rectified frame (camRect0) as `generate` does with `event_view=True`.
    #[pyo3(signature = (i, *, event_view=false))]
    fn frame<'py>(
        &self,
        py: Python<'py>,
        i: usize,
        event_view: bool,
    ) -> PyResult<Bound<'py, PyAny>> {
        let path = self.seq.frames.get(i).cloned().ok_or_else(|| {
            value(format!(
                "{}: frame {i} is out of range ({} frames)",
                self.seq.root.display(),
                self.seq.frames.len()
            ))
        })?;
        let root = self.seq.root.clone();
        let cal = self.seq.calibration_path.clone();
        let rect = self.seq.rectify_map_path.is_some();
        let (w, h, px) = guarded(py, move || {
            let img = skio::images::read_rgb(&path)?;
            let img = if event_view {
                let cal = cal.ok_or_else(|| {
                    value(format!(
                        "{}: no calibration/cam_to_cam.yaml",
                        root.display()
                    ))
                })?;
                let c = snowkey::calib::CamToCam::from_file(&cal)?;
                let hm = snowkey::calib::event_view_homography(&c)?;
                let _ = rect;
                let size = dsec::DSEC_SENSOR;
                snowkey::calib::warp_to_event_view(
                    &img,
                    &hm,
                    (size.width as usize, size.height as usize),
                )
            } else {
                img
            };
            Ok((img.width, img.height, skio::images::interleave_u8(&img)))
        })?;
        Ok(PyArray1::from_vec(py, px).reshape([h, w, 3])?.into_any())
    }

    /// Number of frames.
    fn __len__(&self) -> usize {
        self.seq.frames.len()
    }

    #[getter]
    fn root(&self) -> PathBuf {
        self.seq.root.clone()
    }

    #[getter]
    fn name(&self) -> String {
        self.seq.name.clone()
    }

    /// Frame timestamps (µs), one per frame.
    #[getter]
    fn timestamps<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        PyArray1::from_vec(py, self.seq.frame_timestamps.iter().map(|t| t.0).collect())
    }

    /// Exposure `[start, end]` per frame (µs), shape (N, 2).
    #[getter]
    fn exposures<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v: Vec<i64> = self
            .seq
            .exposures
            .iter()
            .flat_map(|e| [e.start.0, e.end.0])
            .collect();
        let n = self.seq.exposures.len();
        Ok(PyArray1::from_vec(py, v).reshape([n, 2])?.into_any())
    }

    /// `calibration/cam_to_cam.yaml` as a dict (None if the sequence has none).
    #[getter]
    fn calibration(&self, py: Python<'_>) -> PyResult<Option<Py<PyAny>>> {
        let Some(p) = &self.seq.calibration_path else {
            return Ok(None);
        };
        let text = std::fs::read_to_string(p)
            .map_err(|e| crate::errors::Error::from(skio::IoError::os(p, e)))?;
        let v: serde_yaml::Value =
            serde_yaml::from_str(&text).map_err(|e| value(format!("{}: {e}", p.display())))?;
        let json = serde_json::to_string(&v).map_err(|e| value(format!("{}: {e}", p.display())))?;
        Ok(Some(
            py.import("json")?.call_method1("loads", (json,))?.unbind(),
        ))
    }

    /// The rectify map (`rectify_map.h5`), shape (H, W, 2) float32.
    #[getter]
    fn rectify_map<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let m = guarded(py, || Ok(self.seq.read_rectify_map()?))?;
        let (w, h) = (m.size.width as usize, m.size.height as usize);
        let flat: Vec<f32> = m.map.iter().flat_map(|p| [p[0], p[1]]).collect();
        Ok(PyArray1::from_vec(py, flat).reshape([h, w, 2])?.into_any())
    }

    fn __repr__(&self) -> String {
        format!(
            "DsecSequence({:?}, frames={})",
            self.seq.root,
            self.seq.frames.len()
        )
    }
}
