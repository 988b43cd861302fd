//! Small HDF5 helpers shared by the DSEC and EVSnow readers: error mapping, integer dtype
//! dispatch with range-checked widening, filter checks. Writing lives in `h5write`.

use crate::io::IoError;
use hdf5::types::{IntSize, TypeDescriptor};
use std::ops::Range;
use std::path::Path;

/// Build an [`IoError::Hdf5`] naming the file and the object.
pub(crate) fn h5err(path: &Path, object: &str, message: impl Into<String>) -> IoError {
    IoError::Hdf5 {
        path: path.to_path_buf(),
        object: object.to_string(),
        message: message.into(),
    }
}

/// Well-known HDF5 filter ids and the plugin that provides them.
fn filter_name(id: i32) -> &'static str {
    match id {
        1 => "deflate (gzip)",
        2 => "shuffle",
        3 => "fletcher32",
        4 => "szip",
        5 => "nbit",
        6 => "scaleoffset",
        307 => "bzip2",
        32000 => "lzf",
        32001 => "blosc",
        32004 => "lz4",
        32008 => "bitshuffle",
        32013 => "zfp",
        32015 => "zstd",
        32017 => "sz",
        32026 => "blosc2",
        0x8ECF => "ECF (Prophesee Metavision)",
        _ => "unknown filter",
    }
}

/// Fail with a clear message when a dataset needs a filter this HDF5 cannot decode.
pub(crate) fn check_filters(path: &Path, object: &str, ds: &hdf5::Dataset) -> Result<(), IoError> {
    // `Dataset::filters()` returns an empty list for a pipeline it cannot parse; reading
    // such a dataset then reaches hdf5-metno's Blosc callback with parameters it does not
    // check (an unknown compressor code crashes it). Parse strictly and refuse instead.
    let dcpl = ds.dcpl().map_err(|e| {
        h5err(
            path,
            object,
            format!("cannot read its creation properties: {e}"),
        )
    })?;
    let filters = dcpl.get_filters().map_err(|e| {
        h5err(
            path,
            object,
            format!("has an invalid filter pipeline ({e}); the file is corrupt"),
        )
    })?;
    for f in filters {
        let id = f.id();
        if !hdf5::filters::Filter::get_info(id).decode_enabled {
            let hint = if id == 0x8ECF {
                "no open implementation exists; convert the recording to RAW with Metavision \
                 and read that instead"
                    .to_string()
            } else {
                "install the plugin (`pip install hdf5plugin`) and point HDF5 at it: \
                 export HDF5_PLUGIN_PATH=$(python3 -c 'import hdf5plugin; \
                 print(hdf5plugin.PLUGIN_PATH)')"
                    .to_string()
            };
            return Err(h5err(
                path,
                object,
                format!(
                    "compressed with HDF5 filter {id} ({}), which is not available ({hint})",
                    filter_name(id)
                ),
            ));
        }
    }
    Ok(())
}

/// Integer storage type of a dataset.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum IntType {
    U8,
    U16,
    U32,
    U64,
    I8,
    I16,
    I32,
    I64,
}

impl IntType {
    pub(crate) fn name(self) -> &'static str {
        match self {
            IntType::U8 => "uint8",
            IntType::U16 => "uint16",
            IntType::U32 => "uint32",
            IntType::U64 => "uint64",
            IntType::I8 => "int8",
            IntType::I16 => "int16",
            IntType::I32 => "int32",
            IntType::I64 => "int64",
        }
    }
}

/// The integer type of a dataset, or an error naming what it is instead.
pub(crate) fn int_type(path: &Path, object: &str, ds: &hdf5::Dataset) -> Result<IntType, IoError> {
    let desc = ds
        .dtype()
        .and_then(|d| d.to_descriptor())
        .map_err(|e| h5err(path, object, format!("cannot read the datatype: {e}")))?;
    Ok(match desc {
        TypeDescriptor::Unsigned(IntSize::U1) => IntType::U8,
        TypeDescriptor::Unsigned(IntSize::U2) => IntType::U16,
        TypeDescriptor::Unsigned(IntSize::U4) => IntType::U32,
        TypeDescriptor::Unsigned(IntSize::U8) => IntType::U64,
        TypeDescriptor::Integer(IntSize::U1) => IntType::I8,
        TypeDescriptor::Integer(IntSize::U2) => IntType::I16,
        TypeDescriptor::Integer(IntSize::U4) => IntType::I32,
        TypeDescriptor::Integer(IntSize::U8) => IntType::I64,
        TypeDescriptor::Boolean => IntType::U8,
        other => {
            return Err(h5err(
                path,
                object,
                format!("has datatype {other:?}; an integer datatype is required"),
            ))
        }
    })
}

/// A 1-D integer dataset opened for range-checked reads.
#[derive(Debug, Clone)]
pub(crate) struct IntColumn {
    pub ds: hdf5::Dataset,
    pub ty: IntType,
    pub len: u64,
    pub object: String,
    /// Chunked and unfiltered (`Some(false)`) or filtered by Blosc alone (`Some(true)`):
    /// chunk sizes and Blosc headers are checked before HDF5 reads them.
    pub guard: Option<bool>,
}

impl IntColumn {
    /// Open `object` in `file`, requiring a 1-D integer dataset with available filters.
    pub(crate) fn open(path: &Path, file: &hdf5::Group, object: &str) -> Result<Self, IoError> {
        if !link_exists(file, object) {
            return Err(h5err(
                path,
                object,
                "missing (this is not a DSEC events file?)",
            ));
        }
        let ds = file
            .dataset(object)
            .map_err(|e| h5err(path, object, format!("cannot open as a dataset: {e}")))?;
        let shape = ds.shape();
        if shape.len() != 1 {
            return Err(h5err(
                path,
                object,
                format!("has shape {shape:?}; a 1-D dataset is required"),
            ));
        }
        let ty = int_type(path, object, &ds)?;
        check_filters(path, object, &ds)?;
        let filters = ds.filters();
        check_contiguous(path, object, &ds)?;
        let guard = match (ds.chunk().is_some(), filters.as_slice()) {
            (true, []) => Some(false),
            (true, [f]) if f.id() == 32001 => Some(true),
            _ => None,
        };
        Ok(Self {
            ds,
            ty,
            len: shape[0] as u64,
            object: object.to_string(),
            guard,
        })
    }

    /// Read `[r.start, r.end)` converting each value with `conv`; a value `conv` rejects
    /// gives an error naming the dataset, the index and the allowed range in `what`.
    pub(crate) fn read_conv<T>(
        &self,
        path: &Path,
        r: Range<u64>,
        what: &str,
        conv: impl Fn(i128) -> Option<T>,
    ) -> Result<Vec<T>, IoError> {
        macro_rules! go {
            ($s:ty) => {{
                let v = self.read_native::<$s>(path, r.clone())?;
                let mut out = Vec::with_capacity(v.len());
                for (i, &a) in v.iter().enumerate() {
                    match conv(a as i128) {
                        Some(b) => out.push(b),
                        None => {
                            return Err(h5err(
                                path,
                                &self.object,
                                format!(
                                    "value {a} at index {} is out of range ({what})",
                                    r.start + i as u64
                                ),
                            ))
                        }
                    }
                }
                out
            }};
        }
        Ok(match self.ty {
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

    /// Read `[r.start, r.end)` in the storage type `S` (must match `self.ty`).
    pub(crate) fn read_native<S: hdf5::H5Type>(
        &self,
        path: &Path,
        r: Range<u64>,
    ) -> Result<Vec<S>, IoError> {
        if r.end > self.len || r.start > r.end {
            return Err(range_err(path, &self.object, &r, self.len));
        }
        if r.start == r.end {
            return Ok(Vec::new());
        }
        if let Some(blosc) = self.guard {
            super::fastread::check_chunks(path, &self.ds, &self.object, r.clone(), blosc, self.ty)?;
        }
        let sel = r.start as usize..r.end as usize;
        self.ds
            .read_slice_1d::<S, _>(sel)
            .map(|a| a.into_raw_vec_and_offset().0)
            .map_err(|e| {
                h5err(
                    path,
                    &self.object,
                    format!(
                        "reading elements [{}, {}) failed: {e} (the file may be truncated or \
                         corrupt)",
                        r.start, r.end
                    ),
                )
            })
    }
}

/// A contiguous or compact dataset must store exactly its shape times its element size,
/// a contiguous one inside the file: libhdf5 1.10 trusts the layout message and copies
/// past its buffers on a corrupt one (fuzz finding 8: a compact `u16` dataset whose data
/// buffer is smaller than its shape). A contiguous dataset never written (no address)
/// reads as fill values and passes. Chunked datasets are checked chunk by chunk on read.
pub(crate) fn check_contiguous(
    path: &Path,
    object: &str,
    ds: &hdf5::Dataset,
) -> Result<(), IoError> {
    use hdf5::dataset::Layout;
    let layout = ds.layout();
    let offset = match layout {
        Layout::Contiguous => match ds.offset() {
            Some(o) => Some(o),
            None => return Ok(()),
        },
        Layout::Compact => None,
        _ => return Ok(()),
    };
    let elem = ds
        .dtype()
        .map(|d| d.size() as u64)
        .map_err(|e| h5err(path, object, format!("has an unreadable datatype: {e}")))?;
    let bytes = (ds.size() as u64).saturating_mul(elem);
    let stored = ds.storage_size();
    let kind = if offset.is_some() {
        "contiguous"
    } else {
        "compact"
    };
    if stored != bytes {
        return Err(h5err(
            path,
            object,
            format!(
                "is {kind} with {stored} bytes stored where its shape and type need {bytes} \
                 (the file is corrupt)"
            ),
        ));
    }
    if let Some(offset) = offset {
        let file_len = std::fs::metadata(path).map(|m| m.len()).unwrap_or(u64::MAX);
        if offset.checked_add(stored).is_none_or(|end| end > file_len) {
            return Err(h5err(
                path,
                object,
                format!(
                    "is contiguous at bytes [{offset}, {offset} + {stored}) beyond the end of \
                     the {file_len}-byte file (the file is truncated or corrupt)"
                ),
            ));
        }
    }
    Ok(())
}

/// Whether a (possibly nested) link exists, without HDF5 errors for missing parents.
pub(crate) fn link_exists(g: &hdf5::Group, object: &str) -> bool {
    let mut cur = String::new();
    for part in object.split('/').filter(|s| !s.is_empty()) {
        if !cur.is_empty() {
            cur.push('/');
        }
        cur.push_str(part);
        if !g.link_exists(&cur) {
            return false;
        }
    }
    !cur.is_empty()
}

/// Open an HDF5 file for reading, mapping failures (missing, truncated, not HDF5) to
/// errors naming the file.
pub(crate) fn open_file(path: &Path, chunk_cache_bytes: usize) -> Result<hdf5::File, IoError> {
    if let Err(e) = std::fs::metadata(path) {
        return Err(IoError::os(path, e));
    }
    check_superblock(path)?;
    hdf5::File::with_options()
        // No flock: files are only read, and a lock inherited by a child process of any
        // thread (HDF5 opens without O_CLOEXEC) would otherwise make opens fail at random.
        .with_fapl(|p| {
            p.chunk_cache(1021, chunk_cache_bytes, 1.0)
                .file_locking(false)
        })
        .open(path)
        .map_err(|e| {
            h5err(
                path,
                "/",
                format!("cannot open as HDF5: {e} (the file is truncated, corrupt or not HDF5)"),
            )
        })
}

/// Check what libhdf5 1.10 trusts in a version 0/1 superblock before it opens the file: the
/// driver information block must lie inside the file. libhdf5 allocates and reads the size
/// that block declares (fuzz finding 9: a 32 KB file whose driver block claimed 4 GB made
/// it allocate and zero 4 GB). Files without a superblock signature, or with a newer
/// superblock, are left to libhdf5.
pub(crate) fn check_superblock(path: &Path) -> Result<(), IoError> {
    use std::io::{Read, Seek, SeekFrom};
    let mut f = std::fs::File::open(path).map_err(|e| IoError::os(path, e))?;
    let len = f.metadata().map_err(|e| IoError::os(path, e))?.len();
    let bad = |m: String| h5err(path, "/", format!("corrupt HDF5 superblock: {m}"));
    // The signature is at 0, 512, 1024, 2048, ... (after a user block).
    let mut at = 0u64;
    let mut head = [0u8; 128];
    let found = loop {
        if at + 8 > len {
            break None;
        }
        f.seek(SeekFrom::Start(at))
            .map_err(|e| IoError::os(path, e))?;
        let mut buf = Vec::with_capacity(head.len());
        f.by_ref()
            .take(head.len() as u64)
            .read_to_end(&mut buf)
            .map_err(|e| IoError::os(path, e))?;
        let n = buf.len();
        head[..n].copy_from_slice(&buf);
        if n >= 8 && head[..8] == *b"\x89HDF\r\n\x1a\n" {
            break Some(n);
        }
        at = if at == 0 { 512 } else { at * 2 };
    };
    let Some(n) = found else { return Ok(()) };
    let version = head[8];
    if version > 1 {
        return Ok(());
    }
    let so = head[13] as usize;
    if !matches!(so, 2 | 4 | 8) {
        return Err(bad(format!("size of offsets {so}")));
    }
    let fields = if version == 0 { 24 } else { 28 };
    if n < fields + 4 * so {
        return Err(bad("it is cut short".into()));
    }
    let addr = |k: usize| {
        let v = le_uint(&head[fields + k * so..fields + (k + 1) * so]);
        // All ones: the undefined address.
        (v != u64::MAX >> (64 - 8 * so as u32)).then_some(v)
    };
    let base = addr(0).unwrap_or(at);
    // The root group's symbol table entry follows the four addresses; with cache type 1
    // its scratch pad holds the addresses of the group's B-tree and local heap. libhdf5
    // 1.10 crashed (NULL memcpy while loading the heap) on a file whose heap address
    // pointed at garbage (fuzz finding 10), so both must be what they claim, and the heap's
    // data segment must lie inside the file.
    let entry = fields + 4 * so;
    if n >= entry + 2 * so + 8 + 2 * so {
        let rd = |at: usize| le_uint(&head[at..at + so]);
        let cache = u32::from_le_bytes(
            head[entry + 2 * so..entry + 2 * so + 4]
                .try_into()
                .unwrap_or([0; 4]),
        );
        if cache == 1 {
            let (tree, heap) = (rd(entry + 2 * so + 8), rd(entry + 3 * so + 8));
            let mut sig = [0u8; 8 + 3 * 8];
            for (what, a, want) in [("B-tree", tree, b"TREE"), ("local heap", heap, b"HEAP")] {
                let pos = base.saturating_add(a);
                let need = if want == b"HEAP" { 8 + 3 * so } else { 4 };
                let ok = pos.saturating_add(need as u64) <= len && {
                    f.seek(SeekFrom::Start(pos))
                        .map_err(|e| IoError::os(path, e))?;
                    f.read_exact(&mut sig[..need])
                        .map_err(|e| IoError::os(path, e))?;
                    &sig[..4] == want
                };
                if !ok {
                    return Err(bad(format!(
                        "the root group's {what} address {a} does not point at one"
                    )));
                }
            }
            let field = |k: usize| le_uint(&sig[8 + k * so..8 + (k + 1) * so]);
            let (size, data) = (field(0), field(2));
            if base.saturating_add(data).saturating_add(size) > len {
                return Err(bad(format!(
                    "the root group's local heap has {size} bytes at {data}, beyond the end of \
                     the {len}-byte file"
                )));
            }
        }
    }
    if let Some(drv) = addr(3) {
        let pos = base
            .checked_add(drv)
            .filter(|&p| p.saturating_add(16) <= len);
        let Some(pos) = pos else {
            return Err(bad(format!(
                "driver information block at {drv} lies beyond the end of the {len}-byte file"
            )));
        };
        let mut b = [0u8; 16];
        f.seek(SeekFrom::Start(pos))
            .map_err(|e| IoError::os(path, e))?;
        f.read_exact(&mut b).map_err(|e| IoError::os(path, e))?;
        let size = u32::from_le_bytes([b[4], b[5], b[6], b[7]]) as u64;
        if pos + 16 + size > len {
            return Err(bad(format!(
                "driver information block at {drv} declares {size} bytes, beyond the end of \
                 the {len}-byte file"
            )));
        }
    }
    Ok(())
}

/// An unsigned little-endian integer of 1 to 8 bytes.
fn le_uint(b: &[u8]) -> u64 {
    let mut a = [0u8; 8];
    a[..b.len()].copy_from_slice(b);
    u64::from_le_bytes(a)
}

/// The error for a read of `r` outside a dataset of `len` elements.
pub(crate) fn range_err(path: &Path, object: &str, r: &Range<u64>, len: u64) -> IoError {
    h5err(
        path,
        object,
        format!(
            "read of [{}, {}) outside its {len} elements",
            r.start, r.end
        ),
    )
}

/// Read a column as `u16` (x, y), widening/narrowing any integer type with a range check.
pub(crate) fn read_u16(path: &Path, c: &IntColumn, r: Range<u64>) -> Result<Vec<u16>, IoError> {
    if c.ty == IntType::U16 {
        return c.read_native::<u16>(path, r);
    }
    c.read_conv(path, r, "must fit 0..=65535", |v| u16::try_from(v).ok())
}

/// Read a polarity column as `u8`: values 0/1, or -1/1 (-1 mapped to 0).
/// A stored polarity value as 0 (OFF; stored 0 or -1) or 1 (ON); `None` for anything else.
pub(crate) fn polarity_of(v: i128) -> Option<u8> {
    match v {
        -1 | 0 => Some(0),
        1 => Some(1),
        _ => None,
    }
}

/// An error naming the first value of `v` that is not 0 or 1 (`start`: index of `v[0]`).
pub(crate) fn check_polarity(
    path: &Path,
    object: &str,
    v: &[u8],
    start: u64,
) -> Result<(), IoError> {
    match v.iter().position(|&p| p > 1) {
        Some(i) => Err(h5err(
            path,
            object,
            format!(
                "value {} at index {} is not a polarity (0 = OFF, 1 = ON)",
                v[i],
                start + i as u64
            ),
        )),
        None => Ok(()),
    }
}

pub(crate) fn read_polarity(path: &Path, c: &IntColumn, r: Range<u64>) -> Result<Vec<u8>, IoError> {
    let v = if c.ty == IntType::U8 {
        c.read_native::<u8>(path, r.clone())?
    } else {
        c.read_conv(path, r.clone(), "polarity must be 0, 1 or -1", polarity_of)?
    };
    check_polarity(path, &c.object, &v, r.start)?;
    Ok(v)
}

/// Read a column as `u8` labels (any integer type, 0..=255).
pub(crate) fn read_u8(path: &Path, c: &IntColumn, r: Range<u64>) -> Result<Vec<u8>, IoError> {
    if c.ty == IntType::U8 {
        return c.read_native::<u8>(path, r);
    }
    c.read_conv(path, r, "must fit 0..=255", |v| u8::try_from(v).ok())
}

/// Read a time column and add `offset`, giving absolute `i64` microseconds.
pub(crate) fn read_time(
    path: &Path,
    c: &IntColumn,
    r: Range<u64>,
    offset: i64,
) -> Result<Vec<i64>, IoError> {
    match c.ty {
        IntType::U32 => {
            let v = c.read_native::<u32>(path, r)?;
            // u32 + i64 offset: the checked range at open makes this exact for every offset
            // with |offset| < 2^62.
            Ok(v.into_iter().map(|t| t as i64 + offset).collect())
        }
        IntType::I64 if offset == 0 => c.read_native::<i64>(path, r),
        _ => c.read_conv(path, r, "time + t_offset must fit in i64", |v| {
            i64::try_from(v + offset as i128).ok()
        }),
    }
}

/// An error naming the first pair of events of `t` (relative µs; `base`: index of `t[0]`)
/// that is out of order.
pub(crate) fn check_sorted(path: &Path, t: &[i64], base: u64) -> Result<(), IoError> {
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
