//! NumPy `.npz` (a zip of `.npy` files): separate 1-D arrays `x`, `y`, `t`, `p` (other
//! accepted names: `ts`/`timestamp`, `pol`/`polarity`), or a single structured array.
//! Arrays are loaded into memory (sizes checked against the zip directory first).

use super::atomic::AtomicFile;
use super::csv::{check_sorted, column_of};
use super::npy::{Converter, NpyReader};
use super::npy_header::{self as hdr, Dtype, Value};
use super::{Column, CsvOptions, DecodeReport, EventSink, EventSource, IoError};
use crate::events::{Events, SensorSize};
use std::io::{Cursor, Read};
use std::path::{Path, PathBuf};

/// Largest uncompressed array accepted from an `.npz` entry.
pub const MAX_ENTRY_BYTES: u64 = 16 << 30;

fn zerr(path: &Path, e: impl std::fmt::Display) -> IoError {
    IoError::format(path, format!("npz: {e}"))
}

/// Read one entry fully, with its size checked against the zip directory and the cap.
fn read_entry<R: Read + std::io::Seek>(
    path: &Path,
    zip: &mut zip::ZipArchive<R>,
    name: &str,
) -> Result<Vec<u8>, IoError> {
    let e = zip
        .by_name(name)
        .map_err(|e| zerr(path, format!("{name}: {e}")))?;
    let size = e.size();
    if size > MAX_ENTRY_BYTES {
        return Err(zerr(
            path,
            format!("{name}: {size} bytes is larger than the {MAX_ENTRY_BYTES}-byte cap"),
        ));
    }
    let mut buf = Vec::new();
    e.take(size)
        .read_to_end(&mut buf)
        .map_err(|e| zerr(path, format!("{name}: {e}")))?;
    Ok(buf)
}

/// A 1-D array entry converted to values.
fn column(path: &Path, name: &str, bytes: &[u8]) -> Result<Vec<Value>, IoError> {
    let h = hdr::parse(bytes).map_err(|m| zerr(path, format!("{name}: {m}")))?;
    let Dtype::Scalar(s) = h.dtype else {
        return Err(zerr(path, format!("{name}: expected a plain 1-D array")));
    };
    if h.shape.len() != 1 || h.fortran {
        return Err(zerr(
            path,
            format!("{name}: expected a 1-D array, found shape {:?}", h.shape),
        ));
    }
    let need = h.data_bytes().unwrap_or(u64::MAX);
    let data = &bytes[h.data_offset.min(bytes.len())..];
    if (data.len() as u64) < need {
        return Err(zerr(
            path,
            format!("{name}: truncated ({} of {need} data bytes)", data.len()),
        ));
    }
    Ok(data[..need as usize]
        .chunks_exact(s.size)
        .map(|c| s.read(c))
        .collect())
}

/// Open an `.npz` file.
pub fn open_npz(
    path: &Path,
    opts: &CsvOptions,
    size: Option<SensorSize>,
) -> Result<Box<dyn EventSource>, IoError> {
    let f = std::fs::File::open(path).map_err(|e| IoError::os(path, e))?;
    open_npz_from(path, f, opts, size)
}

/// Open an `.npz` from any seekable reader (`path` labels errors).
pub fn open_npz_from<R: Read + std::io::Seek>(
    path: &Path,
    reader: R,
    opts: &CsvOptions,
    size: Option<SensorSize>,
) -> Result<Box<dyn EventSource>, IoError> {
    let mut zip = zip::ZipArchive::new(reader).map_err(|e| zerr(path, e))?;
    let names: Vec<String> = zip.file_names().map(str::to_string).collect();
    let mut found: [Option<String>; 4] = Default::default();
    for n in &names {
        let stem = n.strip_suffix(".npy").unwrap_or(n);
        if let Some(c) = column_of(stem) {
            let i = match c {
                Column::T => 0,
                Column::X => 1,
                Column::Y => 2,
                Column::P => 3,
            };
            found[i].get_or_insert(n.clone());
        }
    }
    if found.iter().all(Option::is_some) {
        let mut cols = Vec::with_capacity(4);
        for n in found.iter().flatten() {
            let bytes = read_entry(path, &mut zip, n)?;
            cols.push(column(path, n, &bytes)?);
        }
        let len = cols[0].len();
        if cols.iter().any(|c| c.len() != len) {
            let l: Vec<usize> = cols.iter().map(Vec::len).collect();
            return Err(zerr(
                path,
                format!("arrays t, x, y, p have different lengths {l:?}"),
            ));
        }
        let mut conv = Converter::new(opts.time_unit, size);
        let mut ev = Events::with_capacity(len);
        let rows = cols[0].iter().zip(&cols[1]).zip(&cols[2]).zip(&cols[3]);
        for (r, (((&t, &x), &y), &p)) in rows.enumerate() {
            match conv.event(r as u64, t, x, y, p) {
                Ok(Some((x, y, t, p))) => ev.push(x, y, t, p),
                Ok(None) => {}
                Err(m) => return Err(zerr(path, m)),
            }
        }
        let report = DecodeReport {
            dropped_outside: conv.dropped,
            ..Default::default()
        };
        return Ok(Box::new(MemSource {
            events: ev,
            cursor: 0,
            size,
            report,
        }));
    }
    let npys: Vec<&String> = names.iter().filter(|n| n.ends_with(".npy")).collect();
    if npys.len() == 1 {
        let bytes = read_entry(path, &mut zip, npys[0])?;
        let h = hdr::parse(&bytes).map_err(|m| zerr(path, format!("{}: {m}", npys[0])))?;
        let mut c = Cursor::new(bytes);
        c.set_position(h.data_offset as u64);
        let label = PathBuf::from(format!("{}:{}", path.display(), npys[0]));
        return Ok(Box::new(NpyReader::new(
            &label,
            Box::new(c),
            &h,
            opts,
            size,
        )?));
    }
    Err(zerr(
        path,
        format!("expected arrays x, y, t, p (or one structured array), found {names:?}"),
    ))
}

/// Serves events held in memory.
pub struct MemSource {
    events: Events,
    cursor: usize,
    size: Option<SensorSize>,
    report: DecodeReport,
}

impl EventSource for MemSource {
    fn sensor_size(&self) -> Option<SensorSize> {
        self.size
    }
    fn next_batch(&mut self, max: usize) -> Result<Option<Events>, IoError> {
        let n = self.events.len();
        if self.cursor >= n {
            return Ok(None);
        }
        let end = n.min(self.cursor + max.max(1));
        let b = if self.cursor == 0 && end == n {
            std::mem::take(&mut self.events)
        } else {
            self.events.slice(self.cursor..end)
        };
        self.cursor = end;
        Ok(Some(b))
    }
    fn dropped(&self) -> u64 {
        self.report.dropped_outside
    }
    fn report(&self) -> DecodeReport {
        self.report.clone()
    }
}

/// Writes an `.npz` with arrays `x` u16, `y` u16, `t` i64 (µs), `p` u8 (like the
/// fixtures). Buffers the events in memory until `finish`.
pub struct NpzSink {
    file: AtomicFile,
    events: Events,
    last: Option<i64>,
}

impl NpzSink {
    pub fn create(path: &Path) -> Result<Self, IoError> {
        Ok(Self {
            file: AtomicFile::create(path)?,
            events: Events::new(),
            last: None,
        })
    }
}

fn npy_bytes(descr: &str, n: usize, data: impl Iterator<Item = u8>) -> Vec<u8> {
    let mut b = hdr::build(descr, &format!("({n},)"), None);
    b.extend(data);
    b
}

impl EventSink for NpzSink {
    fn write(&mut self, e: &Events) -> Result<(), IoError> {
        check_sorted(
            self.file.path(),
            e,
            &mut self.last,
            self.events.len() as u64,
        )?;
        self.events.extend_from(e);
        Ok(())
    }

    fn finish(mut self: Box<Self>) -> Result<(), IoError> {
        use std::io::Write;
        let path = self.file.path().to_path_buf();
        let e = std::mem::take(&mut self.events);
        let n = e.len();
        let f = self.file.file_mut()?;
        let mut z = zip::ZipWriter::new(f);
        let o = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Deflated)
            .large_file(n as u64 * 8 > u32::MAX as u64 / 2);
        let arrays: [(&str, Vec<u8>); 4] = [
            (
                "x.npy",
                npy_bytes("'<u2'", n, e.x.iter().flat_map(|v| v.to_le_bytes())),
            ),
            (
                "y.npy",
                npy_bytes("'<u2'", n, e.y.iter().flat_map(|v| v.to_le_bytes())),
            ),
            (
                "t.npy",
                npy_bytes("'<i8'", n, e.t.iter().flat_map(|v| v.to_le_bytes())),
            ),
            ("p.npy", npy_bytes("'|u1'", n, e.p.iter().copied())),
        ];
        for (name, bytes) in arrays {
            z.start_file(name, o).map_err(|er| zerr(&path, er))?;
            z.write_all(&bytes).map_err(|er| IoError::os(&path, er))?;
        }
        z.finish().map_err(|er| zerr(&path, er))?;
        self.file.commit()
    }
}
