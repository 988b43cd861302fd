//! Writing DSEC `events.h5` as a stream: resizable chunked datasets (Blosc-zstd by
//! default) whose chunks are compressed in parallel (`h5write::ColumnWriter`), `ms_to_idx`
//! built incrementally, temp name renamed into place on `finish`.
//!
//! `ms_to_idx[ms]` is the first index with `t >= ms * 1000` (relative µs), and the table
//! runs to `ceil(end / 1000)` inclusive, where `end` is the recording's end (exclusive:
//! at least the last event + 1 µs, or what [`DsecWriter::cover_until`] sets), so DSEC's
//! `EventSlicer` (which refuses a window whose `ceil(t1 / 1000)` is not an entry) serves
//! every window up to the end; the entries past the last event equal the event count.

use super::h5util::h5err;
use super::h5write::{ColumnWriter, Compression, TempOutput, WriteQueue};
use super::reader::{MAX_MS_TO_IDX, MS_TO_IDX_SLACK};
use crate::events::Events;
use crate::io::{EventSink, IoError};
use std::path::{Path, PathBuf};

/// Options of [`DsecWriter`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DsecWriteOptions {
    /// `t_offset` in µs; `None` takes the first event's time (0 for an empty stream).
    pub t_offset: Option<i64>,
    /// Also write `events/label` (u8), one per event; every `write` must then pass labels.
    pub with_label: bool,
    /// Chunk length (elements) of the event datasets; DSEC uses 16384.
    pub chunk: usize,
    /// Compression of every dataset ([`Compression::DEFAULT`]: Blosc zstd, byte shuffle).
    pub compression: Compression,
}

impl Default for DsecWriteOptions {
    fn default() -> Self {
        Self {
            t_offset: None,
            with_label: false,
            chunk: 16384,
            compression: Compression::DEFAULT,
        }
    }
}

/// Streaming writer of a DSEC-layout `events.h5`. Memory is bounded by one chunk per
/// dataset. Dropping it without [`DsecWriter::finish`] leaves no file behind.
pub struct DsecWriter {
    path: PathBuf,
    opts: DsecWriteOptions,
    x: ColumnWriter<u16>,
    y: ColumnWriter<u16>,
    t: ColumnWriter<u32>,
    p: ColumnWriter<u8>,
    label: Option<ColumnWriter<u8>>,
    ms_to_idx: ColumnWriter<u64>,
    t_offset: Option<i64>,
    last_t: Option<i64>,
    /// Recording end (absolute µs, exclusive) set by [`DsecWriter::cover_until`].
    end: Option<i64>,
    /// Relative times of the current batch (reused).
    rel: Vec<u32>,
    file: hdf5::File,
    // Declared last: dropped after the HDF5 handles are closed.
    out: TempOutput,
}

impl DsecWriter {
    /// Start writing `path` (through a temporary file in the same folder).
    pub fn create(path: impl AsRef<Path>, opts: DsecWriteOptions) -> Result<Self, IoError> {
        let path = path.as_ref();
        let out = TempOutput::new(path)?;
        let file = super::h5write::create_file(out.tmp_path(), path)?;
        let g = file
            .create_group("events")
            .map_err(|e| h5err(path, "events", format!("cannot create: {e}")))?;
        let comp = opts.compression;
        let c = opts.chunk;
        let queue = WriteQueue::new();
        let label = if opts.with_label {
            Some(ColumnWriter::create(
                path,
                &g,
                "label",
                "events/label",
                c,
                comp,
                &queue,
            )?)
        } else {
            None
        };
        Ok(Self {
            path: path.to_path_buf(),
            opts,
            x: ColumnWriter::create(path, &g, "x", "events/x", c, comp, &queue)?,
            y: ColumnWriter::create(path, &g, "y", "events/y", c, comp, &queue)?,
            t: ColumnWriter::create(path, &g, "t", "events/t", c, comp, &queue)?,
            p: ColumnWriter::create(path, &g, "p", "events/p", c, comp, &queue)?,
            label,
            ms_to_idx: ColumnWriter::create(
                path,
                &file,
                "ms_to_idx",
                "ms_to_idx",
                4096,
                comp,
                &queue,
            )?,
            t_offset: opts.t_offset,
            last_t: None,
            end: None,
            rel: Vec::new(),
            file,
            out,
        })
    }

    /// Events written so far.
    pub fn len(&self) -> u64 {
        self.t.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Append a time-sorted batch (continuing the previous one), with one label per event
    /// when the writer was created `with_label`.
    pub fn write(&mut self, ev: &Events, labels: Option<&[u8]>) -> Result<(), IoError> {
        self.check_batch(ev, labels)?;
        let Some(&first) = ev.t.first() else {
            return Ok(());
        };
        let off = *self.t_offset.get_or_insert(first);
        let base = self.len();
        // The batch is sorted: its first and last times bound the relative times.
        let last = *ev.t.last().expect("non-empty");
        if u32::try_from(first - off).is_err() || u32::try_from(last - off).is_err() {
            let t = *ev
                .t
                .iter()
                .find(|&&t| u32::try_from(t - off).is_err())
                .expect("an event outside the range");
            let r = t - off;
            return Err(h5err(
                &self.path,
                "events/t",
                format!(
                    "event at {t} µs is {r} µs from t_offset {off} µs, outside the u32 \
                     range DSEC stores (split the stream or choose another t_offset)"
                ),
            ));
        }
        let mut rel = std::mem::take(&mut self.rel);
        rel.clear();
        rel.extend(ev.t.iter().map(|&t| (t - off) as u32));
        // ms_to_idx[ms] = first index with t >= ms * 1000 (searchsorted left).
        while (self.ms_to_idx.len() as i64) * 1000 <= last - off {
            let at = self.ms_to_idx.len() as i64 * 1000;
            let i = rel.partition_point(|&r| (r as i64) < at);
            self.ms_to_idx.push(&self.path, base + i as u64)?;
        }
        self.x.extend(&self.path, &ev.x)?;
        self.y.extend(&self.path, &ev.y)?;
        self.t.extend(&self.path, &rel)?;
        self.rel = rel;
        self.p.extend(&self.path, &ev.p)?;
        if let (Some(l), Some(v)) = (self.label.as_mut(), labels) {
            l.extend(&self.path, v)?;
        }
        self.last_t = ev.t.last().copied();
        Ok(())
    }

    /// The recording lasts until `end` µs (absolute, exclusive; the latest of several calls
    /// counts): `ms_to_idx` gets entries up to `ceil((end - t_offset) / 1000)`, so a window
    /// ending there can be sliced through it. Without a call (or with an earlier `end`) the
    /// table covers the last event + 1 µs. Ignored when no `t_offset` is known by `finish`
    /// (no events and none given).
    pub fn cover_until(&mut self, end: i64) {
        self.end = Some(self.end.map_or(end, |e| e.max(end)));
    }

    /// Pad `ms_to_idx` with the event count up to `ceil(end / 1000)` (relative), at most
    /// [`MS_TO_IDX_SLACK`] entries past the last event's millisecond (the reader's bound).
    fn pad_ms_to_idx(&mut self) -> Result<(), IoError> {
        let Some(off) = self.t_offset else {
            return Ok(());
        };
        let ends = [self.last_t.map(|t| t + 1), self.end];
        let Some(end) = ends.into_iter().flatten().max() else {
            return Ok(());
        };
        let rel = end - off;
        if rel <= 0 {
            return Ok(());
        }
        let last_ms = self.last_t.map_or(0, |t| ((t - off) / 1000) as u64);
        let want = ((rel as u64).div_ceil(1000) + 1)
            .min(last_ms.saturating_add(MS_TO_IDX_SLACK))
            .min(MAX_MS_TO_IDX);
        let n = self.len();
        while self.ms_to_idx.len() < want {
            self.ms_to_idx.push(&self.path, n)?;
        }
        Ok(())
    }

    fn check_batch(&self, ev: &Events, labels: Option<&[u8]>) -> Result<(), IoError> {
        let path = &self.path;
        ev.validate_sorted()
            .map_err(|e| h5err(path, "events", format!("input: {e}")))?;
        if let (Some(prev), Some(&first)) = (self.last_t, ev.t.first()) {
            if first < prev {
                return Err(h5err(
                    path,
                    "events/t",
                    format!("input goes back in time across batches ({first} µs after {prev} µs)"),
                ));
            }
        }
        match (self.opts.with_label, labels) {
            (true, Some(l)) if l.len() != ev.len() => Err(h5err(
                path,
                "events/label",
                format!("{} labels for {} events", l.len(), ev.len()),
            )),
            (true, None) => Err(h5err(
                path,
                "events/label",
                "the writer was created with labels; pass one label per event",
            )),
            (false, Some(_)) => Err(h5err(
                path,
                "events/label",
                "labels given but the writer was created without `with_label`",
            )),
            _ => Ok(()),
        }
    }

    /// Flush everything, write `t_offset`, close and rename into place.
    pub fn finish(mut self) -> Result<(), IoError> {
        let path = self.path.clone();
        self.x.finish(&path)?;
        self.y.finish(&path)?;
        self.t.finish(&path)?;
        self.p.finish(&path)?;
        if let Some(l) = self.label.as_mut() {
            l.finish(&path)?;
        }
        self.pad_ms_to_idx()?;
        self.ms_to_idx.finish(&path)?;
        let off = self.t_offset.unwrap_or(0);
        self.file
            .new_dataset::<i64>()
            .create("t_offset")
            .and_then(|d| d.write_scalar(&off))
            .map_err(|e| h5err(&path, "t_offset", format!("cannot write: {e}")))?;
        let DsecWriter {
            x,
            y,
            t,
            p,
            label,
            ms_to_idx,
            file,
            out,
            ..
        } = self;
        drop((x, y, t, p, label, ms_to_idx));
        file.close()
            .map_err(|e| h5err(&path, "/", format!("closing failed: {e}")))?;
        out.persist()
    }
}

impl EventSink for DsecWriter {
    fn write(&mut self, events: &Events) -> Result<(), IoError> {
        DsecWriter::write(self, events, None)
    }

    fn finish(self: Box<Self>) -> Result<(), IoError> {
        DsecWriter::finish(*self)
    }
}
