//! EVSnow per-sample event files (`events/events_<name>.h5`): datasets `x` u16, `y` u16,
//! `t` i64 (absolute µs), `p` u8 and optional `label` u8 (0 background, 1 snow) at the
//! FILE ROOT. Written with gzip so plain h5py reads them without plugins.

use crate::events::{Events, SensorSize};
use crate::io::dsec::h5util::{self, h5err, IntColumn};
use crate::io::dsec::h5write::{ColumnWriter, Compression, TempOutput};
use crate::io::{EventSink, EventSource, IoError};
use std::path::{Path, PathBuf};

/// Size used when the caller gives none: DSEC's 640 x 480 target frame.
pub const EVSNOW_SENSOR: SensorSize = SensorSize::new(640, 480);

/// An EVSnow sample file opened for reading (metadata only until read).
#[derive(Debug)]
pub struct EvsnowH5Reader {
    path: PathBuf,
    x: IntColumn,
    y: IntColumn,
    t: IntColumn,
    p: IntColumn,
    label: Option<IntColumn>,
    next: u64,
    last_t: Option<i64>,
    sensor: SensorSize,
    _file: hdf5::File,
}

impl EvsnowH5Reader {
    pub fn open(path: impl AsRef<Path>) -> Result<Self, IoError> {
        let path = path.as_ref();
        let file = h5util::open_file(path, 1 << 20)?;
        let x = IntColumn::open(path, &file, "x")?;
        let y = IntColumn::open(path, &file, "y")?;
        let t = IntColumn::open(path, &file, "t")?;
        let p = IntColumn::open(path, &file, "p")?;
        let label = if file.link_exists("label") {
            Some(IntColumn::open(path, &file, "label")?)
        } else {
            None
        };
        let n = t.len;
        let bad =
            x.len != n || y.len != n || p.len != n || label.as_ref().is_some_and(|l| l.len != n);
        if bad {
            return Err(h5err(
                path,
                "/",
                format!(
                    "datasets have different lengths (x {}, y {}, t {n}, p {}, label {:?})",
                    x.len,
                    y.len,
                    p.len,
                    label.as_ref().map(|l| l.len)
                ),
            ));
        }
        Ok(Self {
            path: path.to_path_buf(),
            x,
            y,
            t,
            p,
            label,
            next: 0,
            last_t: None,
            sensor: EVSNOW_SENSOR,
            _file: file,
        })
    }

    pub fn len(&self) -> u64 {
        self.t.len
    }

    pub fn is_empty(&self) -> bool {
        self.t.len == 0
    }

    pub fn has_label(&self) -> bool {
        self.label.is_some()
    }

    /// Override the declared sensor size (default 640 x 480; it grows if events lie
    /// beyond it, since the file records no size).
    pub fn set_sensor_size(&mut self, size: SensorSize) {
        self.sensor = size;
    }

    /// Events (and labels, if the file has them) with index in `[a, b)`.
    pub fn read_range(&self, a: u64, b: u64) -> Result<(Events, Option<Vec<u8>>), IoError> {
        let p = &self.path;
        let t = h5util::read_time(p, &self.t, a..b, 0)?;
        if let Some(i) = t.windows(2).position(|w| w[1] < w[0]) {
            return Err(h5err(
                p,
                "t",
                format!("not sorted: event {} goes back in time", a + i as u64 + 1),
            ));
        }
        let ev = Events {
            x: h5util::read_u16(p, &self.x, a..b)?,
            y: h5util::read_u16(p, &self.y, a..b)?,
            t,
            p: h5util::read_polarity(p, &self.p, a..b)?,
        };
        let labels = match &self.label {
            Some(l) => Some(h5util::read_u8(p, l, a..b)?),
            None => None,
        };
        Ok((ev, labels))
    }

    /// Everything in the file.
    pub fn read_all(&self) -> Result<(Events, Option<Vec<u8>>), IoError> {
        self.read_range(0, self.len())
    }
}

impl EventSource for EvsnowH5Reader {
    fn sensor_size(&self) -> Option<SensorSize> {
        Some(self.sensor)
    }

    fn next_batch(&mut self, max: usize) -> Result<Option<Events>, IoError> {
        if self.next >= self.len() {
            return Ok(None);
        }
        let b = (self.next + max.max(1) as u64).min(self.len());
        let (ev, _) = self.read_range(self.next, b)?;
        if let (Some(prev), Some(&first)) = (self.last_t, ev.t.first()) {
            if first < prev {
                let msg = format!("not sorted: event {} goes back in time", self.next);
                return Err(h5err(&self.path, "t", msg));
            }
        }
        self.last_t = ev.t.last().copied();
        self.next = b;
        // The file carries no size (as in DSEC): grow the declared one if the data exceed it.
        let (mx, my) = (ev.x.iter().copied().max(), ev.y.iter().copied().max());
        crate::io::dsec::check_fits(&self.path, "", mx, my)?;
        self.sensor = crate::io::dsec::grow_to_fit(self.sensor, mx, my);
        Ok(Some(ev))
    }
}

/// Compression of EVSnow files unless asked otherwise: gzip, which EVSnow's loader (h5py
/// without plugins) reads.
pub const EVSNOW_COMPRESSION: Compression = Compression::Deflate(4);

/// Streaming writer of an EVSnow sample file; dropped without `finish`, it leaves nothing.
pub struct EvsnowH5Writer {
    path: PathBuf,
    x: ColumnWriter<u16>,
    y: ColumnWriter<u16>,
    t: ColumnWriter<i64>,
    p: ColumnWriter<u8>,
    label: Option<ColumnWriter<u8>>,
    last_t: Option<i64>,
    file: hdf5::File,
    out: TempOutput,
}

impl EvsnowH5Writer {
    /// Start writing `path`; `with_label` adds the `label` dataset.
    pub fn create(path: impl AsRef<Path>, with_label: bool) -> Result<Self, IoError> {
        Self::create_with(path, with_label, EVSNOW_COMPRESSION)
    }

    /// [`EvsnowH5Writer::create`] with another compression than gzip.
    pub fn create_with(
        path: impl AsRef<Path>,
        with_label: bool,
        comp: Compression,
    ) -> Result<Self, IoError> {
        let path = path.as_ref();
        let out = TempOutput::new(path)?;
        let file = crate::io::dsec::h5write::create_file(out.tmp_path(), path)?;
        let c = 16384;
        let queue = crate::io::dsec::h5write::WriteQueue::new();
        let label = if with_label {
            Some(ColumnWriter::create(
                path, &file, "label", "label", c, comp, &queue,
            )?)
        } else {
            None
        };
        Ok(Self {
            path: path.to_path_buf(),
            x: ColumnWriter::create(path, &file, "x", "x", c, comp, &queue)?,
            y: ColumnWriter::create(path, &file, "y", "y", c, comp, &queue)?,
            t: ColumnWriter::create(path, &file, "t", "t", c, comp, &queue)?,
            p: ColumnWriter::create(path, &file, "p", "p", c, comp, &queue)?,
            label,
            last_t: None,
            file,
            out,
        })
    }

    /// Append a time-sorted batch; `labels` (one per event) iff created `with_label`.
    pub fn write(&mut self, ev: &Events, labels: Option<&[u8]>) -> Result<(), IoError> {
        let path = &self.path;
        ev.validate_sorted()
            .map_err(|e| h5err(path, "/", format!("input: {e}")))?;
        if let (Some(prev), Some(&first)) = (self.last_t, ev.t.first()) {
            if first < prev {
                let msg =
                    format!("input goes back in time across batches ({first} µs after {prev} µs)");
                return Err(h5err(path, "t", msg));
            }
        }
        match (&mut self.label, labels) {
            (Some(l), Some(v)) if v.len() == ev.len() => l.extend(path, v)?,
            (None, None) => {}
            (Some(_), v) => {
                let msg = format!(
                    "need one label per event ({} events, {:?} labels)",
                    ev.len(),
                    v.map(|v| v.len())
                );
                return Err(h5err(path, "label", msg));
            }
            (None, Some(_)) => {
                return Err(h5err(
                    path,
                    "label",
                    "labels given but the writer was created without them",
                ))
            }
        }
        self.x.extend(path, &ev.x)?;
        self.y.extend(path, &ev.y)?;
        self.t.extend(path, &ev.t)?;
        self.p.extend(path, &ev.p)?;
        if let Some(&l) = ev.t.last() {
            self.last_t = Some(l);
        }
        Ok(())
    }

    pub fn finish(mut self) -> Result<(), IoError> {
        let path = self.path.clone();
        self.x.finish(&path)?;
        self.y.finish(&path)?;
        self.t.finish(&path)?;
        self.p.finish(&path)?;
        if let Some(l) = self.label.as_mut() {
            l.finish(&path)?;
        }
        let EvsnowH5Writer {
            x,
            y,
            t,
            p,
            label,
            file,
            out,
            ..
        } = self;
        drop((x, y, t, p, label));
        file.close()
            .map_err(|e| h5err(&path, "/", format!("closing failed: {e}")))?;
        out.persist()
    }
}

impl EventSink for EvsnowH5Writer {
    fn write(&mut self, events: &Events) -> Result<(), IoError> {
        EvsnowH5Writer::write(self, events, None)
    }

    fn finish(self: Box<Self>) -> Result<(), IoError> {
        EvsnowH5Writer::finish(*self)
    }
}

/// Write a whole sample in one call.
pub fn write_evsnow_h5(
    path: impl AsRef<Path>,
    ev: &Events,
    labels: Option<&[u8]>,
) -> Result<(), IoError> {
    write_evsnow_h5_with(path, ev, labels, EVSNOW_COMPRESSION)
}

/// [`write_evsnow_h5`] with another compression than gzip.
pub fn write_evsnow_h5_with(
    path: impl AsRef<Path>,
    ev: &Events,
    labels: Option<&[u8]>,
    comp: Compression,
) -> Result<(), IoError> {
    let mut w = EvsnowH5Writer::create_with(path, labels.is_some(), comp)?;
    w.write(ev, labels)?;
    w.finish()
}
