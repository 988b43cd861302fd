//! NumPy `.npy` (a structured array with fields t/x/y/p, or an `(N, 4)` array in the CSV
//! column order) and `.npz` (separate 1-D arrays `x`, `y`, `t`, `p`, or one structured
//! array). Read (`.npy` streaming) and write.

use super::atomic::AtomicFile;
use super::csv::{check_sorted, column_of};
use super::npy_header::{self as hdr, Dtype, NpyHeader, Scalar, Value};
use super::prophesee::Opened;
use super::{Column, CsvOptions, DecodeReport, EventSink, EventSource, IoError, TimeUnit};
use crate::events::{Events, SensorSize};
use std::io::{Cursor, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

pub use super::npz::{open_npz, open_npz_from, NpzSink};

/// Where t, x, y, p sit in an element: (byte offset, scalar) in the order t, x, y, p.
#[derive(Debug, Clone)]
pub(crate) struct Layout {
    pub fields: [(usize, Scalar); 4],
    pub itemsize: usize,
}

/// Map a header to a layout (structured by names, or `(N, 4)` by column order).
pub(crate) fn layout(h: &NpyHeader, opts: &CsvOptions) -> Result<Layout, String> {
    if h.fortran {
        return Err(
            "Fortran-ordered arrays are not supported (save with np.ascontiguousarray)".into(),
        );
    }
    match &h.dtype {
        Dtype::Struct { fields, itemsize } => {
            if h.shape.len() != 1 {
                return Err(format!(
                    "a structured event array must be 1-D, not shape {:?}",
                    h.shape
                ));
            }
            let mut found: [Option<(usize, Scalar)>; 4] = [None; 4];
            for f in fields {
                let (Some(c), Some(s)) = (column_of(&f.name), f.scalar) else {
                    continue;
                };
                let i = col_index(c);
                found[i].get_or_insert((f.offset, s));
            }
            let names = ["t", "x", "y", "p"];
            let mut out = [(
                0,
                Scalar {
                    kind: b'u',
                    size: 1,
                    big: false,
                },
            ); 4];
            for i in 0..4 {
                out[i] = found[i].ok_or_else(|| {
                    format!("the structured array has no `{}` field (names: t/ts/timestamp, x, y, p/pol/polarity)", names[i])
                })?;
            }
            Ok(Layout {
                fields: out,
                itemsize: *itemsize,
            })
        }
        Dtype::Scalar(s) => {
            if h.shape.len() != 2 || h.shape[1] != 4 {
                return Err(format!(
                    "expected a structured array or an (N, 4) array, found shape {:?}",
                    h.shape
                ));
            }
            let order = opts
                .columns
                .unwrap_or([Column::T, Column::X, Column::Y, Column::P]);
            let mut out = [(0, *s); 4];
            for (j, c) in order.iter().enumerate() {
                out[col_index(*c)] = (j * s.size, *s);
            }
            Ok(Layout {
                fields: out,
                itemsize: 4 * s.size,
            })
        }
    }
}

fn col_index(c: Column) -> usize {
    match c {
        Column::T => 0,
        Column::X => 1,
        Column::Y => 2,
        Column::P => 3,
    }
}

/// Converts element values to an event, checking ranges; errors name the row.
#[derive(Debug, Clone)]
pub(crate) struct Converter {
    pub unit: TimeUnit,
    pub last_t: Option<i64>,
    pub size: Option<SensorSize>,
    pub dropped: u64,
}

impl Converter {
    pub fn new(unit: TimeUnit, size: Option<SensorSize>) -> Self {
        Self {
            unit,
            last_t: None,
            size,
            dropped: 0,
        }
    }

    pub fn time(&self, v: Value, row: u64) -> Result<i64, String> {
        let secs = match self.unit {
            TimeUnit::Seconds => true,
            TimeUnit::Micros => false,
            TimeUnit::Auto => matches!(v, Value::Float(_)),
        };
        let us = match v {
            Value::Int(i) if secs => i.checked_mul(1_000_000),
            Value::Int(i) => Some(i),
            Value::Float(f) => {
                let us = if secs { (f * 1e6).round() } else { f };
                (us.is_finite() && us.fract() == 0.0 && us.abs() < 9.0e18).then_some(us as i128)
            }
        };
        us.and_then(|u| i64::try_from(u).ok())
            .ok_or_else(|| format!("row {row}: time {v:?} is not a whole number of µs in range"))
    }

    /// `None` when the event is outside the sensor (counted).
    pub fn event(
        &mut self,
        row: u64,
        t: Value,
        x: Value,
        y: Value,
        p: Value,
    ) -> Result<Option<(u16, u16, i64, u8)>, String> {
        let t = self.time(t, row)?;
        let coord = |v: Value, name: &str| -> Result<u16, String> {
            let n = match v {
                Value::Int(i) => i,
                Value::Float(f) if f.fract() == 0.0 && f.abs() < 1e6 => f as i128,
                _ => -1,
            };
            u16::try_from(n).map_err(|_| {
                format!("row {row}: {name} = {v:?} is not a pixel coordinate (0..65535)")
            })
        };
        let x = coord(x, "x")?;
        let y = coord(y, "y")?;
        let p = match p {
            Value::Int(1) => 1,
            Value::Int(0 | -1) => 0,
            Value::Float(f) if f == 0.0 || f == -1.0 => 0,
            Value::Float(1.0) => 1,
            _ => return Err(format!("row {row}: polarity {p:?} is not 0/1 (or -1/1)")),
        };
        if let Some(prev) = self.last_t.filter(|&prev| t < prev) {
            return Err(format!("row {row}: time {t} µs goes back (previous row: {prev} µs); sort the array by time"));
        }
        self.last_t = Some(t);
        if let Some(s) = self.size {
            if x >= s.width || y >= s.height {
                self.dropped += 1;
                return Ok(None);
            }
        }
        Ok(Some((x, y, t, p)))
    }
}

/// Streaming `.npy` reader.
pub struct NpyReader {
    path: PathBuf,
    reader: Box<dyn Read + Send>,
    layout: Layout,
    rows: u64,
    row: u64,
    buf: Vec<u8>,
    conv: Converter,
    report: DecodeReport,
}

/// Rows read per block.
const BLOCK_ROWS: u64 = 1 << 16;

/// Open a `.npy` file (`file` holds its first bytes and the rest).
pub fn open_npy(
    path: &Path,
    file: Opened,
    opts: &CsvOptions,
    size: Option<SensorSize>,
) -> Result<Box<dyn EventSource>, IoError> {
    let h = hdr::parse(&file.probe).map_err(|m| IoError::format(path, m))?;
    let mut head = Cursor::new(file.probe);
    head.set_position(h.data_offset as u64);
    let r: Box<dyn Read + Send> = Box::new(head.chain(file.rest));
    Ok(Box::new(NpyReader::new(path, r, &h, opts, size)?))
}

impl NpyReader {
    /// `reader` is positioned at the first data byte.
    pub fn new(
        path: &Path,
        reader: Box<dyn Read + Send>,
        h: &NpyHeader,
        opts: &CsvOptions,
        size: Option<SensorSize>,
    ) -> Result<Self, IoError> {
        let layout = layout(h, opts).map_err(|m| IoError::format(path, m))?;
        let rows = if h.shape.len() == 2 {
            h.shape[0]
        } else {
            h.len().unwrap_or(0)
        };
        if h.data_bytes().is_none() {
            return Err(IoError::format(
                path,
                format!("shape {:?} overflows", h.shape),
            ));
        }
        Ok(Self {
            path: path.to_path_buf(),
            reader,
            layout,
            rows,
            row: 0,
            buf: Vec::new(),
            conv: Converter::new(opts.time_unit, size),
            report: DecodeReport::default(),
        })
    }
}

impl EventSource for NpyReader {
    fn sensor_size(&self) -> Option<SensorSize> {
        self.conv.size
    }

    fn next_batch(&mut self, max: usize) -> Result<Option<Events>, IoError> {
        // Skip blocks whose events were all dropped: batches are never empty.
        loop {
            match self.next_block(max)? {
                Some(b) if b.is_empty() => continue,
                other => return Ok(other),
            }
        }
    }

    fn dropped(&self) -> u64 {
        self.conv.dropped
    }

    fn report(&self) -> DecodeReport {
        self.report.clone()
    }
}

impl NpyReader {
    fn next_block(&mut self, max: usize) -> Result<Option<Events>, IoError> {
        let n = (self.rows - self.row)
            .min(max.max(1) as u64)
            .min(BLOCK_ROWS) as usize;
        if n == 0 {
            return Ok(None);
        }
        let item = self.layout.itemsize;
        self.buf.resize(n * item, 0);
        if let Err(e) = self.reader.read_exact(&mut self.buf) {
            return Err(match e.kind() {
                std::io::ErrorKind::UnexpectedEof => IoError::format(
                    &self.path,
                    format!(
                        "truncated: the header announces {} rows but the data ends within row {}",
                        self.rows, self.row
                    ),
                ),
                _ => IoError::os(&self.path, e),
            });
        }
        let mut out = Events::with_capacity(n);
        let f = self.layout.fields;
        for (k, el) in self.buf.chunks_exact(item).enumerate() {
            let v = |i: usize| f[i].1.read(&el[f[i].0..f[i].0 + f[i].1.size]);
            let row = self.row + k as u64;
            match self.conv.event(row, v(0), v(1), v(2), v(3)) {
                Ok(Some((x, y, t, p))) => out.push(x, y, t, p),
                Ok(None) => {}
                Err(m) => return Err(IoError::format(&self.path, m)),
            }
        }
        self.row += n as u64;
        self.report.dropped_outside = self.conv.dropped;
        Ok(Some(out))
    }
}

/// The dtype snowkey writes to `.npy`.
pub const EVENT_DESCR: &str = "[('t', '<i8'), ('x', '<u2'), ('y', '<u2'), ('p', '|u1')]";
const HEADER_BYTES: usize = 128;

/// Writes a structured `.npy` (fields t i64 µs, x u16, y u16, p u8), streaming; the shape
/// in the header is patched on `finish`.
pub struct NpySink {
    file: AtomicFile,
    count: u64,
    last: Option<i64>,
    buf: Vec<u8>,
}

impl NpySink {
    pub fn create(path: &Path) -> Result<Self, IoError> {
        let mut file = AtomicFile::create(path)?;
        file.write_all(&hdr::build(EVENT_DESCR, "(0,)", Some(HEADER_BYTES)))?;
        Ok(Self {
            file,
            count: 0,
            last: None,
            buf: Vec::new(),
        })
    }
}

impl EventSink for NpySink {
    fn write(&mut self, e: &Events) -> Result<(), IoError> {
        check_sorted(self.file.path(), e, &mut self.last, self.count)?;
        self.count += e.len() as u64;
        self.buf.clear();
        self.buf.reserve(e.len() * 13);
        for i in 0..e.len() {
            self.buf.extend_from_slice(&e.t[i].to_le_bytes());
            self.buf.extend_from_slice(&e.x[i].to_le_bytes());
            self.buf.extend_from_slice(&e.y[i].to_le_bytes());
            self.buf.push(e.p[i]);
        }
        self.file.write_all(&self.buf)
    }

    fn finish(mut self: Box<Self>) -> Result<(), IoError> {
        let header = hdr::build(
            EVENT_DESCR,
            &format!("({},)", self.count),
            Some(HEADER_BYTES),
        );
        let path = self.file.path().to_path_buf();
        let f = self.file.file_mut()?;
        f.seek(SeekFrom::Start(0))
            .map_err(|e| IoError::os(&path, e))?;
        f.write_all(&header).map_err(|e| IoError::os(&path, e))?;
        f.seek(SeekFrom::End(0))
            .map_err(|e| IoError::os(&path, e))?;
        self.file.commit()
    }
}
