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

mod converted;
pub(crate) use converted::{read_converted, uninit_slice, Dest, Job, JobReport};
