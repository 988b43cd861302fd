//! Converted reads: several columns decoded chunk by chunk in parallel, each element
//! converted (times offset, coordinates to `u16`, polarities to 0/1) and checked on the
//! thread that decoded its chunk, straight into the caller's vectors.

use super::*;
use crate::io::dsec::h5util;
/// Where one column of a converted read goes. The slices are the spare capacity of the
/// caller's vectors (see [`uninit_slice`]); the tasks of [`read_converted`] fill every
/// element exactly once, converting and checking on the thread that decoded the chunk.
pub(crate) enum Dest<'a> {
    /// Times: the stored value plus the offset (checked), sorted.
    Time(&'a mut [i64], i64),
    /// Coordinates: `u16` (checked); the largest value is reported.
    Coord(&'a mut [u16]),
    /// Polarities: 0/1 (stored -1 read as 0; anything else an error).
    Pol(&'a mut [u8]),
}

impl Dest<'_> {
    fn len(&self) -> usize {
        match self {
            Dest::Time(s, _) => s.len(),
            Dest::Coord(s) => s.len(),
            Dest::Pol(s) => s.len(),
        }
    }

    fn split_at(self, k: usize) -> (Self, Self) {
        match self {
            Dest::Time(s, o) => {
                let (a, b) = s.split_at_mut(k);
                (Dest::Time(a, o), Dest::Time(b, o))
            }
            Dest::Coord(s) => {
                let (a, b) = s.split_at_mut(k);
                (Dest::Coord(a), Dest::Coord(b))
            }
            Dest::Pol(s) => {
                let (a, b) = s.split_at_mut(k);
                (Dest::Pol(a), Dest::Pol(b))
            }
        }
    }

    /// The destination stores the column's own type byte for byte (decode straight in).
    fn native_bytes(&mut self, ty: IntType) -> Option<&mut [u8]> {
        // SAFETY: u16/u8 have no invalid bit patterns and no padding; the view covers
        // exactly the slice and borrows it mutably.
        match (self, ty) {
            (Dest::Coord(s), IntType::U16) => {
                Some(unsafe { std::slice::from_raw_parts_mut(s.as_mut_ptr().cast(), s.len() * 2) })
            }
            (Dest::Pol(s), IntType::U8) => Some(s),
            _ => None,
        }
    }
}

/// `n` elements of `v`'s spare capacity as a slice to be written (`v` must be empty).
///
/// # Safety
/// The caller must write every element before reading any and before `set_len(n)`, and
/// must leave `v`'s length at 0 if it does not (e.g. on an error). `T` must be a plain
/// integer type (every bit pattern valid, no drop).
pub(crate) unsafe fn uninit_slice<T: Copy>(v: &mut Vec<T>, n: usize) -> &mut [T] {
    debug_assert!(v.is_empty());
    v.reserve_exact(n);
    // SAFETY: capacity >= n; see the function's contract for initialisation.
    unsafe { std::slice::from_raw_parts_mut(v.as_mut_ptr(), n) }
}

/// One column of a converted read: elements `range` of `col` into `dest`.
pub(crate) struct Job<'a> {
    pub col: &'a FastColumn,
    pub range: Range<u64>,
    pub dest: Dest<'a>,
    /// Also return the stored values of elements `range.start - 1` and `range.end` (those
    /// that exist): the neighbours a windowed read checks `ms_to_idx` against.
    pub peek: bool,
}

/// What a converted read reports per job, besides the filled destination.
#[derive(Debug, Default, Clone, Copy)]
pub(crate) struct JobReport {
    /// Stored values of the elements just before and just after the range (if peeked).
    pub before: Option<i128>,
    pub after: Option<i128>,
    /// Largest coordinate (coordinate jobs with elements).
    pub max: Option<u16>,
}

/// One chunk's share of a converted read: chunk-local elements `[lo, hi)` are decoded;
/// `[out_lo, out_hi)` of those go to `dest`, the others (at most one on each side) are
/// peeked.
struct CTask<'a> {
    job: usize,
    c: u64,
    lo: usize,
    hi: usize,
    out_lo: usize,
    out_hi: usize,
    dest: Dest<'a>,
    hit: Option<Arc<Vec<u8>>>,
    keep: bool,
}

#[derive(Default)]
struct CTaskOut {
    kept: Option<Decoded>,
    before: Option<i128>,
    after: Option<i128>,
    max: Option<u16>,
    /// First and last time written (to check order across tasks).
    ends: Option<(i64, i64)>,
}

fn size_of_type(ty: IntType) -> usize {
    match ty {
        IntType::U8 | IntType::I8 => 1,
        IntType::U16 | IntType::I16 => 2,
        IntType::U32 | IntType::I32 => 4,
        IntType::U64 | IntType::I64 => 8,
    }
}

/// Stored value of element `i` of little-endian `bytes` of type `ty`.
fn value_at(bytes: &[u8], ty: IntType, i: usize) -> i128 {
    let w = size_of_type(ty);
    let b = &bytes[i * w..(i + 1) * w];
    let mut a = [0u8; 8];
    a[..w].copy_from_slice(b);
    let u = u64::from_le_bytes(a);
    match ty {
        IntType::U8 | IntType::U16 | IntType::U32 | IntType::U64 => u as i128,
        IntType::I8 => u as u8 as i8 as i128,
        IntType::I16 => u as u16 as i16 as i128,
        IntType::I32 => u as u32 as i32 as i128,
        IntType::I64 => u as i64 as i128,
    }
}

impl CTask<'_> {
    fn run(&mut self, path: &Path, col: &FastColumn, start: u64) -> Result<CTaskOut, IoError> {
        let mut out = CTaskOut::default();
        let whole = self.lo == 0 && self.hi as u64 == col.chunk;
        let all_out = self.out_lo == self.lo && self.out_hi == self.hi;
        if self.hit.is_none() && whole && all_out && !self.keep {
            // The whole chunk in the destination's own type: decode straight into it.
            if let Some(bytes) = self.dest.native_bytes(col.ty) {
                let loc = col.locate(path, self.c)?;
                col.decode_into(path, self.c, loc, bytes)?;
                self.finish_native(path, col, start, &mut out)?;
                return Ok(out);
            }
        }
        if let Some(h) = self.hit.clone() {
            self.convert(path, col, &h, start, &mut out)?;
            out.kept = self.keep.then_some((self.c, h));
            return Ok(out);
        }
        let loc = col.locate(path, self.c)?;
        if self.keep {
            let mut w = vec![0u8; col.chunk_bytes()];
            col.decode_into(path, self.c, loc, &mut w)?;
            self.convert(path, col, &w, start, &mut out)?;
            out.kept = Some((self.c, Arc::new(w)));
            return Ok(out);
        }
        SCRATCH.with(|s| {
            let mut s = s.borrow_mut();
            s.resize(col.chunk_bytes(), 0);
            col.decode_into(path, self.c, loc, &mut s)?;
            self.convert(path, col, &s, start, &mut out)?;
            Ok(out)
        })
    }

    /// Checks after decoding straight into the destination.
    fn finish_native(
        &mut self,
        path: &Path,
        col: &FastColumn,
        start: u64,
        out: &mut CTaskOut,
    ) -> Result<(), IoError> {
        match &self.dest {
            Dest::Coord(s) => out.max = s.iter().copied().max(),
            Dest::Pol(s) => {
                if s.iter().fold(false, |bad, &p| bad | (p > 1)) {
                    h5util::check_polarity(path, &col.object, s, start)?;
                }
            }
            Dest::Time(..) => unreachable!("times are never stored as i64 natively here"),
        }
        Ok(())
    }

    /// Peek and convert from the whole decoded chunk `chunk`; `start` is the file index of
    /// the first element written.
    fn convert(
        &mut self,
        path: &Path,
        col: &FastColumn,
        chunk: &[u8],
        start: u64,
        out: &mut CTaskOut,
    ) -> Result<(), IoError> {
        let ty = col.ty;
        if self.lo < self.out_lo {
            out.before = Some(value_at(chunk, ty, self.lo));
        }
        if self.out_hi < self.hi {
            out.after = Some(value_at(chunk, ty, self.hi - 1));
        }
        let ts = col.typesize;
        let src = &chunk[self.out_lo * ts..self.out_hi * ts];
        let o = &col.object;
        match &mut self.dest {
            Dest::Time(d, offset) => {
                let offset = *offset;
                if ty == IntType::U32 {
                    // |offset| < 2^62 (checked at open): no overflow.
                    for (v, b) in d.iter_mut().zip(src.chunks_exact(4)) {
                        *v = u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as i64 + offset;
                    }
                } else {
                    let v = to_time(path, o, src, ty, start, offset)?;
                    d.copy_from_slice(&v);
                }
                if d.windows(2).fold(false, |bad, w| bad | (w[1] < w[0])) {
                    let rel: Vec<i64> = d.iter().map(|&v| v - offset).collect();
                    h5util::check_sorted(path, &rel, start)?;
                }
                out.ends = d.first().map(|&f| (f, d[d.len() - 1]));
            }
            Dest::Coord(d) => {
                if ty == IntType::U16 {
                    for (v, b) in d.iter_mut().zip(src.chunks_exact(2)) {
                        *v = u16::from_le_bytes([b[0], b[1]]);
                    }
                } else {
                    d.copy_from_slice(&to_u16(path, o, src, ty, start)?);
                }
                out.max = d.iter().copied().max();
            }
            Dest::Pol(d) => {
                if ty == IntType::U8 {
                    d.copy_from_slice(src);
                    if d.iter().fold(false, |bad, &p| bad | (p > 1)) {
                        h5util::check_polarity(path, o, d, start)?;
                    }
                } else {
                    d.copy_from_slice(&to_polarity(path, o, src, ty, start)?);
                }
            }
        }
        Ok(())
    }
}

/// Read and convert each job's elements into its destination, decoding, converting and
/// checking all chunks involved in parallel (one task per chunk and column). Times are
/// checked sorted across the whole range, polarities and coordinates per value. Returns
/// one report per job. On an error the destinations are partly written.
pub(crate) fn read_converted(path: &Path, jobs: Vec<Job<'_>>) -> Result<Vec<JobReport>, IoError> {
    let mut tasks: Vec<(CTask, u64)> = Vec::new();
    let cols: Vec<&FastColumn> = jobs.iter().map(|j| j.col).collect();
    for (k, job) in jobs.into_iter().enumerate() {
        let (col, r) = (job.col, job.range.clone());
        if r.end > col.len || r.start > r.end || job.dest.len() as u64 != r.end - r.start {
            return Err(h5util::range_err(path, &col.object, &r, col.len));
        }
        // Decode range: one element more on each side when peeking (if it exists).
        let d0 = if job.peek {
            r.start.saturating_sub(1)
        } else {
            r.start
        };
        let d1 = if job.peek {
            (r.end + 1).min(col.len)
        } else {
            r.end
        };
        if d0 == d1 {
            continue;
        }
        let (c0, c1) = (d0 / col.chunk, (d1 - 1) / col.chunk);
        let mut rest = job.dest;
        for c in c0..=c1 {
            let base = c * col.chunk;
            let lo = (d0.max(base) - base) as usize;
            let hi = (d1.min(base + col.chunk) - base) as usize;
            let out_lo = (r.start.clamp(base + lo as u64, base + hi as u64) - base) as usize;
            let out_hi = (r.end.clamp(base + lo as u64, base + hi as u64) - base) as usize;
            let (mine, tail) = rest.split_at(out_hi - out_lo);
            rest = tail;
            let hit = col.cached(c);
            tasks.push((
                CTask {
                    job: k,
                    c,
                    lo,
                    hi,
                    out_lo,
                    out_hi,
                    dest: mine,
                    hit,
                    keep: c == c0 || c == c1,
                },
                base + out_lo as u64,
            ));
        }
    }
    let run = |(t, start): &mut (CTask, u64)| t.run(path, cols[t.job], *start);
    let outs: Vec<CTaskOut> = if tasks.len() <= 1 {
        // One chunk (e.g. the first millisecond of a window): no hand-off to the pool.
        tasks.iter_mut().map(run).collect::<Result<_, IoError>>()?
    } else {
        tasks
            .par_iter_mut()
            .map(run)
            .collect::<Result<_, IoError>>()?
    };
    let mut reports = vec![JobReport::default(); cols.len()];
    let mut last_end: Vec<Option<(i64, u64)>> = vec![None; cols.len()];
    for ((t, start), o) in tasks.iter().zip(&outs) {
        let rep = &mut reports[t.job];
        rep.before = rep.before.or(o.before);
        rep.after = o.after.or(rep.after);
        rep.max = match (rep.max, o.max) {
            (Some(a), Some(b)) => Some(a.max(b)),
            (a, b) => a.or(b),
        };
        if let (Some((first, last)), Dest::Time(_, offset)) = (o.ends, &t.dest) {
            if let Some((prev, at)) = last_end[t.job] {
                if first < prev {
                    let rel = [prev - offset, first - offset];
                    h5util::check_sorted(path, &rel, at)?;
                }
            }
            last_end[t.job] = Some((last, start + (t.out_hi - t.out_lo) as u64 - 1));
        }
    }
    for (k, col) in cols.iter().enumerate() {
        if let Ok(mut cache) = col.cache.lock() {
            cache.clear();
            cache.extend(
                tasks
                    .iter()
                    .zip(&outs)
                    .filter(|((t, _), _)| t.job == k)
                    .filter_map(|(_, o)| o.kept.clone()),
            );
        }
    }
    Ok(reports)
}
