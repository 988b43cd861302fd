//! Direct chunk reads for Blosc-compressed (or unfiltered) 1-D chunked datasets: the
//! chunk's bytes are located through HDF5 (`H5Dget_chunk_info_by_coord`), read with
//! `pread` and decompressed with Blosc in parallel (rayon), bypassing HDF5's serialised
//! filter pipeline. The boundary chunks of the previous read stay decoded, so consecutive
//! windows decode every chunk once. Datasets this path cannot handle (other filters,
//! big-endian, contiguous layout) fall back to `H5Dread` (see `h5util::IntColumn`).

use super::h5util::{h5err, IntType};
use crate::io::IoError;
use rayon::prelude::*;
use std::ops::Range;
use std::path::Path;
use std::sync::{Arc, Mutex, OnceLock};

const BLOSC_ID: i32 = 32001;

/// Largest chunk accepted (bytes) before allocating its buffer.
const MAX_CHUNK_BYTES: u64 = 1 << 28;

/// A decoded chunk: its index and its bytes (little-endian values).
type Decoded = (u64, Arc<Vec<u8>>);

/// Chunk geometry and location data of one dataset read through the fast path.
#[derive(Debug)]
pub(crate) struct FastColumn {
    ds: hdf5::Dataset,
    /// The file, read with `pread` (a map would count every page read in the process's
    /// resident set: reading a 270 MB file window by window then peaked at 287 MB).
    file: Arc<std::fs::File>,
    base: u64,
    /// Elements per chunk.
    chunk: u64,
    typesize: usize,
    /// Stored integer type.
    ty: IntType,
    len: u64,
    blosc: bool,
    object: String,
    /// Last decoded chunks (the boundaries of the previous read).
    cache: Mutex<Vec<Decoded>>,
    /// Chunk locations found so far (index → file offset, stored size, filter mask), so
    /// that a chunk is looked up in HDF5's chunk index once (each look-up takes the
    /// library's global lock). Empty for datasets with more than `MAX_MEMO_CHUNKS` chunks.
    locs: Box<[OnceLock<Option<Loc>>]>,
}

/// File offset, stored size and filter mask of a chunk.
type Loc = (u64, u64, u32);

/// Most chunks whose locations are remembered (32 bytes each per dataset).
const MAX_MEMO_CHUNKS: u64 = 1 << 22;

fn memo_for(len: u64, chunk: u64) -> Box<[OnceLock<Option<Loc>>]> {
    let n = len.div_ceil(chunk.max(1));
    let n = if n <= MAX_MEMO_CHUNKS { n as usize } else { 0 };
    (0..n).map(|_| OnceLock::new()).collect()
}

impl FastColumn {
    /// `Some` when `ds` is 1-D, chunked, little-endian, and filtered by Blosc alone or not
    /// at all.
    pub(crate) fn try_new(
        ds: &hdf5::Dataset,
        file: &Arc<std::fs::File>,
        base: u64,
        object: &str,
        ty: IntType,
    ) -> Option<Self> {
        let chunk = ds.chunk()?;
        let shape = ds.shape();
        if chunk.len() != 1 || shape.len() != 1 || chunk[0] == 0 {
            return None;
        }
        if cfg!(target_endian = "big") {
            return None;
        }
        let dt = ds.dtype().ok()?;
        let le =
            matches!(dt.byte_order(), hdf5::datatype::ByteOrder::LittleEndian) || dt.size() == 1;
        if !le || !matches!(dt.size(), 1 | 2 | 4 | 8) {
            return None;
        }
        let filters = ds.filters();
        let blosc = match filters.as_slice() {
            [] => false,
            [f] if f.id() == BLOSC_ID => true,
            _ => return None,
        };
        if chunk[0] as u64 * dt.size() as u64 > MAX_CHUNK_BYTES {
            return None;
        }
        Some(Self {
            ds: ds.clone(),
            file: file.clone(),
            base,
            chunk: chunk[0] as u64,
            typesize: dt.size(),
            ty,
            len: shape[0] as u64,
            blosc,
            object: object.to_string(),
            cache: Mutex::new(Vec::new()),
            locs: memo_for(shape[0] as u64, chunk[0] as u64),
        })
    }

    fn chunk_bytes(&self) -> usize {
        self.chunk as usize * self.typesize
    }

    /// File offset, stored size and filter mask of chunk `c` (`None`: never written).
    fn locate(&self, path: &Path, c: u64) -> Result<Option<Loc>, IoError> {
        if let Some(Some(l)) = self.locs.get(c as usize).map(OnceLock::get) {
            return Ok(*l);
        }
        let l = self.locate_in_index(path, c)?;
        if let Some(m) = self.locs.get(c as usize) {
            let _ = m.set(l);
        }
        Ok(l)
    }

    /// [`Self::locate`] through HDF5's chunk index.
    fn locate_in_index(&self, path: &Path, c: u64) -> Result<Option<Loc>, IoError> {
        let offset: [u64; 1] = [c * self.chunk];
        let (mut mask, mut addr, mut size) = (0u32, 0u64, 0u64);
        let id = self.ds.id();
        // SAFETY: a valid dataset id, a 1-element offset for a 1-D dataset, and out
        // pointers to locals; the call is made under hdf5-metno's global lock.
        let rc = hdf5::sync::sync(|| unsafe {
            hdf5_sys::h5d::H5Dget_chunk_info_by_coord(
                id,
                offset.as_ptr(),
                &mut mask,
                &mut addr,
                &mut size,
            )
        });
        if rc < 0 {
            return Err(h5err(
                path,
                &self.object,
                format!("cannot locate chunk {c} (the file is truncated or corrupt)"),
            ));
        }
        if addr == hdf5_sys::h5::HADDR_UNDEF {
            return Ok(None);
        }
        Ok(Some((self.base + addr, size, mask)))
    }

    fn cached(&self, c: u64) -> Option<Arc<Vec<u8>>> {
        let cache = self.cache.lock().ok()?;
        cache.iter().find(|(i, _)| *i == c).map(|(_, b)| b.clone())
    }

    /// Read chunk `c` (located at `loc`) and decode it into `dest` (one whole chunk).
    fn decode_into(
        &self,
        path: &Path,
        c: u64,
        loc: Option<(u64, u64, u32)>,
        dest: &mut [u8],
    ) -> Result<(), IoError> {
        let Some((off, size, mask)) = loc else {
            dest.fill(0); // unallocated chunk: the fill value
            return Ok(());
        };
        let err = |m: String| h5err(path, &self.object, format!("chunk {c}: {m}"));
        if size > MAX_CHUNK_BYTES {
            return Err(err(format!(
                "stored size {size} bytes is implausible (corrupt file)"
            )));
        }
        if !self.blosc || mask & 1 != 0 {
            if size != dest.len() as u64 {
                return Err(err(format!("holds {size} bytes, expected {}", dest.len())));
            }
            return self.read_at(off, dest).map_err(err);
        }
        RAW.with(|raw| {
            let mut raw = raw.borrow_mut();
            raw.resize(size as usize, 0);
            self.read_at(off, &mut raw).map_err(err)?;
            super::blosc::decode(&raw, dest).map_err(err)
        })
    }

    /// Fill `buf` from the file at `off`, or an error (e.g. past its end).
    fn read_at(&self, off: u64, buf: &mut [u8]) -> Result<(), String> {
        use std::os::unix::fs::FileExt;
        self.file.read_exact_at(buf, off).map_err(|e| {
            format!(
                "reading {} bytes at offset {off} failed: {e} (truncated file?)",
                buf.len()
            )
        })
    }
}

/// Open `path` for direct chunk reads.
pub(crate) fn open_file(path: &Path) -> Result<Arc<std::fs::File>, IoError> {
    let fh = std::fs::File::open(path).map_err(|e| IoError::os(path, e))?;
    Ok(Arc::new(fh))
}

thread_local! {
    /// Compressed bytes of the chunk being decoded.
    static RAW: std::cell::RefCell<Vec<u8>> = const { std::cell::RefCell::new(Vec::new()) };
    /// A whole decoded chunk, for chunks only partly inside a read.
    static SCRATCH: std::cell::RefCell<Vec<u8>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Values of little-endian `bytes` stored as `ty`, converted by `conv` (which rejects
/// out-of-range values: the error names the element index `start + i` and `what`).
pub(crate) fn convert<T>(
    path: &Path,
    object: &str,
    bytes: &[u8],
    ty: IntType,
    start: u64,
    what: &str,
    conv: impl Fn(i128) -> Option<T>,
) -> Result<Vec<T>, IoError> {
    macro_rules! go {
        ($s:ty) => {{
            const W: usize = std::mem::size_of::<$s>();
            let mut out = Vec::with_capacity(bytes.len() / W);
            for (i, b) in bytes.chunks_exact(W).enumerate() {
                let mut a = [0u8; W];
                a.copy_from_slice(b);
                let v = <$s>::from_le_bytes(a);
                match conv(v as i128) {
                    Some(x) => out.push(x),
                    None => {
                        return Err(h5err(
                            path,
                            object,
                            format!(
                                "value {v} at index {} is out of range ({what})",
                                start + i as u64
                            ),
                        ))
                    }
                }
            }
            out
        }};
    }
    Ok(match ty {
        IntType::U8 => go!(u8),
        IntType::U16 => go!(u16),
        IntType::U32 => go!(u32),
        IntType::U64 => go!(u64),
        IntType::I8 => go!(i8),
        IntType::I16 => go!(i16),
        IntType::I32 => go!(i32),
        IntType::I64 => go!(i64),
    })
}

/// `u16` values (x, y) from bytes stored as `ty`.
pub(crate) fn to_u16(
    path: &Path,
    object: &str,
    b: &[u8],
    ty: IntType,
    start: u64,
) -> Result<Vec<u16>, IoError> {
    if ty == IntType::U16 {
        return Ok(b
            .chunks_exact(2)
            .map(|c| u16::from_le_bytes([c[0], c[1]]))
            .collect());
    }
    convert(path, object, b, ty, start, "must fit 0..=65535", |v| {
        u16::try_from(v).ok()
    })
}

/// Polarities (0/1; -1 read as 0) from bytes stored as `ty`.
pub(crate) fn to_polarity(
    path: &Path,
    object: &str,
    b: &[u8],
    ty: IntType,
    start: u64,
) -> Result<Vec<u8>, IoError> {
    let v = if ty == IntType::U8 {
        b.to_vec()
    } else {
        convert(
            path,
            object,
            b,
            ty,
            start,
            "polarity must be 0, 1 or -1",
            super::h5util::polarity_of,
        )?
    };
    super::h5util::check_polarity(path, object, &v, start)?;
    Ok(v)
}

/// Times plus `offset` from bytes stored as `ty`.
pub(crate) fn to_time(
    path: &Path,
    object: &str,
    b: &[u8],
    ty: IntType,
    start: u64,
    offset: i64,
) -> Result<Vec<i64>, IoError> {
    if ty == IntType::U32 {
        return Ok(b
            .chunks_exact(4)
            .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]) as i64 + offset)
            .collect());
    }
    convert(
        path,
        object,
        b,
        ty,
        start,
        "time + t_offset must fit in i64",
        |v| i64::try_from(v + offset as i128).ok(),
    )
}

/// Check the chunks holding elements `r` of a chunked 1-D dataset before HDF5 reads them:
/// unfiltered (`blosc` false), each stored chunk must be exactly one chunk of bytes; filtered
/// by Blosc alone, its header must announce one chunk of bytes, its stored size, and a block
/// size within that. libhdf5 and hdf5-metno's Blosc callback trust these sizes (fuzzed files
/// made them read past a buffer and read freed memory), so a chunk that fails the check is
/// an error naming the dataset and the chunk.
pub(crate) fn check_chunks(
    path: &Path,
    ds: &hdf5::Dataset,
    object: &str,
    r: Range<u64>,
    blosc: bool,
    ty: IntType,
) -> Result<(), IoError> {
    let Some(chunk) = ds.chunk().and_then(|c| c.first().copied()) else {
        return Ok(());
    };
    if r.start >= r.end || chunk == 0 {
        return Ok(());
    }
    let typesize = ds.dtype().map(|d| d.size()).unwrap_or(0) as u64;
    let base = ds.file().map(|f| f.userblock()).unwrap_or(0);
    let col = FastColumn {
        ds: ds.clone(),
        file: open_file(path)?,
        base,
        chunk: chunk as u64,
        typesize: typesize as usize,
        ty,
        len: r.end,
        blosc,
        object: object.to_string(),
        cache: Mutex::new(Vec::new()),
        locs: Box::new([]),
    };
    let expect = chunk as u64 * typesize;
    for c in r.start / col.chunk..=(r.end - 1) / col.chunk {
        let Some((off, size, mask)) = col.locate(path, c)? else {
            continue;
        };
        let bad = |m: String| h5err(path, object, format!("chunk {c}: {m} (corrupt file)"));
        if !blosc || mask & 1 != 0 {
            // Stored as is (no filter, or Blosc skipped for this chunk).
            if size != expect {
                return Err(bad(format!(
                    "stored in {size} bytes, but an unfiltered chunk is {expect} bytes"
                )));
            }
            continue;
        }
        if size < 16 {
            return Err(bad(format!(
                "{size} stored bytes cannot hold a Blosc header"
            )));
        }
        let mut head = [0u8; 16];
        col.read_at(off, &mut head)
            .map_err(|m| bad(format!("its header: {m}")))?;
        let rd = |i: usize| u32::from_le_bytes([head[i], head[i + 1], head[i + 2], head[i + 3]]);
        let (nbytes, blocksize, cbytes) = (rd(4) as u64, rd(8) as u64, rd(12) as u64);
        if nbytes != expect || cbytes != size || blocksize == 0 || blocksize > nbytes {
            return Err(bad(format!(
                "Blosc header says {nbytes} bytes in blocks of {blocksize}, stored in \
                 {cbytes}; the chunk is {expect} bytes stored in {size}"
            )));
        }
    }
    Ok(())
}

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
                    super::h5util::check_polarity(path, &col.object, s, start)?;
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
                    super::h5util::check_sorted(path, &rel, start)?;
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
                        super::h5util::check_polarity(path, o, d, start)?;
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
            return Err(super::h5util::range_err(path, &col.object, &r, col.len));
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
                    super::h5util::check_sorted(path, &rel, at)?;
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
