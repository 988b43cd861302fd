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
use std::os::unix::fs::FileExt;
use std::path::Path;
use std::sync::{Arc, Mutex};

const BLOSC_ID: i32 = 32001;

/// Largest chunk accepted (bytes) before allocating its buffer.
const MAX_CHUNK_BYTES: u64 = 1 << 28;

/// A decoded chunk: its index and its bytes (little-endian values).
type Decoded = (u64, Arc<Vec<u8>>);

/// Chunk geometry and location data of one dataset read through the fast path.
#[derive(Debug)]
pub(crate) struct FastColumn {
    ds: hdf5::Dataset,
    file: Arc<std::fs::File>,
    base: u64,
    /// Elements per chunk.
    chunk: u64,
    typesize: usize,
    len: u64,
    blosc: bool,
    object: String,
    /// Last decoded chunks (the boundaries of the previous read).
    cache: Mutex<Vec<Decoded>>,
}

impl FastColumn {
    /// `Some` when `ds` is 1-D, chunked, little-endian, and filtered by Blosc alone or not
    /// at all.
    pub(crate) fn try_new(
        ds: &hdf5::Dataset,
        file: &Arc<std::fs::File>,
        base: u64,
        object: &str,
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
            len: shape[0] as u64,
            blosc,
            object: object.to_string(),
            cache: Mutex::new(Vec::new()),
        })
    }

    fn chunk_bytes(&self) -> usize {
        self.chunk as usize * self.typesize
    }

    /// File offset, stored size and filter mask of chunk `c` (`None`: never written).
    fn locate(&self, path: &Path, c: u64) -> Result<Option<(u64, u64, u32)>, IoError> {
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
        RAW.with(|raw| {
            let mut raw = raw.borrow_mut();
            raw.resize(size as usize, 0);
            self.file.read_exact_at(&mut raw, off).map_err(|e| {
                err(format!(
                    "reading {size} bytes at offset {off} failed: {e} (truncated file?)"
                ))
            })?;
            if !self.blosc || mask & 1 != 0 {
                if raw.len() != dest.len() {
                    return Err(err(format!(
                        "holds {} bytes, expected {}",
                        raw.len(),
                        dest.len()
                    )));
                }
                dest.copy_from_slice(&raw);
                return Ok(());
            }
            super::blosc::decode(&raw, dest).map_err(err)
        })
    }
}

thread_local! {
    /// Compressed bytes of the chunk being decoded.
    static RAW: std::cell::RefCell<Vec<u8>> = const { std::cell::RefCell::new(Vec::new()) };
    /// A whole decoded chunk, for chunks only partly inside a read.
    static SCRATCH: std::cell::RefCell<Vec<u8>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// One chunk's share of a read: elements `[lo, hi)` of chunk `c` go to `out`.
struct Task<'a> {
    job: usize,
    c: u64,
    lo: usize,
    hi: usize,
    out: &'a mut [u8],
    hit: Option<Arc<Vec<u8>>>,
    loc: Option<(u64, u64, u32)>,
    /// First or last chunk of its job: keep it decoded for the next read.
    keep: bool,
}

impl Task<'_> {
    fn run(&mut self, path: &Path, col: &FastColumn) -> Result<Option<Decoded>, IoError> {
        let ts = col.typesize;
        let (a, b) = (self.lo * ts, self.hi * ts);
        if let Some(h) = &self.hit {
            self.out.copy_from_slice(&h[a..b]);
            return Ok(self.keep.then(|| (self.c, h.clone())));
        }
        let whole = self.lo == 0 && self.hi as u64 == col.chunk;
        if whole && !self.keep {
            return col
                .decode_into(path, self.c, self.loc, self.out)
                .map(|()| None);
        }
        if self.keep {
            // Decode into a buffer of its own and keep that (no copy of the whole chunk).
            let mut whole = vec![0u8; col.chunk_bytes()];
            col.decode_into(path, self.c, self.loc, &mut whole)?;
            self.out.copy_from_slice(&whole[a..b]);
            return Ok(Some((self.c, Arc::new(whole))));
        }
        SCRATCH.with(|s| {
            let mut s = s.borrow_mut();
            s.resize(col.chunk_bytes(), 0);
            col.decode_into(path, self.c, self.loc, &mut s)?;
            self.out.copy_from_slice(&s[a..b]);
            Ok(None)
        })
    }
}

/// Read elements `jobs[k].1` of columns `jobs[k].0` into `outs[k]` (little-endian bytes,
/// exactly `len * typesize` long), decoding all chunks involved in parallel.
pub(crate) fn read_into(
    path: &Path,
    jobs: &[(&FastColumn, Range<u64>)],
    outs: &mut [&mut [u8]],
) -> Result<(), IoError> {
    let mut tasks: Vec<Task> = Vec::new();
    for (k, ((col, r), out)) in jobs.iter().zip(outs.iter_mut()).enumerate() {
        if r.end > col.len || r.start > r.end {
            return Err(h5err(
                path,
                &col.object,
                format!(
                    "read of [{}, {}) outside its {} elements",
                    r.start, r.end, col.len
                ),
            ));
        }
        if out.len() as u64 != (r.end - r.start) * col.typesize as u64 {
            return Err(h5err(
                path,
                &col.object,
                "internal: output buffer of the wrong size",
            ));
        }
        if r.start == r.end {
            continue;
        }
        let (c0, c1) = (r.start / col.chunk, (r.end - 1) / col.chunk);
        let mut rest: &mut [u8] = out;
        for c in c0..=c1 {
            let base = c * col.chunk;
            let lo = (r.start.max(base) - base) as usize;
            let hi = (r.end.min(base + col.chunk) - base) as usize;
            let (mine, tail) = rest.split_at_mut((hi - lo) * col.typesize);
            rest = tail;
            let hit = col.cached(c);
            let loc = if hit.is_none() {
                col.locate(path, c)?
            } else {
                None
            };
            let keep = c == c0 || c == c1;
            tasks.push(Task {
                job: k,
                c,
                lo,
                hi,
                out: mine,
                hit,
                loc,
                keep,
            });
        }
    }
    let kept: Vec<(usize, Option<Decoded>)> = tasks
        .par_iter_mut()
        .map(|t| t.run(path, jobs[t.job].0).map(|d| (t.job, d)))
        .collect::<Result<_, IoError>>()?;
    for (k, (col, _)) in jobs.iter().enumerate() {
        if let Ok(mut cache) = col.cache.lock() {
            cache.clear();
            cache.extend(
                kept.iter()
                    .filter(|(j, _)| *j == k)
                    .filter_map(|(_, d)| d.clone()),
            );
        }
    }
    Ok(())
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

/// Output storage of one column of a read: native vectors for DSEC's own dtypes (filled
/// in place, no conversion pass), little-endian bytes for the rest.
pub(crate) enum Buf {
    U8(Vec<u8>),
    U16(Vec<u16>),
    U32(Vec<u32>),
    Raw(Vec<u8>, IntType),
}

fn size_of_type(ty: IntType) -> usize {
    match ty {
        IntType::U8 | IntType::I8 => 1,
        IntType::U16 | IntType::I16 => 2,
        IntType::U32 | IntType::I32 => 4,
        IntType::U64 | IntType::I64 => 8,
    }
}

impl Buf {
    pub(crate) fn new(ty: IntType, n: usize) -> Self {
        match ty {
            IntType::U8 => Buf::U8(vec![0; n]),
            IntType::U16 => Buf::U16(vec![0; n]),
            IntType::U32 => Buf::U32(vec![0; n]),
            other => Buf::Raw(vec![0; n * size_of_type(other)], other),
        }
    }

    pub(crate) fn bytes_mut(&mut self) -> &mut [u8] {
        // SAFETY: u16/u32 have no invalid bit patterns and no padding; the byte view covers
        // exactly the vector's initialised elements and borrows it mutably.
        unsafe {
            match self {
                Buf::U8(v) | Buf::Raw(v, _) => v.as_mut_slice(),
                Buf::U16(v) => std::slice::from_raw_parts_mut(v.as_mut_ptr().cast(), v.len() * 2),
                Buf::U32(v) => std::slice::from_raw_parts_mut(v.as_mut_ptr().cast(), v.len() * 4),
            }
        }
    }

    fn bytes(&self) -> &[u8] {
        // SAFETY: as in `bytes_mut`, read-only.
        unsafe {
            match self {
                Buf::U8(v) | Buf::Raw(v, _) => v.as_slice(),
                Buf::U16(v) => std::slice::from_raw_parts(v.as_ptr().cast(), v.len() * 2),
                Buf::U32(v) => std::slice::from_raw_parts(v.as_ptr().cast(), v.len() * 4),
            }
        }
    }

    fn ty(&self) -> IntType {
        match self {
            Buf::U8(_) => IntType::U8,
            Buf::U16(_) => IntType::U16,
            Buf::U32(_) => IntType::U32,
            Buf::Raw(_, t) => *t,
        }
    }

    fn cut(&self, r: Range<usize>) -> &[u8] {
        let ts = size_of_type(self.ty());
        &self.bytes()[r.start * ts..r.end * ts]
    }

    /// Elements `r` as `u16` (x, y); `start` is the file index of element 0.
    pub(crate) fn into_u16(
        self,
        p: &Path,
        o: &str,
        r: Range<usize>,
        start: u64,
    ) -> Result<Vec<u16>, IoError> {
        match self {
            Buf::U16(mut v) => {
                v.truncate(r.end);
                v.drain(..r.start);
                Ok(v)
            }
            b => to_u16(p, o, b.cut(r.clone()), b.ty(), start + r.start as u64),
        }
    }

    /// Elements `r` as polarities.
    pub(crate) fn into_polarity(
        self,
        p: &Path,
        o: &str,
        r: Range<usize>,
        start: u64,
    ) -> Result<Vec<u8>, IoError> {
        match self {
            Buf::U8(mut v) => {
                v.truncate(r.end);
                v.drain(..r.start);
                super::h5util::check_polarity(p, o, &v, start + r.start as u64)?;
                Ok(v)
            }
            b => to_polarity(p, o, b.cut(r.clone()), b.ty(), start + r.start as u64),
        }
    }

    /// All elements as times plus `offset`.
    pub(crate) fn into_time(
        self,
        p: &Path,
        o: &str,
        start: u64,
        offset: i64,
    ) -> Result<Vec<i64>, IoError> {
        match self {
            Buf::U32(v) => Ok(v.into_iter().map(|t| t as i64 + offset).collect()),
            b => to_time(p, o, b.bytes(), b.ty(), start, offset),
        }
    }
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
) -> Result<(), IoError> {
    let Some(chunk) = ds.chunk().and_then(|c| c.first().copied()) else {
        return Ok(());
    };
    if r.start >= r.end || chunk == 0 {
        return Ok(());
    }
    let typesize = ds.dtype().map(|d| d.size()).unwrap_or(0) as u64;
    let base = ds.file().map(|f| f.userblock()).unwrap_or(0);
    let fh = std::fs::File::open(path).map_err(|e| IoError::os(path, e))?;
    let col = FastColumn {
        ds: ds.clone(),
        file: Arc::new(fh),
        base,
        chunk: chunk as u64,
        typesize: typesize as usize,
        len: r.end,
        blosc,
        object: object.to_string(),
        cache: Mutex::new(Vec::new()),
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
        let mut head = [0u8; 16];
        if size < 16 {
            return Err(bad(format!(
                "{size} stored bytes cannot hold a Blosc header"
            )));
        }
        col.file
            .read_exact_at(&mut head, off)
            .map_err(|e| bad(format!("reading its header at offset {off} failed: {e}")))?;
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
