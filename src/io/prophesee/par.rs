//! Parallel decoding of EVT 3.0 and EVT 2.0 payloads, event for event equal to the
//! sequential decoder ([`super::BlockReader`]) whatever the block size.
//!
//! The payload is read in large sequential waves (`ways` blocks of `block` bytes, one
//! buffer reused). Block 0 of a wave continues the decoder state carried from the previous
//! wave. Every other block `k` first resynchronises: a fresh decoder takes words from the
//! block's start `P_k` until its state no longer depends on earlier words (EVT 3.0: a
//! TIME_HIGH, then a Y_ADDR and a VECT_BASE_X; EVT 2.0: a TIME_HIGH), at `R_k`. Block `k`
//! then decodes `[R_k, R_(k+1))`: the worker of block `k - 1` decodes past its end up to
//! `R_k`, so every word is decoded exactly once, with the sequential decoder's state. The
//! only state a resynchronised decoder cannot know is how many times the time high rolled
//! over before `R_k`; each block counts its own, and a serial pass over the blocks (in
//! order) adds the earlier blocks' counts to its times. Counters (dropped, triggers,
//! backward steps) are summed over the blocks, backward steps across block seams included.
//!
//! `snowkey inspect` wants only counts and sums: [`EventSource::summarize_rest`] decodes
//! into a [`Tally`] per block (no event arrays written) and merges them in order.

use super::evt2::Evt2Decoder;
use super::evt3::Evt3Decoder;
use super::raw::WordDecoder;
use crate::events::{EventSummary, Events, SensorSize, Tally};
use crate::io::{DecodeReport, EventSource, IoError};
use rayon::prelude::*;
use std::collections::VecDeque;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Bytes per block: ~256 k events of a typical EVT 3.0 recording.
pub const PAR_BLOCK_BYTES: usize = 1 << 20;

/// [`EventSource::summarize_rest`] decodes blocks this many times larger.
const TALLY_BLOCKS: usize = 4;

/// A word decoder that can start in the middle of a stream (see the module docs).
pub trait ResyncDecoder: WordDecoder + Clone + Sync {
    /// Microseconds one rollover of the time high adds.
    const LOOP_US: i64;
    /// Take words of `bytes` (whole words; state carries across calls) until the state
    /// depends on no earlier word but the rollover count; `Some(bytes taken)` when that
    /// point is in `bytes`. Emits nothing.
    fn sync(&mut self, bytes: &[u8]) -> Option<usize>;
    /// Rollovers counted so far.
    fn loops(&self) -> i64;
    /// Count `n` more rollovers.
    fn add_loops(&mut self, n: i64);
    /// Decode whole words of `bytes` into a running summary.
    fn tally(&mut self, bytes: &[u8], out: &mut Tally);
}

impl ResyncDecoder for Evt3Decoder {
    const LOOP_US: i64 = 1 << 24;
    fn sync(&mut self, bytes: &[u8]) -> Option<usize> {
        Evt3Decoder::sync(self, bytes)
    }
    fn loops(&self) -> i64 {
        Evt3Decoder::loops(self)
    }
    fn add_loops(&mut self, n: i64) {
        Evt3Decoder::add_loops(self, n)
    }
    fn tally(&mut self, bytes: &[u8], out: &mut Tally) {
        Evt3Decoder::tally(self, bytes, out)
    }
}

impl ResyncDecoder for Evt2Decoder {
    const LOOP_US: i64 = 1 << 34;
    fn sync(&mut self, bytes: &[u8]) -> Option<usize> {
        Evt2Decoder::sync(self, bytes)
    }
    fn loops(&self) -> i64 {
        Evt2Decoder::loops(self)
    }
    fn add_loops(&mut self, n: i64) {
        Evt2Decoder::add_loops(self, n)
    }
    fn tally(&mut self, bytes: &[u8], out: &mut Tally) {
        Evt2Decoder::tally(self, bytes, out)
    }
}

/// What one block of a wave decoded into.
trait BlockOut: Send + Default {
    /// Empty it, keeping its buffers.
    fn reset(&mut self);
    fn decode<D: ResyncDecoder>(&mut self, d: &mut D, bytes: &[u8]);
}

impl BlockOut for Events {
    fn reset(&mut self) {
        self.clear();
    }
    fn decode<D: ResyncDecoder>(&mut self, d: &mut D, bytes: &[u8]) {
        d.decode_block(bytes, self);
    }
}

impl BlockOut for Tally {
    fn reset(&mut self) {
        *self = Tally::default();
    }
    fn decode<D: ResyncDecoder>(&mut self, d: &mut D, bytes: &[u8]) {
        d.tally(bytes, self);
    }
}

/// Streams events from a reader positioned at the first data byte, decoding blocks in
/// parallel on the rayon pool.
pub struct ParallelReader<D: ResyncDecoder> {
    path: PathBuf,
    reader: Box<dyn Read + Send>,
    /// A decoder in its initial state, cloned to resynchronise blocks.
    proto: D,
    /// The sequential decoder's state at the start of the next wave (rollovers absolute).
    decoder: D,
    size: SensorSize,
    block: usize,
    ways: usize,
    buf: Vec<u8>,
    /// The buffer the next wave is read into while one decodes.
    next: Vec<u8>,
    /// What reading the next wave into `buf` gave (bytes, end of input), when it was.
    prefetched: Option<std::io::Result<(usize, bool)>>,
    /// Bytes of an incomplete word (or undecoded words) carried to the next wave.
    carry: usize,
    eof: bool,
    /// File offset of `buf[0]` (for messages).
    offset: u64,
    /// Counters of the blocks decoded so far, and the notes.
    report: DecodeReport,
    last_t: Option<i64>,
    ready: VecDeque<Events>,
    cursor: usize,
    pool: Vec<Events>,
    /// Threads of this reader's own, made at the first wave that needs them.
    threads: Option<Arc<rayon::ThreadPool>>,
}

impl<D: ResyncDecoder> ParallelReader<D> {
    /// `data_offset` is the file offset of the first byte `reader` yields (for messages).
    /// Blocks of [`PAR_BLOCK_BYTES`], one per rayon thread (at least two) per wave.
    pub fn new(
        path: &Path,
        reader: Box<dyn Read + Send>,
        decoder: D,
        size: SensorSize,
        data_offset: u64,
    ) -> Self {
        let ways = rayon::current_num_threads().max(2);
        Self::with_blocks(
            path,
            reader,
            decoder,
            size,
            data_offset,
            PAR_BLOCK_BYTES,
            ways,
        )
    }

    /// [`ParallelReader::new`] with `ways` blocks of `block_bytes` (rounded up to whole
    /// words) per wave. The events do not depend on either.
    pub fn with_blocks(
        path: &Path,
        reader: Box<dyn Read + Send>,
        mut decoder: D,
        size: SensorSize,
        data_offset: u64,
        block_bytes: usize,
        ways: usize,
    ) -> Self {
        let block = block_bytes.max(1).div_ceil(D::WORD) * D::WORD;
        let ways = ways.max(1);
        let report = std::mem::take(decoder.report_mut());
        Self {
            path: path.to_path_buf(),
            reader,
            proto: decoder.clone(),
            decoder,
            size,
            block,
            ways,
            buf: vec![0; block * ways],
            next: Vec::new(),
            prefetched: None,
            carry: 0,
            eof: false,
            offset: data_offset,
            report,
            last_t: None,
            ready: VecDeque::new(),
            cursor: 0,
            pool: Vec::new(),
            threads: None,
        }
    }

    pub fn notes_mut(&mut self) -> &mut Vec<String> {
        &mut self.report.notes
    }

    /// Read and decode one wave into `outs` (`ways` of them; the first ones, one per block
    /// used, in stream order, are reset and filled); returns each used block's time shift
    /// (µs), so their number.
    fn wave<O: BlockOut>(&mut self, outs: &mut [O]) -> Result<Vec<i64>, IoError> {
        let (n, eof) = match self.prefetched.take() {
            Some(r) => r.map_err(|e| IoError::os(&self.path, e))?,
            None => fill(&mut self.reader, &mut self.buf, self.carry)
                .map_err(|e| IoError::os(&self.path, e))?,
        };
        self.eof = eof;
        let whole = n - n % D::WORD;
        let m = whole.div_ceil(self.block).max(1);
        debug_assert!(m <= outs.len());
        // While this wave decodes, the next one is read into the other buffer (a full
        // buffer holds whole words only, so nothing is carried).
        let prefetch = !eof && n == self.buf.len();
        if prefetch && self.next.len() != self.buf.len() {
            self.next = vec![0; self.buf.len()];
        }
        let pool = self.pool(m);
        let (block, proto, first) = (self.block, &self.proto, &mut self.decoder);
        let (buf, next, reader) = (&self.buf[..whole], &mut self.next, &mut self.reader);
        let mut job = || {
            rayon::join(
                || decode_wave(buf, block, proto, first, outs),
                || prefetch.then(|| fill(reader, next, 0)),
            )
        };
        let ((starts, decs), read) = match pool {
            Some(p) => p.install(job),
            None => job(),
        };
        // Serial pass over the blocks that decoded words (a block whose resynchronisation
        // point is the next one's decoded nothing; one that found none in the wave holds
        // a meaningless state): absolute rollovers, counters, the next wave's decoder.
        let mut shifts = vec![0i64; m];
        let mut offset = 0i64;
        let mut prev_end = None;
        let mut last = None;
        for (k, (mut d, start_loops)) in decs.into_iter().enumerate() {
            if k > 0 && starts[k] == starts[k + 1] {
                continue;
            }
            if let Some(end) = prev_end {
                offset += end - start_loops;
            }
            prev_end = Some(d.loops());
            shifts[k] = offset * D::LOOP_US;
            add_counts(&mut self.report, d.report());
            *d.report_mut() = DecodeReport::default();
            last = Some((d, offset));
        }
        if let Some((mut d, off)) = last {
            d.add_loops(off);
            self.decoder = d;
        }
        self.offset += whole as u64;
        let rest = n - whole;
        self.buf.copy_within(whole..n, 0);
        self.carry = rest;
        if let Some(r) = read {
            std::mem::swap(&mut self.buf, &mut self.next);
            self.prefetched = Some(r);
        }
        if self.eof && rest > 0 {
            self.report.truncated_bytes += rest as u64;
            self.report.notes.push(format!(
                "{}: the last {rest} byte(s) at byte {} do not form a whole {}-byte word \
                 (truncated recording); they were ignored",
                self.path.display(),
                self.offset,
                D::WORD
            ));
            self.carry = 0;
        }
        Ok(shifts)
    }

    /// The pool a wave of `m` blocks runs on: from a rayon worker (a pipeline job) the
    /// current one, where idle workers steal the blocks; from any other thread (`snowkey
    /// convert`'s reader, while the writer compresses on the global pool; `inspect`) a
    /// pool of this reader's own, so the blocks do not queue behind the writer's jobs.
    fn pool(&mut self, m: usize) -> Option<Arc<rayon::ThreadPool>> {
        if m < 2 || rayon::current_thread_index().is_some() {
            return None;
        }
        if self.threads.is_none() {
            self.threads = rayon::ThreadPoolBuilder::new()
                .num_threads(rayon::current_num_threads().max(2))
                .thread_name(|i| format!("snowkey-decode-{i}"))
                .build()
                .ok()
                .map(Arc::new);
        }
        self.threads.clone()
    }

    /// Decode the next wave into `ready`.
    fn next_wave(&mut self) -> Result<(), IoError> {
        let mut outs: Vec<Events> = (0..self.ways)
            .map(|_| self.pool.pop().unwrap_or_default())
            .collect();
        let shifts = self.wave(&mut outs)?;
        let mut backwards = 0u64;
        let used = shifts.len();
        for e in outs.drain(used..) {
            self.recycle(e);
        }
        for (mut e, dt) in outs.into_iter().zip(shifts) {
            if dt != 0 {
                for t in &mut e.t {
                    *t += dt;
                }
            }
            if let (Some(&f), Some(l)) = (e.t.first(), self.last_t) {
                backwards += (f < l) as u64;
            }
            if let Some(&l) = e.t.last() {
                self.last_t = Some(l);
            }
            backwards += e.t.windows(2).filter(|w| w[1] < w[0]).count() as u64;
            if e.is_empty() {
                self.recycle(e);
            } else {
                self.ready.push_back(e);
            }
        }
        self.report.backwards += backwards;
        Ok(())
    }

    /// A cleared buffer for `out`'s old one, kept for reuse (a few at most).
    fn recycle(&mut self, mut e: Events) {
        if self.pool.len() <= self.ways {
            e.clear();
            self.pool.push(e);
        }
    }
}

/// Fill `buf` after its first `start` bytes; returns the number of valid bytes and
/// whether the reader ended.
fn fill(
    reader: &mut Box<dyn Read + Send>,
    buf: &mut [u8],
    start: usize,
) -> std::io::Result<(usize, bool)> {
    let mut n = start;
    while n < buf.len() {
        match reader.read(&mut buf[n..]) {
            Ok(0) => return Ok((n, true)),
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok((n, false))
}

/// Decode the whole words of `buf` in blocks of `block` bytes on the rayon pool, block 0
/// with `first` (left in its initial state: its decoder is returned), the others
/// resynchronised from clones of `proto`. Returns each block's start `R_k` (and the end)
/// and its decoder with the rollovers it had counted at `R_k`.
fn decode_wave<D: ResyncDecoder, O: BlockOut>(
    buf: &[u8],
    block: usize,
    proto: &D,
    first: &mut D,
    outs: &mut [O],
) -> (Vec<usize>, Vec<(D, i64)>) {
    let whole = buf.len();
    let m = whole.div_ceil(block).max(1);
    // Phase 1: resynchronise blocks 1.. (R_k, the decoder there, its rollovers).
    let synced: Vec<(usize, D, i64)> = (1..m)
        .into_par_iter()
        .map(|k| {
            let p = k * block;
            let mut d = proto.clone();
            match d.sync(&buf[p..]) {
                Some(r) => {
                    *d.report_mut() = DecodeReport::default();
                    let l = d.loops();
                    (p + r, d, l)
                }
                None => (whole, d, 0),
            }
        })
        .collect();
    let starts: Vec<usize> = std::iter::once(0)
        .chain(synced.iter().map(|s| s.0))
        .chain(std::iter::once(whole))
        .collect();
    debug_assert!(starts.windows(2).all(|w| w[0] <= w[1]));
    let first = std::mem::replace(first, proto.clone());
    let mut decs: Vec<(D, i64)> = std::iter::once((first, 0))
        .chain(synced.into_iter().map(|(_, d, l)| (d, l)))
        .collect();
    // Phase 2: block k decodes [R_k, R_(k+1)).
    decs.par_iter_mut()
        .zip(outs.par_iter_mut())
        .enumerate()
        .for_each(|(k, ((d, _), out))| {
            out.reset();
            let (a, b) = (starts[k], starts[k + 1]);
            if a < b {
                out.decode(d, &buf[a..b]);
            }
        });
    (starts, decs)
}

/// Add `r`'s counters to `acc` (its notes too).
fn add_counts(acc: &mut DecodeReport, r: &DecodeReport) {
    acc.dropped_outside += r.dropped_outside;
    acc.dropped_invalid += r.dropped_invalid;
    acc.skipped_before_time += r.skipped_before_time;
    acc.truncated_bytes += r.truncated_bytes;
    acc.triggers += r.triggers;
    acc.backwards += r.backwards;
    acc.clamped += r.clamped;
    acc.notes.extend(r.notes.iter().cloned());
}

impl<D: ResyncDecoder> EventSource for ParallelReader<D> {
    fn sensor_size(&self) -> Option<SensorSize> {
        Some(self.size)
    }

    fn next_batch(&mut self, max: usize) -> Result<Option<Events>, IoError> {
        let max = max.max(1);
        loop {
            if let Some(front) = self.ready.front() {
                let left = front.len() - self.cursor;
                if self.cursor == 0 && left <= max {
                    return Ok(self.ready.pop_front());
                }
                let end = self.cursor + left.min(max);
                let batch = front.slice(self.cursor..end);
                self.cursor = end;
                if end == front.len() {
                    let done = self.ready.pop_front().expect("front exists");
                    self.cursor = 0;
                    self.recycle(done);
                }
                return Ok(Some(batch));
            }
            if self.eof && self.carry == 0 {
                return Ok(None);
            }
            self.next_wave()?;
        }
    }

    fn next_batch_into(&mut self, max: usize, out: &mut Events) -> Result<bool, IoError> {
        let max = max.max(1);
        loop {
            if let Some(front) = self.ready.front() {
                let left = front.len() - self.cursor;
                if self.cursor == 0 && left <= max {
                    let b = self.ready.pop_front().expect("front exists");
                    let old = std::mem::replace(out, b);
                    self.recycle(old);
                    return Ok(true);
                }
                let end = self.cursor + left.min(max);
                out.clear();
                out.extend_from_range(front, self.cursor..end);
                self.cursor = end;
                if end == front.len() {
                    let done = self.ready.pop_front().expect("front exists");
                    self.cursor = 0;
                    self.recycle(done);
                }
                return Ok(true);
            }
            if self.eof && self.carry == 0 {
                out.clear();
                return Ok(false);
            }
            self.next_wave()?;
        }
    }

    fn dropped(&self) -> u64 {
        self.report.dropped_outside + self.report.dropped_invalid
    }

    fn report(&self) -> DecodeReport {
        self.report.clone()
    }

    fn summarize_rest(&mut self) -> Result<EventSummary, IoError> {
        let mut s = EventSummary::default();
        // Events already decoded but not handed out.
        while let Some(e) = self.ready.pop_front() {
            s.add(&e.slice(self.cursor..e.len()));
            self.cursor = 0;
        }
        // Tallies are small: larger blocks make the resynchronisations (up to a TIME_HIGH,
        // every 4096 µs in EVT 3.0) a smaller share of the work.
        if self.prefetched.is_none() && self.carry == 0 {
            self.block *= TALLY_BLOCKS;
            self.buf = vec![0; self.block * self.ways];
        }
        let mut outs: Vec<Tally> = vec![Tally::default(); self.ways];
        while !(self.eof && self.carry == 0) {
            let shifts = self.wave(&mut outs)?;
            for (tally, dt) in outs.iter().zip(shifts) {
                let (b, back) = tally.finish();
                let b = b.shifted(dt);
                if let (Some(f), Some(l)) = (b.t_first, self.last_t) {
                    self.report.backwards += (f < l) as u64;
                }
                if b.t_last.is_some() {
                    self.last_t = b.t_last;
                }
                self.report.backwards += back;
                s.append(&b);
            }
        }
        Ok(s)
    }
}
