//! Snow clips with bounded memory: a recording is never held whole. Opening a clip reads
//! only its metadata (sensor size, first and last event time; one streaming pass for
//! formats without an index); a sample then reads just the source time ranges its layers
//! need: DSEC `events.h5` through `ms_to_idx` (only the chunks of the window), other
//! formats (Prophesee RAW EVT 2/3, DAT, CSV, NumPy, EVSnow h5) through their streaming
//! decoders, skipping the events before the ranges and stopping after the last one.
//! Simulated snowfall is streamed, one simulator batch at a time, into a DSEC `events.h5`
//! in the run's scratch folder and then read like a recording, so a clip costs disk, not
//! memory (a 600 ms demo clip is ~8e6 events, ~110 MB as [`Events`]; issue 20).

use super::PipelineError;
use crate::events::{Events, Micros, SensorSize};
use crate::io::dsec::{DsecEventFile, DsecWriteOptions, DsecWriter};
use crate::io::OpenOptions;
use crate::simulate::SnowParams;
use std::path::{Path, PathBuf};

/// Events per batch of the streaming decoders (the decode buffer, ~1 MB of events).
const BATCH: usize = 1 << 16;

/// Compression of simulated clips written to scratch or the cache: Blosc-lz4. Every
/// sample reads its clip range back (~2e6 events at the demo's snowfall), and lz4 decodes
/// a third faster than zstd:1 for 1.4x the bytes (a 300 ms 640 x 480 clip: 10.6e6 events,
/// `snowkey inspect` 0.21 s CPU against 0.32 s; 55 MB against 40 MB).
const SCRATCH_COMPRESSION: crate::io::Compression = crate::io::Compression::Lz4(5);

/// Part of a cached simulated clip's key: how the file is written (bump on change).
pub const FORMAT: &[u8] = b"dsec-events-h5 lz4-5";

/// A snow clip, in its own sensor frame and source time.
#[derive(Debug)]
pub struct ClipEvents {
    pub size: SensorSize,
    /// First and last usable source µs: the clip is `[start, end)`.
    pub start: Micros,
    pub end: Micros,
    /// Path for the metadata (`sim:<name>` for simulated clips).
    pub label: String,
    data: ClipData,
}

#[derive(Debug)]
enum ClipData {
    /// Simulated snowfall, time-sorted.
    Memory(Events),
    /// A DSEC `events.h5` (a recording, or simulated snowfall written to scratch):
    /// windows through `ms_to_idx`. Opened once and shared by every reader, so that its
    /// chunk locations are looked up once per clip, not once per sample.
    Dsec(Box<DsecEventFile>),
    /// Any other format: one streaming pass per read.
    Stream(PathBuf, OpenOptions),
}

fn is_dsec_h5(path: &Path) -> Result<bool, PipelineError> {
    Ok(crate::io::detect::is_hdf5_file(path)? && crate::io::detect::hdf5_kind(path)? == "dsec")
}

impl ClipEvents {
    /// Simulated events held in memory.
    pub fn memory(
        events: Events,
        size: SensorSize,
        start: Micros,
        end: Micros,
        label: String,
    ) -> Self {
        Self {
            size,
            start,
            end,
            label,
            data: ClipData::Memory(events),
        }
    }

    /// Simulate a snowfall into `scratch` (a DSEC `events.h5`, written batch by batch, so
    /// memory stays at one simulator batch) and open it as a clip covering
    /// `[start, start + duration)` of `params`. The file must outlive the clip; the caller
    /// owns (and removes) it.
    pub fn simulated(
        params: &SnowParams,
        scratch: &Path,
        label: String,
    ) -> Result<Self, PipelineError> {
        let opts = DsecWriteOptions {
            compression: SCRATCH_COMPRESSION,
            ..Default::default()
        };
        let mut w = DsecWriter::create(scratch, opts)?;
        crate::simulate::simulate_snow(params, &mut |b| Ok(w.write(&b, None)?))?;
        w.finish()?;
        Self::simulated_at(params, scratch, label)
    }

    /// A simulated clip already written to `file` (by [`ClipEvents::simulated`] with the
    /// same `params`, e.g. a cache entry).
    pub fn simulated_at(
        params: &SnowParams,
        file: &Path,
        label: String,
    ) -> Result<Self, PipelineError> {
        Ok(Self {
            size: params.size,
            start: params.start,
            end: params.start + params.duration,
            label,
            data: ClipData::Dsec(Box::new(DsecEventFile::open(file)?)),
        })
    }

    /// Open a recording: `start_us` / `end_us` are relative to its first event (`None`:
    /// from the first event / to after the last); `size` overrides the file's sensor size.
    pub fn recording(
        path: &Path,
        size: Option<SensorSize>,
        start_us: Option<Micros>,
        end_us: Option<Micros>,
    ) -> Result<Self, PipelineError> {
        let opts = OpenOptions {
            size,
            ..Default::default()
        };
        let (data, found, first, last) = if is_dsec_h5(path)? {
            let f = DsecEventFile::open(path)?;
            let (found, first, last) = (Some(f.sensor_size()), f.first_t(), f.last_t());
            (ClipData::Dsec(Box::new(f)), found, first, last)
        } else {
            let mut src = crate::io::open_events(path, &opts)?;
            let (mut first, mut last) = (None, None);
            // Without an index, the last time needs one pass (bounded: one batch at a time);
            // with `end_us` given, only the first batch is needed.
            while let Some(b) = src.next_batch(BATCH)? {
                first = first.or(b.first_t());
                last = b.last_t().or(last);
                if end_us.is_some() && first.is_some() {
                    break;
                }
            }
            (
                ClipData::Stream(path.to_path_buf(), opts.clone()),
                src.sensor_size(),
                first,
                last,
            )
        };
        let size = size.or(found).ok_or_else(|| PipelineError::Missing {
            stage: "snow",
            what: format!(
                "{}: sensor size unknown (give width/height in the recipe clip)",
                path.display()
            ),
        })?;
        let first = first.unwrap_or_default();
        let a = start_us.map_or(first, |s| first + s);
        let b = end_us.map_or(last.unwrap_or_default() + Micros(1), |e| first + e);
        Ok(Self {
            size,
            start: a,
            end: b,
            label: path.display().to_string(),
            data,
        })
    }

    /// The events of each source range `[a, b)` (clipped to the clip's own range), one
    /// time-sorted batch per range, reading only what the ranges need.
    pub fn read_ranges(&self, ranges: &[(Micros, Micros)]) -> Result<Vec<Events>, PipelineError> {
        let r = self.range_reader(ranges)?;
        (0..ranges.len())
            .map(|i| r.read(i, ranges[i].0, ranges[i].1))
            .collect()
    }

    /// A reader of the source ranges `[a, b)` (clipped to the clip's own range) in pieces:
    /// DSEC `events.h5` (recordings and simulated clips) are read piece by piece through
    /// `ms_to_idx`, so memory follows the piece; formats without an index are decoded in
    /// one streaming pass over all ranges when the reader is made (their events are held).
    pub fn range_reader(
        &self,
        ranges: &[(Micros, Micros)],
    ) -> Result<RangeReader<'_>, PipelineError> {
        let clipped: Vec<(Micros, Micros)> = ranges
            .iter()
            .map(|&(a, b)| (a.max(self.start), b.min(self.end)))
            .collect();
        let data = match &self.data {
            ClipData::Memory(ev) => ReaderData::Memory(ev),
            ClipData::Dsec(f) => ReaderData::Dsec(f),
            ClipData::Stream(path, opts) => ReaderData::Held(stream_ranges(path, opts, &clipped)?),
        };
        Ok(RangeReader { clipped, data })
    }
}

/// Reads pieces of the source ranges of a [`ClipEvents`] ([`ClipEvents::range_reader`]).
pub struct RangeReader<'a> {
    clipped: Vec<(Micros, Micros)>,
    data: ReaderData<'a>,
}

enum ReaderData<'a> {
    Memory(&'a Events),
    Dsec(&'a DsecEventFile),
    /// One batch per range, decoded when the reader was made.
    Held(Vec<Events>),
}

impl RangeReader<'_> {
    /// The events of `[a, b)` within range `i` (clipped to the range, which is clipped to
    /// the clip), time-sorted. Consecutive pieces of a range give the events of the range
    /// once each.
    pub fn read(&self, i: usize, a: Micros, b: Micros) -> Result<Events, PipelineError> {
        let Some(&(ra, rb)) = self.clipped.get(i) else {
            return Ok(Events::new());
        };
        let (a, b) = (a.max(ra), b.min(rb));
        if b <= a {
            return Ok(Events::new());
        }
        match &self.data {
            ReaderData::Memory(ev) => Ok(ev.window(a, b)),
            ReaderData::Dsec(f) => Ok(f.read_window(a, b)?),
            ReaderData::Held(held) => Ok(held[i].window(a, b)),
        }
    }
}

/// One streaming pass: keep the events of every range, stop after the last range ends.
fn stream_ranges(
    path: &Path,
    opts: &OpenOptions,
    ranges: &[(Micros, Micros)],
) -> Result<Vec<Events>, PipelineError> {
    let mut out = vec![Events::new(); ranges.len()];
    let stop = ranges.iter().filter(|(a, b)| b > a).map(|r| r.1).max();
    let Some(stop) = stop else {
        return Ok(out);
    };
    let mut src = crate::io::open_events(path, opts)?;
    while let Some(b) = src.next_batch(BATCH)? {
        for (o, &(a, e)) in out.iter_mut().zip(ranges) {
            if e > a {
                o.extend_from(&b.window(a, e));
            }
        }
        if b.last_t().is_some_and(|t| t >= stop) {
            break;
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn memory_ranges_are_clipped_to_the_clip() {
        let mut ev = Events::new();
        for t in 0..100 {
            ev.push(1, 2, t * 10, 1);
        }
        let c = ClipEvents::memory(
            ev,
            SensorSize::new(4, 4),
            Micros(100),
            Micros(500),
            "m".into(),
        );
        let r = c
            .read_ranges(&[
                (Micros(0), Micros(150)),
                (Micros(480), Micros(900)),
                (Micros(7), Micros(3)),
            ])
            .unwrap();
        assert_eq!(r[0].t, vec![100, 110, 120, 130, 140]);
        assert_eq!(r[1].t, vec![480, 490]);
        assert!(r[2].is_empty());
    }
}
