//! Reading DSEC `events.h5`: metadata at open, windowed hyperslab reads through
//! `ms_to_idx`, and a streaming [`EventSource`].

use super::h5util::{self, h5err, IntColumn};
use crate::events::{Events, Micros, SensorSize};
use crate::io::{EventSource, IoError};
use std::ops::Range;
use std::path::{Path, PathBuf};

/// DSEC's event camera (Prophesee Gen3.1): the size used when the file declares none.
pub const DSEC_SENSOR: SensorSize = SensorSize::new(640, 480);

/// Largest `ms_to_idx` accepted before allocating (1e8 ms, about 28 hours).
const MAX_MS_TO_IDX: u64 = 100_000_000;

/// Raw-data chunk cache per dataset when reading (bytes).
const READ_CHUNK_CACHE: usize = 8 << 20;

/// An open DSEC `events.h5`: metadata only until a read is asked for.
#[derive(Debug)]
pub struct DsecEventFile {
    path: PathBuf,
    x: IntColumn,
    y: IntColumn,
    t: IntColumn,
    p: IntColumn,
    label: Option<IntColumn>,
    ms_to_idx: Vec<u64>,
    t_offset: i64,
    first_t: Option<Micros>,
    last_t: Option<Micros>,
    sensor: SensorSize,
    _file: hdf5::File,
}

impl DsecEventFile {
    /// Open `path` and read its metadata: dataset shapes and dtypes, `ms_to_idx`,
    /// `t_offset` and the first and last timestamps. No event data beyond that is read.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, IoError> {
        let path = path.as_ref();
        let file = h5util::open_file(path, READ_CHUNK_CACHE)?;
        let x = IntColumn::open(path, &file, "events/x")?;
        let y = IntColumn::open(path, &file, "events/y")?;
        let t = IntColumn::open(path, &file, "events/t")?;
        let p = IntColumn::open(path, &file, "events/p")?;
        if x.len != t.len || y.len != t.len || p.len != t.len {
            return Err(h5err(
                path,
                "events",
                format!(
                    "datasets have different lengths (x {}, y {}, t {}, p {}); all four must \
                     hold one value per event",
                    x.len, y.len, t.len, p.len
                ),
            ));
        }
        let label = if h5util::link_exists(&file, "events/label") {
            let l = IntColumn::open(path, &file, "events/label")?;
            if l.len != t.len {
                let msg = format!("has {} entries for {} events", l.len, t.len);
                return Err(h5err(path, "events/label", msg));
            }
            Some(l)
        } else {
            None
        };
        let t_offset = read_t_offset(path, &file)?;
        let ms_to_idx = read_ms_to_idx(path, &file, t.len)?;
        let mut me = Self {
            path: path.to_path_buf(),
            x,
            y,
            t,
            p,
            label,
            ms_to_idx,
            t_offset,
            first_t: None,
            last_t: None,
            sensor: DSEC_SENSOR,
            _file: file,
        };
        let n = me.len();
        if n > 0 {
            let first = h5util::read_time(path, &me.t, 0..1, t_offset)?[0];
            let last = h5util::read_time(path, &me.t, n - 1..n, t_offset)?[0];
            if last < first {
                return Err(h5err(
                    path,
                    "events/t",
                    format!(
                        "not sorted: the last event ({last} µs) is before the first ({first} µs)"
                    ),
                ));
            }
            me.first_t = Some(Micros(first));
            me.last_t = Some(Micros(last));
        }
        Ok(me)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Number of events.
    pub fn len(&self) -> u64 {
        self.t.len
    }

    pub fn is_empty(&self) -> bool {
        self.t.len == 0
    }

    /// `t_offset` in µs (0 when the file has none).
    pub fn t_offset(&self) -> i64 {
        self.t_offset
    }

    /// Absolute time of the first event.
    pub fn first_t(&self) -> Option<Micros> {
        self.first_t
    }

    /// Absolute time of the last event.
    pub fn last_t(&self) -> Option<Micros> {
        self.last_t
    }

    /// The `ms_to_idx` table as stored.
    pub fn ms_to_idx(&self) -> &[u64] {
        &self.ms_to_idx
    }

    /// Sensor size: DSEC files declare none, so this is 640 x 480 unless overridden with
    /// [`DsecEventFile::set_sensor_size`] (e.g. after [`DsecEventFile::scan`]).
    pub fn sensor_size(&self) -> SensorSize {
        self.sensor
    }

    pub fn set_sensor_size(&mut self, size: SensorSize) {
        self.sensor = size;
    }

    /// Dtype names of x, y, t, p as stored (e.g. `uint16`).
    pub fn dtypes(&self) -> [&'static str; 4] {
        [
            self.x.ty.name(),
            self.y.ty.name(),
            self.t.ty.name(),
            self.p.ty.name(),
        ]
    }

    /// Events with index in `[a, b)`, times absolute.
    pub fn read_range(&self, a: u64, b: u64) -> Result<Events, IoError> {
        let t = h5util::read_time(&self.path, &self.t, a..b, self.t_offset)?;
        check_sorted(&self.path, &t, a)?;
        self.read_xyp(a..b, t)
    }

    /// Whether the file has `events/label` (snowkey's labelled DSEC output).
    pub fn has_label(&self) -> bool {
        self.label.is_some()
    }

    /// Labels of the events with index in `[a, b)`; `None` when the file has none.
    pub fn read_labels(&self, a: u64, b: u64) -> Result<Option<Vec<u8>>, IoError> {
        match &self.label {
            Some(l) => h5util::read_u8(&self.path, l, a..b).map(Some),
            None => Ok(None),
        }
    }

    fn read_xyp(&self, r: Range<u64>, t: Vec<i64>) -> Result<Events, IoError> {
        let x = h5util::read_u16(&self.path, &self.x, r.clone())?;
        let y = h5util::read_u16(&self.path, &self.y, r.clone())?;
        let p = h5util::read_polarity(&self.path, &self.p, r)?;
        Ok(Events { x, y, t, p })
    }

    /// Index of the `ms` entry of `ms_to_idx`, clamped: below 0 gives 0, at or past the
    /// end gives the number of events.
    fn ms_index(&self, ms: i64) -> u64 {
        if ms < 0 {
            0
        } else {
            match self.ms_to_idx.get(ms as usize) {
                Some(&i) => i,
                None => self.len(),
            }
        }
    }

    /// Index range of the half-open absolute window `[t0, t1)`, by the official slicer's
    /// rule: conservative indices from `ms_to_idx[floor(t0/1000)]` and
    /// `ms_to_idx[ceil(t1/1000)]` (relative times, clamped), refined on `events/t`.
    /// Returns the range and the relative times read for it. One extra event is read on
    /// each side to check that `ms_to_idx` agrees with `events/t`.
    fn window_indices(&self, t0: Micros, t1: Micros) -> Result<(Range<u64>, Vec<i64>), IoError> {
        if t1 <= t0 || self.is_empty() {
            return Ok((0..0, Vec::new()));
        }
        let r0 = t0.0.saturating_sub(self.t_offset);
        let r1 = t1.0.saturating_sub(self.t_offset);
        let ms0 = r0.div_euclid(1000);
        let ms1 = r1.div_euclid(1000) + i64::from(r1.rem_euclid(1000) != 0);
        let (i0, i1) = (
            self.ms_index(ms0),
            self.ms_index(ms1).max(self.ms_index(ms0)),
        );
        let lo = i0.saturating_sub(1);
        let hi = (i1 + 1).min(self.len());
        let mut t = h5util::read_time(&self.path, &self.t, lo..hi, 0)?;
        check_sorted(&self.path, &t, lo)?;
        self.check_lookup(&t, lo, i0, ms0)?;
        self.check_lookup(&t, lo, i1, ms1)?;
        let inner = &t[(i0 - lo) as usize..(i1 - lo) as usize];
        let a = inner.partition_point(|&v| v < r0);
        let b = inner.partition_point(|&v| v < r1).max(a);
        let skip = (i0 - lo) as usize;
        t.truncate(skip + b);
        t.drain(..skip + a);
        Ok((i0 + a as u64..i0 + b as u64, t))
    }

    /// `ms_to_idx[ms] = i` must hold `t[i - 1] < ms * 1000 <= t[i]` for the events read
    /// (`t` starts at index `lo`).
    fn check_lookup(&self, t: &[i64], lo: u64, i: u64, ms: i64) -> Result<(), IoError> {
        if ms < 0 || ms as usize >= self.ms_to_idx.len() {
            return Ok(());
        }
        let edge = ms.saturating_mul(1000);
        let k = (i - lo) as usize;
        let before_ok = k == 0 || t.get(k - 1).is_none_or(|&v| v < edge);
        let at_ok = t.get(k).is_none_or(|&v| v >= edge);
        if before_ok && at_ok {
            return Ok(());
        }
        Err(h5err(
            &self.path,
            "ms_to_idx",
            format!(
                "disagrees with events/t: entry {ms} is {i}, but the events there are not the \
                 first at or after {edge} µs (relative); the file is corrupt (rebuild ms_to_idx \
                 as searchsorted(t, ms * 1000))"
            ),
        ))
    }

    /// Events with `t0 <= t < t1` (absolute µs). Reads only the hyperslabs needed.
    pub fn read_window(&self, t0: Micros, t1: Micros) -> Result<Events, IoError> {
        let (r, mut t) = self.window_indices(t0, t1)?;
        for v in &mut t {
            *v += self.t_offset;
        }
        self.read_xyp(r, t)
    }

    /// Index range `[a, b)` of the window `[t0, t1)` (absolute µs).
    pub fn window_range(&self, t0: Micros, t1: Micros) -> Result<Range<u64>, IoError> {
        Ok(self.window_indices(t0, t1)?.0)
    }

    /// A streaming source over all events.
    pub fn into_source(self) -> DsecSource {
        let end = self.len();
        DsecSource {
            file: self,
            next: 0,
            end,
            last_t: None,
        }
    }

    /// A streaming source over the events of `[t0, t1)` (absolute µs).
    pub fn into_window_source(self, t0: Micros, t1: Micros) -> Result<DsecSource, IoError> {
        let r = self.window_range(t0, t1)?;
        Ok(DsecSource {
            file: self,
            next: r.start,
            end: r.end,
            last_t: None,
        })
    }

    /// Stream every event once (bounded memory), checking order, and summarise it.
    pub fn scan(&self) -> Result<DsecSummary, IoError> {
        let mut s = DsecSummary::default();
        const STEP: u64 = 1 << 20;
        let mut a = 0;
        let mut prev: Option<i64> = None;
        while a < self.len() {
            let b = (a + STEP).min(self.len());
            let ev = self.read_range(a, b)?;
            if let (Some(p), Some(&f)) = (prev, ev.t.first()) {
                if f < p {
                    return Err(h5err(
                        &self.path,
                        "events/t",
                        format!(
                            "not sorted: event {a} ({f} µs) is before event {} ({p} µs)",
                            a - 1
                        ),
                    ));
                }
            }
            prev = ev.t.last().copied();
            s.add(&ev);
            a = b;
        }
        Ok(s)
    }
}

/// Counts and sums from a full pass over a stream ([`DsecEventFile::scan`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DsecSummary {
    pub events: u64,
    pub on: u64,
    pub off: u64,
    pub max_x: Option<u16>,
    pub max_y: Option<u16>,
    pub sum_x: u64,
    pub sum_y: u64,
    /// Sum of absolute times (µs).
    pub sum_t: i128,
    pub t_first: Option<i64>,
    pub t_last: Option<i64>,
}

impl DsecSummary {
    /// Add a batch.
    pub fn add(&mut self, ev: &Events) {
        if self.t_first.is_none() {
            self.t_first = ev.t.first().copied();
        }
        if let Some(&l) = ev.t.last() {
            self.t_last = Some(l);
        }
        self.events += ev.len() as u64;
        let on = ev.p.iter().map(|&v| v as u64).sum::<u64>();
        self.on += on;
        self.off += ev.len() as u64 - on;
        self.max_x = self.max_x.max(ev.x.iter().copied().max());
        self.max_y = self.max_y.max(ev.y.iter().copied().max());
        self.sum_x += ev.x.iter().map(|&v| v as u64).sum::<u64>();
        self.sum_y += ev.y.iter().map(|&v| v as u64).sum::<u64>();
        self.sum_t += ev.t.iter().map(|&v| v as i128).sum::<i128>();
    }

    /// 640 x 480 (DSEC), grown to hold every event if the data exceed it.
    pub fn sensor_size(&self) -> SensorSize {
        grow_to_fit(DSEC_SENSOR, self.max_x, self.max_y)
    }
}

/// `base`, grown so that pixel `(max_x, max_y)` lies inside it.
pub fn grow_to_fit(base: SensorSize, max_x: Option<u16>, max_y: Option<u16>) -> SensorSize {
    let w = max_x.map_or(0, |v| v as u32 + 1);
    let h = max_y.map_or(0, |v| v as u32 + 1);
    SensorSize::new(
        w.max(base.width as u32).min(u16::MAX as u32) as u16,
        h.max(base.height as u32).min(u16::MAX as u32) as u16,
    )
}

fn check_sorted(path: &Path, t: &[i64], base: u64) -> Result<(), IoError> {
    if let Some(i) = t.windows(2).position(|w| w[1] < w[0]) {
        return Err(h5err(
            path,
            "events/t",
            format!(
                "not sorted: event {} ({} µs) is before event {} ({} µs); DSEC files must be \
                 time-sorted",
                base + i as u64 + 1,
                t[i + 1],
                base + i as u64,
                t[i]
            ),
        ));
    }
    Ok(())
}

/// `t_offset`: scalar or shape (1,), any integer type; missing means 0.
fn read_t_offset(path: &Path, file: &hdf5::File) -> Result<i64, IoError> {
    if !file.link_exists("t_offset") {
        return Ok(0);
    }
    let ds = file
        .dataset("t_offset")
        .map_err(|e| h5err(path, "t_offset", format!("cannot open as a dataset: {e}")))?;
    let shape = ds.shape();
    if !(shape.is_empty() || shape == [1]) {
        return Err(h5err(
            path,
            "t_offset",
            format!("has shape {shape:?}; a scalar or shape (1,) is required"),
        ));
    }
    h5util::int_type(path, "t_offset", &ds)?;
    let v: i64 = if shape.is_empty() {
        ds.read_scalar::<i64>()
    } else {
        ds.read_raw::<i64>().map(|v| v[0])
    }
    .map_err(|e| h5err(path, "t_offset", format!("cannot read: {e}")))?;
    if v.unsigned_abs() >= 1 << 62 {
        return Err(h5err(
            path,
            "t_offset",
            format!("value {v} µs is implausibly large"),
        ));
    }
    Ok(v)
}

/// `ms_to_idx`: 1-D integer, non-decreasing, every entry <= the event count.
fn read_ms_to_idx(path: &Path, file: &hdf5::File, n: u64) -> Result<Vec<u64>, IoError> {
    let c = IntColumn::open(path, file, "ms_to_idx")?;
    if c.len > MAX_MS_TO_IDX {
        return Err(h5err(
            path,
            "ms_to_idx",
            format!(
                "has {} entries, more than the {MAX_MS_TO_IDX} accepted",
                c.len
            ),
        ));
    }
    let v = c.read_conv(path, 0..c.len, "an event index", |v| u64::try_from(v).ok())?;
    for (i, w) in v.windows(2).enumerate() {
        if w[1] < w[0] {
            return Err(h5err(
                path,
                "ms_to_idx",
                format!("decreases at entry {} ({} after {})", i + 1, w[1], w[0]),
            ));
        }
    }
    if let Some(&last) = v.last() {
        if last > n {
            return Err(h5err(
                path,
                "ms_to_idx",
                format!("last entry {last} is past the {n} events of events/t"),
            ));
        }
    }
    Ok(v)
}

/// Streams a DSEC file (or one window of it) in index order, in batches of at most `max`.
#[derive(Debug)]
pub struct DsecSource {
    file: DsecEventFile,
    next: u64,
    end: u64,
    last_t: Option<i64>,
}

impl DsecSource {
    pub fn file(&self) -> &DsecEventFile {
        &self.file
    }
}

impl EventSource for DsecSource {
    fn sensor_size(&self) -> Option<SensorSize> {
        Some(self.file.sensor)
    }

    fn next_batch(&mut self, max: usize) -> Result<Option<Events>, IoError> {
        if self.next >= self.end {
            return Ok(None);
        }
        let b = (self.next + max.max(1) as u64).min(self.end);
        let ev = self.file.read_range(self.next, b)?;
        if let (Some(prev), Some(&first)) = (self.last_t, ev.t.first()) {
            if first < prev {
                let msg = format!(
                    "not sorted: event {} ({first} µs) is before the previous one ({prev} µs)",
                    self.next
                );
                return Err(h5err(&self.file.path, "events/t", msg));
            }
        }
        self.last_t = ev.t.last().copied();
        self.next = b;
        // DSEC files carry no size: grow the declared one if the data exceed it.
        let (mx, my) = (ev.x.iter().copied().max(), ev.y.iter().copied().max());
        self.file.sensor = grow_to_fit(self.file.sensor, mx, my);
        Ok(Some(ev))
    }
}
