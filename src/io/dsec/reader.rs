//! Reading DSEC `events.h5`: metadata at open, windowed hyperslab reads through
//! `ms_to_idx`, and a streaming [`EventSource`].

use super::fastread::{self, FastColumn};
use super::h5util::{self, check_sorted, h5err, IntColumn, IntType};
use crate::events::{Events, Micros, SensorSize};
use crate::io::{EventSource, IoError};
use std::ops::Range;
use std::path::{Path, PathBuf};

mod meta;
use meta::{fast_columns, read_ms_to_idx, read_t_offset};

/// DSEC's event camera (Prophesee Gen3.1): the size used when the file declares none.
pub const DSEC_SENSOR: SensorSize = SensorSize::new(640, 480);

/// Largest `ms_to_idx` accepted before allocating (1e8 ms, about 28 hours).
pub(crate) const MAX_MS_TO_IDX: u64 = 100_000_000;

/// Entries of `ms_to_idx` accepted past the last event's millisecond (ten minutes; at
/// most 4.8 MB allocated for a corrupt shape). snowkey's writer pads the table to the
/// recording's end, at most this far past the last event.
pub(crate) const MS_TO_IDX_SLACK: u64 = 600_001;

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
    /// x, y, t, p through direct chunk reads, when all four allow it.
    fast: Option<[FastColumn; 4]>,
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
        // ms_to_idx has one entry per millisecond of the recording: bound its length by the
        // last event's time (plus ten minutes, MS_TO_IDX_SLACK) before reading it, so a corrupt shape cannot
        // make the reader allocate for it (a fuzz finding).
        let span_ms = match t.len {
            0 => 0,
            n => h5util::read_time(path, &t, n - 1..n, 0)?[0].max(0) / 1000,
        };
        let max_ms = (span_ms as u64)
            .saturating_add(MS_TO_IDX_SLACK)
            .min(MAX_MS_TO_IDX);
        let ms_to_idx = read_ms_to_idx(path, &file, t.len, max_ms)?;
        let fast = fast_columns(path, &file, [&x, &y, &t, &p])?;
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
            fast,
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
        self.read_range_max(a, b).map(|(ev, _)| ev)
    }

    /// [`Self::read_range`] plus the largest x and y read.
    fn read_range_max(&self, a: u64, b: u64) -> Result<(Events, [Option<u16>; 2]), IoError> {
        if let Some(f) = &self.fast {
            let (ev, rep) = self.read_fast(f, a..b, false, false)?;
            return Ok((ev, [rep[1].max, rep[2].max]));
        }
        let t = h5util::read_time(&self.path, &self.t, a..b, self.t_offset)?;
        let x = h5util::read_u16(&self.path, &self.x, a..b)?;
        let y = h5util::read_u16(&self.path, &self.y, a..b)?;
        let p = h5util::read_polarity(&self.path, &self.p, a..b)?;
        if t.windows(2).any(|w| w[1] < w[0]) {
            // Name the stored (relative) times, as the windowed reads do.
            let rel: Vec<i64> = t.iter().map(|&v| v - self.t_offset).collect();
            check_sorted(&self.path, &rel, a)?;
        }
        let max = [x.iter().copied().max(), y.iter().copied().max()];
        Ok((Events { x, y, t, p }, max))
    }

    /// Events `r` through the direct chunk reads: decoding, conversion and checks run in
    /// parallel per chunk, straight into the output vectors. With `peek`, the report of
    /// the time job (index 0) also holds the stored times of events `r.start - 1` and
    /// `r.end`. Reports: t, x, y, p.
    fn read_fast(
        &self,
        f: &[FastColumn; 4],
        r: Range<u64>,
        peek: bool,
        times_only: bool,
    ) -> Result<(Events, Vec<fastread::JobReport>), IoError> {
        use fastread::{uninit_slice, Dest, Job};
        let n = (r.end.saturating_sub(r.start)) as usize;
        let (mut t, mut x, mut y, mut p) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        // Times only: relative (no offset), the other columns stay empty.
        let (off, cols) = if times_only {
            (0, 0)
        } else {
            (self.t_offset, n)
        };
        // SAFETY: `read_converted` writes every element of each destination or returns an
        // error; the lengths are set only after it succeeded (else the vectors stay empty).
        // The element types are plain integers.
        unsafe {
            let job = |col, dest| Job {
                col,
                range: r.clone(),
                dest,
                peek: false,
            };
            let mut jobs = vec![Job {
                peek,
                ..job(&f[2], Dest::Time(uninit_slice(&mut t, n), off))
            }];
            if !times_only {
                jobs.push(job(&f[0], Dest::Coord(uninit_slice(&mut x, n))));
                jobs.push(job(&f[1], Dest::Coord(uninit_slice(&mut y, n))));
                jobs.push(job(&f[3], Dest::Pol(uninit_slice(&mut p, n))));
            }
            let rep = fastread::read_converted(&self.path, jobs)?;
            t.set_len(n);
            x.set_len(cols);
            y.set_len(cols);
            p.set_len(cols);
            Ok((Events { x, y, t, p }, rep))
        }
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

    /// Whether reads go through direct chunk reads with parallel Blosc decoding (every
    /// column chunked, little-endian, Blosc-only or unfiltered) rather than `H5Dread`.
    pub fn uses_fast_path(&self) -> bool {
        self.fast.is_some()
    }

    /// Read through `H5Dread` from now on (the reference path; for tests and comparisons).
    pub fn disable_direct_reads(&mut self) {
        self.fast = None;
    }

    /// Relative times of events `r` (no offset added).
    fn read_t_rel(&self, r: Range<u64>) -> Result<Vec<i64>, IoError> {
        match &self.fast {
            Some(f) => Ok(self.read_fast(f, r, false, true)?.0.t),
            None => h5util::read_time(&self.path, &self.t, r, 0),
        }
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

    /// The official slicer's conservative look-up for the absolute window `[t0, t1)`:
    /// relative bounds, `ms_to_idx[floor(t0/1000)]` and `ms_to_idx[ceil(t1/1000)]`
    /// (clamped). `None` for an empty window or file.
    fn lookup(&self, t0: Micros, t1: Micros) -> Option<Lookup> {
        if t1 <= t0 || self.is_empty() {
            return None;
        }
        let r0 = t0.0.saturating_sub(self.t_offset);
        let r1 = t1.0.saturating_sub(self.t_offset);
        let ms0 = r0.div_euclid(1000);
        let ms1 = r1.div_euclid(1000) + i64::from(r1.rem_euclid(1000) != 0);
        let i0 = self.ms_index(ms0);
        let i1 = self.ms_index(ms1).max(i0);
        // One extra event on each side to check ms_to_idx against events/t.
        let lo = i0.saturating_sub(1);
        let hi = (i1 + 1).min(self.len());
        Some(Lookup {
            r0,
            r1,
            ms0,
            ms1,
            i0,
            i1,
            lo,
            hi,
        })
    }

    /// Check the look-up against the times `t` of events `[lk.lo, lk.hi)` and refine it:
    /// returns the window's offsets `[a, b)` relative to `lk.i0`.
    fn refine(&self, lk: &Lookup, t: &[i64]) -> Result<(usize, usize), IoError> {
        check_sorted(&self.path, t, lk.lo)?;
        let at = |i: u64| {
            i.checked_sub(lk.lo)
                .and_then(|k| t.get(k as usize))
                .copied()
        };
        self.check_lookup(&at, lk.i0, lk.ms0)?;
        self.check_lookup(&at, lk.i1, lk.ms1)?;
        let inner = &t[(lk.i0 - lk.lo) as usize..(lk.i1 - lk.lo) as usize];
        let a = inner.partition_point(|&v| v < lk.r0);
        let b = inner.partition_point(|&v| v < lk.r1).max(a);
        Ok((a, b))
    }

    /// `ms_to_idx[ms] = i` must hold `t[i - 1] < ms * 1000 <= t[i]` for the events read
    /// (`at(k)`: relative time of event `k`, if it was read).
    fn check_lookup(
        &self,
        at: &dyn Fn(u64) -> Option<i64>,
        i: u64,
        ms: i64,
    ) -> Result<(), IoError> {
        if ms < 0 || ms as usize >= self.ms_to_idx.len() {
            return Ok(());
        }
        let edge = ms.saturating_mul(1000);
        let before_ok = i == 0 || at(i - 1).is_none_or(|v| v < edge);
        let at_ok = at(i).is_none_or(|v| v >= edge);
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

    /// Events with `t0 <= t < t1` (absolute µs), by the official slicer's rule (see
    /// `docs/dsec-io.md`). Reads only the chunks the window needs.
    pub fn read_window(&self, t0: Micros, t1: Micros) -> Result<Events, IoError> {
        let Some(lk) = self.lookup(t0, t1) else {
            return Ok(Events::new());
        };
        let Some(f) = &self.fast else {
            let r = self.window_range(t0, t1)?;
            return self.read_range(r.start, r.end);
        };
        let off = self.t_offset;
        // 1. The exact start: the events of the window's first millisecond, [i0, j) (j:
        // the first event of the next one), hold it. One chunk of times, usually still
        // decoded from the previous window; this saves moving the whole window afterwards.
        let j = self.ms_index(lk.ms0 + 1).clamp(lk.i0, lk.i1);
        let (head, hb, ha) = self.read_fast_checked(f, lk.i0..j, true)?;
        let at = |i: u64| -> Option<i64> {
            if lk.i0 > 0 && i == lk.i0 - 1 {
                hb
            } else if i == j {
                ha
            } else if (lk.i0..j).contains(&i) {
                Some(head.t[(i - lk.i0) as usize])
            } else {
                None
            }
        };
        self.check_lookup(&at, lk.i0, lk.ms0)?;
        if j < lk.i1 {
            self.check_lookup(&at, j, lk.ms0 + 1)?;
        }
        let a = lk.i0 + head.t.partition_point(|&v| v < lk.r0) as u64;
        // 2. One parallel pass over [a, i1), converted and checked per chunk, then cut at
        // the exact end.
        let (mut ev, pb, pa) = self.read_fast_checked(f, a..lk.i1, false)?;
        let at = |i: u64| -> Option<i64> {
            if a > 0 && i == a - 1 {
                pb
            } else if i == lk.i1 {
                pa
            } else if (a..lk.i1).contains(&i) {
                Some(ev.t[(i - a) as usize] - off)
            } else {
                None
            }
        };
        self.check_lookup(&at, lk.i1, lk.ms1)?;
        let b = ev.t.partition_point(|&v| v - off < lk.r1);
        ev.t.truncate(b);
        ev.x.truncate(b);
        ev.y.truncate(b);
        ev.p.truncate(b);
        Ok(ev)
    }

    /// Events `r` through the direct reads (with `times_only`, only their times, relative)
    /// with the relative times of the neighbours `r.start - 1` and `r.end` (those that
    /// exist), checked in order with them.
    fn read_fast_checked(
        &self,
        f: &[FastColumn; 4],
        r: Range<u64>,
        times_only: bool,
    ) -> Result<(Events, Option<i64>, Option<i64>), IoError> {
        let (ev, rep) = self.read_fast(f, r.clone(), true, times_only)?;
        let path = &self.path;
        let rel = |v: Option<i128>, at: u64| -> Result<Option<i64>, IoError> {
            v.map(|v| {
                i64::try_from(v).map_err(|_| {
                    h5err(
                        path,
                        "events/t",
                        format!("value {v} at index {at} exceeds i64"),
                    )
                })
            })
            .transpose()
        };
        let before = rel(rep[0].before, r.start.saturating_sub(1))?;
        let after = rel(rep[0].after, r.end)?;
        let off = if times_only { 0 } else { self.t_offset };
        let first = ev.t.first().map(|&v| v - off).or(after);
        let last = ev.t.last().map(|&v| v - off).or(before);
        for (i, a, b) in [
            (r.start.wrapping_sub(1), before, first),
            (r.end.wrapping_sub(1), last, after),
        ] {
            if let (Some(a), Some(b)) = (a, b) {
                if b < a {
                    check_sorted(path, &[a, b], i)?;
                }
            }
        }
        Ok((ev, before, after))
    }

    /// Index range `[a, b)` of the window `[t0, t1)` (absolute µs).
    pub fn window_range(&self, t0: Micros, t1: Micros) -> Result<Range<u64>, IoError> {
        let Some(lk) = self.lookup(t0, t1) else {
            return Ok(0..0);
        };
        let t = self.read_t_rel(lk.lo..lk.hi)?;
        let (a, b) = self.refine(&lk, &t)?;
        Ok(lk.i0 + a as u64..lk.i0 + b as u64)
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
pub use crate::events::EventSummary as DsecSummary;

impl DsecSummary {
    /// 640 x 480 (DSEC), grown to hold every event if the data exceed it.
    pub fn sensor_size(&self) -> SensorSize {
        grow_to_fit(DSEC_SENSOR, self.max_x, self.max_y)
    }
}

/// `base`, grown so that pixel `(max_x, max_y)` lies inside it.
/// An error when a coordinate is 65535: no `u16` sensor size (at most 65535 pixels, so
/// coordinates up to 65534) can hold it (a fuzz finding: such an event was reported
/// outside its source's size).
pub(crate) fn check_fits(
    path: &Path,
    prefix: &str,
    max_x: Option<u16>,
    max_y: Option<u16>,
) -> Result<(), IoError> {
    for (axis, m) in [("x", max_x), ("y", max_y)] {
        if m == Some(u16::MAX) {
            return Err(h5err(
                path,
                &format!("{prefix}{axis}"),
                "holds 65535, beyond the largest sensor (65535 pixels: coordinates 0..=65534)",
            ));
        }
    }
    Ok(())
}

pub fn grow_to_fit(base: SensorSize, max_x: Option<u16>, max_y: Option<u16>) -> SensorSize {
    let w = max_x.map_or(0, |v| v as u32 + 1);
    let h = max_y.map_or(0, |v| v as u32 + 1);
    SensorSize::new(
        w.max(base.width as u32).min(u16::MAX as u32) as u16,
        h.max(base.height as u32).min(u16::MAX as u32) as u16,
    )
}

/// The conservative look-up of a window (relative times, ms entries, indices).
#[derive(Debug, Clone, Copy)]
struct Lookup {
    r0: i64,
    r1: i64,
    ms0: i64,
    ms1: i64,
    i0: u64,
    i1: u64,
    lo: u64,
    hi: u64,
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
        let (ev, [mx, my]) = self.file.read_range_max(self.next, b)?;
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
        check_fits(&self.file.path, "events/", mx, my)?;
        self.file.sensor = grow_to_fit(self.file.sensor, mx, my);
        Ok(Some(ev))
    }
}
