//! Writing HDF5 files: the output's temporary name, file creation, the compression choice
//! and [`ColumnWriter`], a chunked 1-D dataset whose chunks are compressed on the rayon
//! pool and handed to libhdf5 already compressed (`H5Dwrite_chunk`).
//!
//! The dataset keeps the filter pipeline a reader expects (Blosc, filter 32001, with the
//! cd_values hdf5-blosc / hdf5plugin record; or gzip; or none), so h5py + hdf5plugin,
//! DSEC's slicer and snowkey's readers read the files as if libhdf5 had compressed them.
//! Every chunk is compressed on its own (one thread, fixed parameters) and written in index
//! order from the calling thread, in batches of a fixed number of chunks: the file's bytes
//! do not depend on the number of threads.

use super::h5util::h5err;
use crate::io::IoError;
use rayon::prelude::*;
use std::collections::VecDeque;
use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::mpsc::{channel, sync_channel, Receiver, Sender, TryRecvError};
use std::sync::{Arc, Mutex};

/// Compression of the event datasets snowkey writes (`--compression`, recipe
/// `[output] compression`). Levels are Blosc's `clevel` (1..=9, what the file records and
/// what `hdf5plugin.Blosc(clevel=...)` takes; Blosc maps zstd clevel `c` to zstd level
/// `2c - 1`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Compression {
    /// Blosc (filter 32001) with zstd and byte shuffle: DSEC's own filter.
    Zstd(u8),
    /// Blosc (filter 32001) with lz4 and byte shuffle: fastest, larger files.
    Lz4(u8),
    /// gzip (HDF5 filter 1) at this level (1..=9): readable by any HDF5 without plugins.
    Deflate(u8),
    /// Chunked, no filter.
    None,
}

impl Compression {
    /// The default of every command that writes events: see `docs/performance.md`
    /// ("Compression of event files") for the table it was chosen from.
    pub const DEFAULT: Compression = Compression::Zstd(2);

    /// The accepted spellings, for error messages.
    pub const SYNTAX: &'static str =
        "zstd[:LEVEL], lz4[:LEVEL], gzip[:LEVEL] or none (LEVEL 1..=9)";

    fn check(self) -> Result<Self, String> {
        match self {
            Compression::Zstd(l) | Compression::Lz4(l) | Compression::Deflate(l)
                if !(1..=9).contains(&l) =>
            {
                Err(format!("compression level {l} is outside 1..=9"))
            }
            c => Ok(c),
        }
    }
}

impl Default for Compression {
    fn default() -> Self {
        Compression::DEFAULT
    }
}

impl fmt::Display for Compression {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Compression::Zstd(l) => write!(f, "zstd:{l}"),
            Compression::Lz4(l) => write!(f, "lz4:{l}"),
            Compression::Deflate(l) => write!(f, "gzip:{l}"),
            Compression::None => write!(f, "none"),
        }
    }
}

impl serde::Serialize for Compression {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl FromStr for Compression {
    type Err = String;

    /// `zstd`, `zstd:3`, `lz4`, `lz4:9`, `gzip:4`, `none` (levels default to 2 for zstd,
    /// 5 for lz4 and 4 for gzip).
    fn from_str(s: &str) -> Result<Self, String> {
        let s = s.trim();
        let (name, level) = match s.split_once(':') {
            Some((n, l)) => {
                let l = l
                    .trim()
                    .parse::<u8>()
                    .map_err(|_| format!("`{s}`: the level must be a number 1..=9"))?;
                (n.trim(), Some(l))
            }
            None => (s, None),
        };
        let c = match name.to_ascii_lowercase().as_str() {
            "zstd" => Compression::Zstd(level.unwrap_or(2)),
            "lz4" => Compression::Lz4(level.unwrap_or(5)),
            "gzip" | "deflate" => Compression::Deflate(level.unwrap_or(4)),
            "none" if level.is_none() => Compression::None,
            _ => return Err(format!("`{s}`: use {}", Compression::SYNTAX)),
        };
        c.check().map_err(|e| format!("`{s}`: {e}"))
    }
}

/// Chunks per parallel batch of a [`ColumnWriter`]: a constant, so that the sequence of
/// libhdf5 calls (and the file's bytes) is the same for every thread count.
const BATCH_CHUNKS: usize = 32;

/// Compressed batches not yet written, at most this many per file (then the writer waits
/// for the oldest): bounds the memory of the batches in flight (~2 MB each). With 8, a
/// loaded machine (compression jobs waiting for a core) kept ~10 MB more in flight than an
/// idle one (`composite` on 1.8e7 events: 76-80 MB instead of 67 MB); with 4, 68-69 MB
/// loaded. Speed, alternating runs: file-to-file `composite` bench 686-739 ms against
/// 708-720 ms with 8; `convert` of 8 s of simulated snow 1.29-1.41 s against 1.27-1.37 s.
const MAX_PENDING: usize = 4;

/// The batches of the columns of one file on their way to libhdf5, in the order the
/// columns handed them over: batches are compressed on the rayon pool while the caller
/// goes on, and written (`H5Dwrite_chunk`) strictly in that order, so the file's bytes
/// are those of writing every batch at once. One queue per file, shared by its
/// [`ColumnWriter`]s; used from the file's writer thread only.
#[derive(Clone, Default)]
pub(crate) struct WriteQueue(Arc<Mutex<QueueInner>>);

#[derive(Default)]
struct QueueInner {
    pending: VecDeque<Pending>,
    /// Chunk buffers of written batches, for the next ones.
    free: Vec<Vec<Vec<u8>>>,
}

/// A batch handed over: where it goes and its chunks (compressed, or why not) to come.
struct Pending {
    ds: hdf5::Dataset,
    object: String,
    chunk: usize,
    /// Values of the dataset before the batch, and after it.
    start: u64,
    end: u64,
    rx: Receiver<Result<Vec<Vec<u8>>, String>>,
}

impl WriteQueue {
    pub(crate) fn new() -> Self {
        Self::default()
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, QueueInner> {
        // Only the writer thread takes the lock; a panic while it held it leaves a
        // consistent queue (written batches are popped after their writes).
        self.0.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Write the finished batches at the head of the queue; wait for the oldest while
    /// more than `keep` are pending.
    fn pump(&self, path: &Path, keep: usize) -> Result<(), IoError> {
        let mut q = self.lock();
        while let Some(head) = q.pending.front() {
            let done = if q.pending.len() > keep {
                head.rx
                    .recv()
                    .map_err(|_| "the compression job stopped".to_string())
            } else {
                match head.rx.try_recv() {
                    Ok(r) => Ok(r),
                    Err(TryRecvError::Empty) => break,
                    Err(TryRecvError::Disconnected) => Err("the compression job stopped".into()),
                }
            };
            let head = q.pending.pop_front().expect("head exists");
            let packed = done
                .and_then(|r| r)
                .map_err(|e| h5err(path, &head.object, format!("compressing failed: {e}")))?;
            write_chunks(
                path,
                &head.ds,
                &head.object,
                head.chunk,
                head.start,
                head.end,
                &packed,
            )?;
            q.free.push(packed);
        }
        Ok(())
    }

    /// Write every pending batch.
    fn drain(&self, path: &Path) -> Result<(), IoError> {
        self.pump(path, 0)
    }
}

/// Resize `ds` to `end` values and write `packed` (compressed chunks from value `start`).
fn write_chunks(
    path: &Path,
    ds: &hdf5::Dataset,
    object: &str,
    chunk: usize,
    start: u64,
    end: u64,
    packed: &[Vec<u8>],
) -> Result<(), IoError> {
    ds.resize(end as usize)
        .map_err(|e| h5err(path, object, format!("writing failed: {e}")))?;
    let id = ds.id();
    for (k, data) in packed.iter().enumerate() {
        let offset = [(start + (k * chunk) as u64) as hdf5_sys::h5::hsize_t];
        // SAFETY: a live dataset id, a 1-element offset for this 1-D dataset, and a
        // buffer of `data.len()` bytes; libhdf5 calls are serialised by its lock.
        let failed = hdf5::sync::sync(|| {
            let rc = unsafe {
                hdf5_sys::h5d::H5Dwrite_chunk(
                    id,
                    hdf5_sys::h5p::H5P_DEFAULT,
                    0,
                    offset.as_ptr(),
                    data.len(),
                    data.as_ptr().cast(),
                )
            };
            (rc < 0).then(|| hdf5::Error::query().map_or_else(|e| e.to_string(), |e| e.to_string()))
        });
        if let Some(detail) = failed {
            return Err(h5err(
                path,
                object,
                format!(
                    "writing chunk {} failed: {detail}",
                    offset[0] / chunk as u64
                ),
            ));
        }
    }
    Ok(())
}

/// Compress the whole chunks of `src` into `packed` (one buffer per chunk) in parallel.
fn compress_batch<T: Copy + Sync>(
    comp: Compression,
    chunk: usize,
    src: &[T],
    packed: &mut Vec<Vec<u8>>,
) -> Result<(), String> {
    let nchunks = src.len() / chunk;
    packed.resize_with(nchunks, Vec::new);
    let elem = std::mem::size_of::<T>();
    let failed = src[..nchunks * chunk]
        .par_chunks(chunk)
        .zip(packed.par_iter_mut())
        .map(|(src, dst)| {
            // SAFETY: `T` is a plain integer type (H5Type + Copy), viewed as bytes.
            let bytes = unsafe {
                std::slice::from_raw_parts(src.as_ptr().cast::<u8>(), std::mem::size_of_val(src))
            };
            compress_chunk(comp, elem, bytes, dst)
        })
        .find_any(|r| r.is_err());
    match failed {
        Some(Err(e)) => Err(e),
        _ => Ok(()),
    }
}

/// A resizable, chunked 1-D dataset fed in pieces. Full chunks are compressed in
/// parallel batches and written with `H5Dwrite_chunk` through the file's [`WriteQueue`];
/// [`ColumnWriter::finish`] writes the last, partial chunk (padded with zeros, the fill
/// value, as libhdf5 stores edge chunks) and everything still queued.
pub(crate) struct ColumnWriter<T> {
    ds: hdf5::Dataset,
    comp: Compression,
    buf: Vec<T>,
    chunk: usize,
    queue: WriteQueue,
    /// Buffers of batches compressed, back from the jobs for reuse.
    back: (Sender<Vec<T>>, Receiver<Vec<T>>),
    written: u64,
    object: String,
}

impl<T: hdf5::H5Type + Copy + Default + Send + Sync + 'static> ColumnWriter<T> {
    pub(crate) fn create(
        path: &Path,
        parent: &hdf5::Group,
        name: &str,
        object: &str,
        chunk: usize,
        comp: Compression,
        queue: &WriteQueue,
    ) -> Result<Self, IoError> {
        let chunk = chunk.max(1);
        let comp = comp
            .check()
            .map_err(|e| h5err(path, object, format!("cannot create: {e}")))?;
        let b = parent.new_dataset::<T>().chunk(chunk).shape(0..);
        let b = match comp {
            Compression::Zstd(level) => b.blosc_zstd(level, true),
            Compression::Lz4(level) => b.blosc_lz4(level, true),
            Compression::Deflate(level) => b.deflate(level),
            Compression::None => b,
        };
        let ds = b
            .create(name)
            .map_err(|e| h5err(path, object, format!("cannot create: {e}")))?;
        Ok(Self {
            ds,
            comp,
            buf: Vec::with_capacity(chunk * BATCH_CHUNKS),
            chunk,
            queue: queue.clone(),
            back: channel(),
            written: 0,
            object: object.to_string(),
        })
    }

    /// Number of values pushed so far.
    pub(crate) fn len(&self) -> u64 {
        self.written + self.buf.len() as u64
    }

    pub(crate) fn extend(&mut self, path: &Path, v: &[T]) -> Result<(), IoError> {
        let batch = self.chunk * BATCH_CHUNKS;
        let mut rest = v;
        while !rest.is_empty() {
            let take = (batch - self.buf.len()).min(rest.len());
            self.buf.extend_from_slice(&rest[..take]);
            rest = &rest[take..];
            if self.buf.len() == batch {
                self.write_batch(path, batch)?;
            }
        }
        Ok(())
    }

    pub(crate) fn push(&mut self, path: &Path, v: T) -> Result<(), IoError> {
        self.extend(path, std::slice::from_ref(&v))
    }

    /// Write what is buffered, the last chunk padded, and everything the file's queue
    /// holds; the writer must not be fed after.
    pub(crate) fn finish(&mut self, path: &Path) -> Result<(), IoError> {
        let n = self.buf.len();
        if n > 0 {
            let padded = n.div_ceil(self.chunk) * self.chunk;
            self.buf.resize(padded, T::default());
            self.write_batch(path, n)?;
        }
        self.queue.drain(path)
    }

    /// Hand `self.buf` (whole chunks) over to be compressed and written: `len` values of
    /// it belong to the dataset (fewer than the buffer only at the end). From a rayon
    /// worker (a pipeline job) the batch is compressed right here on the pool (a worker
    /// must not wait for jobs queued behind it); from any other thread on the pool while
    /// the caller goes on.
    fn write_batch(&mut self, path: &Path, len: usize) -> Result<(), IoError> {
        let (chunk, comp) = (self.chunk, self.comp);
        let start = self.written;
        let end = start + len as u64;
        self.written = end;
        let mut packed = self.queue.lock().free.pop().unwrap_or_default();
        let (tx, rx) = sync_channel(1);
        if rayon::current_thread_index().is_some() {
            let r = compress_batch(comp, chunk, &self.buf, &mut packed);
            let _ = tx.send(r.map(|()| packed));
            self.buf.clear();
        } else {
            let fresh = self
                .back
                .1
                .try_recv()
                .unwrap_or_else(|_| Vec::with_capacity(chunk * BATCH_CHUNKS));
            let mut src = std::mem::replace(&mut self.buf, fresh);
            let back = self.back.0.clone();
            rayon::spawn(move || {
                let r = compress_batch(comp, chunk, &src, &mut packed);
                let _ = tx.send(r.map(|()| packed));
                src.clear();
                let _ = back.send(src);
            });
        }
        self.queue.lock().pending.push_back(Pending {
            ds: self.ds.clone(),
            object: self.object.clone(),
            chunk,
            start,
            end,
            rx,
        });
        self.queue.pump(path, MAX_PENDING)
    }
}

/// Compress one chunk (`src`: its bytes, elements of `elem` bytes) into `dst` as the
/// dataset's filter would.
fn compress_chunk(
    comp: Compression,
    elem: usize,
    src: &[u8],
    dst: &mut Vec<u8>,
) -> Result<(), String> {
    dst.clear();
    match comp {
        Compression::None => dst.extend_from_slice(src),
        Compression::Zstd(level) => blosc_compress(c"zstd", level, elem, src, dst)?,
        Compression::Lz4(level) => blosc_compress(c"lz4", level, elem, src, dst)?,
        Compression::Deflate(level) => deflate(level, src, dst)?,
    }
    Ok(())
}

/// A Blosc 1 buffer with byte shuffle, as hdf5-blosc's filter writes it (the same call with
/// the same automatic block size, on one thread, through the context API: no global state).
fn blosc_compress(
    codec: &std::ffi::CStr,
    level: u8,
    elem: usize,
    src: &[u8],
    dst: &mut Vec<u8>,
) -> Result<(), String> {
    let cap = src.len() + blosc_src::BLOSC_MAX_OVERHEAD as usize;
    dst.reserve(cap);
    // SAFETY: `src` is live for `src.len()` bytes; `dst` has capacity `cap` and Blosc
    // writes at most `cap` bytes; the compressor name is NUL-terminated.
    let n = unsafe {
        blosc_src::blosc_compress_ctx(
            i32::from(level),
            blosc_src::BLOSC_SHUFFLE as i32,
            elem,
            src.len(),
            src.as_ptr().cast(),
            dst.as_mut_ptr().cast(),
            cap,
            codec.as_ptr(),
            0,
            1,
        )
    };
    if n <= 0 {
        return Err(format!("Blosc returned {n}"));
    }
    // SAFETY: Blosc initialised the first `n <= cap` bytes.
    unsafe { dst.set_len(n as usize) };
    Ok(())
}

/// A zlib stream, as HDF5's deflate filter writes it (`compress2` at this level).
fn deflate(level: u8, src: &[u8], dst: &mut Vec<u8>) -> Result<(), String> {
    // SAFETY: a pure function of its argument.
    let cap = unsafe { libz_sys::compressBound(src.len() as libz_sys::uLong) } as usize;
    dst.reserve(cap);
    let mut n = cap as libz_sys::uLongf;
    // SAFETY: `dst` has capacity `cap` (passed in `n`), `src` is live for its length.
    let rc = unsafe {
        libz_sys::compress2(
            dst.as_mut_ptr(),
            &mut n,
            src.as_ptr(),
            src.len() as libz_sys::uLong,
            i32::from(level),
        )
    };
    if rc != libz_sys::Z_OK {
        return Err(format!("zlib returned {rc}"));
    }
    // SAFETY: zlib initialised the first `n <= cap` bytes.
    unsafe { dst.set_len(n as usize) };
    Ok(())
}

/// Create an HDF5 file for writing (at a temporary path; `shown` is the path errors name).
/// Two settings make the output the same on every HDF5 version and every run: the oldest
/// file format (what h5py writes by default and what DSEC's own files use, readable by any
/// HDF5 since 1.8), and no object times (otherwise each run's clock ends up in the object
/// headers, and two identical runs write different bytes).
pub(crate) fn create_file(tmp: &Path, shown: &Path) -> Result<hdf5::File, IoError> {
    hdf5::File::with_options()
        .with_fapl(|p| p.libver_earliest())
        .with_fcpl(|p| p.obj_track_times(false))
        .create(tmp)
        .map_err(|e| h5err(shown, "/", format!("cannot create: {e}")))
}

/// Output written under a temporary name in the target folder; [`TempOutput::persist`]
/// renames it into place, dropping it deletes it.
pub(crate) struct TempOutput {
    tmp: tempfile::TempPath,
    path: PathBuf,
}

impl TempOutput {
    pub(crate) fn new(path: &Path) -> Result<Self, IoError> {
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "out".into());
        let tmp = tempfile::Builder::new()
            .prefix(&format!(".{name}."))
            .suffix(".partial")
            .tempfile_in(&dir)
            .map_err(|e| IoError::os(path, e))?
            .into_temp_path();
        Ok(Self {
            tmp,
            path: path.to_path_buf(),
        })
    }

    /// The temporary path to write to.
    pub(crate) fn tmp_path(&self) -> &Path {
        &self.tmp
    }

    pub(crate) fn persist(self) -> Result<(), IoError> {
        let path = self.path;
        // tempfile creates 0600; outputs are ordinary files.
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let perm = std::fs::Permissions::from_mode(0o644);
            std::fs::set_permissions(&self.tmp, perm).map_err(|e| IoError::os(&path, e))?;
        }
        self.tmp
            .persist(&path)
            .map_err(|e| IoError::os(&path, e.error))
    }
}

#[cfg(test)]
mod tests {
    use super::Compression;

    #[test]
    fn parses_and_prints_compression() {
        for (s, c) in [
            ("zstd", Compression::Zstd(2)),
            ("zstd:5", Compression::Zstd(5)),
            ("ZSTD : 9", Compression::Zstd(9)),
            ("lz4", Compression::Lz4(5)),
            ("lz4:1", Compression::Lz4(1)),
            ("gzip", Compression::Deflate(4)),
            ("none", Compression::None),
        ] {
            assert_eq!(s.parse::<Compression>(), Ok(c), "{s}");
            assert_eq!(c.to_string().parse::<Compression>(), Ok(c));
        }
        for bad in ["zstd:0", "zstd:10", "zstd:x", "brotli", "none:1", ""] {
            let e = bad.parse::<Compression>().unwrap_err();
            assert!(e.contains(&format!("`{}`", bad.trim())), "{bad}: {e}");
        }
    }
}
