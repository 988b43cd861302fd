//! Format dispatch: [`Format`], [`OpenOptions`], [`open_events`], [`read_all`],
//! [`create_sink`]. Formats are detected from content (see [`crate::io::detect`]).

use super::prophesee::{self, Opened, RawEncoding};
use super::{csv, detect, npy, EventSink, EventSource, IoError};
use crate::events::{Events, SensorSize};
use std::io::Read;
use std::path::Path;

/// Event file formats snowkey knows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Format {
    /// Prophesee RAW, EVT 3.0.
    Evt3,
    /// Prophesee RAW, EVT 2.0.
    Evt2,
    /// Prophesee DAT (CD events).
    Dat,
    /// Text, one event per line (`t,x,y,p` by default).
    Csv,
    /// NumPy `.npy`: a structured array or an `(N, 4)` array.
    Npy,
    /// NumPy `.npz`: separate arrays `x`, `y`, `t`, `p` (or one structured array).
    Npz,
    /// DSEC `events.h5` (`/events/{x,y,t,p}`, `/ms_to_idx`, `/t_offset`).
    DsecH5,
    /// EVSnow per-sample events (`x, y, t, p` at the file root).
    EvsnowH5,
    /// Metavision HDF5 (`/CD/events`, ECF codec): detected, not decoded.
    MetavisionH5,
}

impl Format {
    /// All formats, in the order the CLI lists them.
    pub const ALL: [Format; 9] = [
        Format::Evt3,
        Format::Evt2,
        Format::Dat,
        Format::Csv,
        Format::Npy,
        Format::Npz,
        Format::DsecH5,
        Format::EvsnowH5,
        Format::MetavisionH5,
    ];

    /// The name used by `--format` / `--to`.
    pub fn name(self) -> &'static str {
        match self {
            Format::Evt3 => "evt3",
            Format::Evt2 => "evt2",
            Format::Dat => "dat",
            Format::Csv => "csv",
            Format::Npy => "npy",
            Format::Npz => "npz",
            Format::DsecH5 => "dsec-h5",
            Format::EvsnowH5 => "evsnow-h5",
            Format::MetavisionH5 => "metavision-h5",
        }
    }

    /// A human description.
    pub fn describe(self) -> &'static str {
        match self {
            Format::Evt3 => "Prophesee RAW EVT 3.0",
            Format::Evt2 => "Prophesee RAW EVT 2.0",
            Format::Dat => "Prophesee DAT",
            Format::Csv => "CSV/text",
            Format::Npy => "NumPy .npy",
            Format::Npz => "NumPy .npz",
            Format::DsecH5 => "DSEC events HDF5",
            Format::EvsnowH5 => "EVSnow per-sample events HDF5",
            Format::MetavisionH5 => "Metavision HDF5 (ECF)",
        }
    }

    /// The output format implied by a file extension (`.raw` means EVT 3.0, `.h5` DSEC).
    pub fn from_extension(path: &Path) -> Option<Format> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        Some(match ext.as_str() {
            "raw" => Format::Evt3,
            "dat" => Format::Dat,
            "csv" | "txt" => Format::Csv,
            "npy" => Format::Npy,
            "npz" => Format::Npz,
            "h5" | "hdf5" => Format::DsecH5,
            _ => return None,
        })
    }
}

impl std::fmt::Display for Format {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Format {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let l = s.to_ascii_lowercase();
        Ok(match l.as_str() {
            "evt3" | "evt3.0" | "raw" => Format::Evt3,
            "evt2" | "evt2.0" => Format::Evt2,
            "dat" => Format::Dat,
            "csv" | "txt" => Format::Csv,
            "npy" => Format::Npy,
            "npz" => Format::Npz,
            "dsec-h5" | "dsec" | "h5" => Format::DsecH5,
            "evsnow-h5" | "evsnow" => Format::EvsnowH5,
            "metavision-h5" | "hdf5-ecf" => Format::MetavisionH5,
            _ => {
                let names: Vec<&str> = Format::ALL.iter().map(|f| f.name()).collect();
                return Err(format!(
                    "unknown format `{s}` (one of: {})",
                    names.join(", ")
                ));
            }
        })
    }
}

/// Counted repairs and facts a reader reports (the CLI prints them as warnings).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct DecodeReport {
    /// Events dropped because x >= width or y >= height.
    pub dropped_outside: u64,
    /// Records dropped because they are not valid events (e.g. DAT polarity > 1).
    pub dropped_invalid: u64,
    /// Words (EVT 3.0) or events (EVT 2.0) before the first TIME_HIGH, skipped.
    pub skipped_before_time: u64,
    /// Bytes of an incomplete last word, ignored.
    pub truncated_bytes: u64,
    /// External trigger words, skipped (not CD events).
    pub triggers: u64,
    /// Times an event's time went back (kept as decoded, following openeb, unless
    /// [`OpenOptions::clamp_backwards`] is set).
    pub backwards: u64,
    /// Events whose time was raised to the previous event's time
    /// ([`OpenOptions::clamp_backwards`]).
    pub clamped: u64,
    /// Human-readable notes (geometry inferred, extension mismatch, ...).
    pub notes: Vec<String>,
}

/// Column of a CSV file or of an `(N, 4)` NumPy array.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Column {
    T,
    X,
    Y,
    P,
}

/// Whether a CSV file has a header line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CsvHeader {
    /// A first line that does not start with a number is a header.
    #[default]
    Auto,
    Yes,
    No,
}

/// Unit of the time column.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TimeUnit {
    /// Integers are µs; decimals (`1.5`, `2e-3`) and float arrays are seconds.
    #[default]
    Auto,
    Micros,
    Seconds,
}

/// Options of the CSV/text reader (the column order also applies to `(N, 4)` `.npy`).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct CsvOptions {
    /// Column order; `None`: from the header names, else `t,x,y,p`.
    pub columns: Option<[Column; 4]>,
    pub header: CsvHeader,
    pub time_unit: TimeUnit,
}

impl CsvOptions {
    /// Parse a column order such as `t,x,y,p` or `x,y,p,t`.
    pub fn parse_columns(s: &str) -> Result<[Column; 4], String> {
        let cols: Vec<Column> = s
            .split(',')
            .map(|c| match c.trim().to_ascii_lowercase().as_str() {
                "t" => Ok(Column::T),
                "x" => Ok(Column::X),
                "y" => Ok(Column::Y),
                "p" => Ok(Column::P),
                o => Err(format!("unknown column `{o}` in `{s}` (use t, x, y, p)")),
            })
            .collect::<Result<_, _>>()?;
        let arr: [Column; 4] = cols
            .try_into()
            .map_err(|_| format!("column order `{s}` must name 4 columns, e.g. t,x,y,p"))?;
        for c in [Column::T, Column::X, Column::Y, Column::P] {
            if !arr.contains(&c) {
                return Err(format!(
                    "column order `{s}` lacks {c:?} (use each of t, x, y, p)"
                ));
            }
        }
        Ok(arr)
    }
}

/// How to open an event file.
#[derive(Debug, Clone, Default)]
pub struct OpenOptions {
    /// Force a format instead of detecting it from content.
    pub format: Option<Format>,
    /// Sensor size override (`--width/--height`); events outside are dropped and counted.
    pub size: Option<SensorSize>,
    pub csv: CsvOptions,
    /// Repair for RAW/DAT streams whose times go back (openeb keeps them): raise such an
    /// event's time to the previous event's, counted in [`DecodeReport::clamped`]. CSV and
    /// NumPy inputs going back are always an error.
    pub clamp_backwards: bool,
}

/// Bytes read at the start of a file for detection (the RAW header cap plus a little).
const PROBE_BYTES: usize = prophesee::header::MAX_HEADER_BYTES + 64;

fn probe(path: &Path) -> Result<Opened, IoError> {
    let file = std::fs::File::open(path).map_err(|e| IoError::os(path, e))?;
    if file.metadata().map(|m| m.is_dir()).unwrap_or(false) {
        return Err(IoError::format(path, "is a directory, not an event file"));
    }
    let mut probe = Vec::new();
    let mut file = file;
    (&mut file)
        .take(PROBE_BYTES as u64)
        .read_to_end(&mut probe)
        .map_err(|e| IoError::os(path, e))?;
    Ok(Opened {
        probe,
        rest: Box::new(file),
    })
}

/// Open an event file for streaming; the format comes from `opts.format` or the content.
pub fn open_events(path: &Path, opts: &OpenOptions) -> Result<Box<dyn EventSource>, IoError> {
    let opened = probe(path)?;
    let (format, notes) = match opts.format {
        Some(f) => (f, Vec::new()),
        None => {
            let d = detect::detect(path, &opened.probe)?;
            (d.format, d.notes)
        }
    };
    let mut src = open_as(path, opened, format, opts)?;
    if opts.clamp_backwards {
        src = Box::new(ClampBackwards {
            inner: src,
            last: None,
            clamped: 0,
        });
    }
    Ok(if notes.is_empty() {
        src
    } else {
        Box::new(WithNotes { inner: src, notes })
    })
}

fn open_as(
    path: &Path,
    opened: Opened,
    format: Format,
    opts: &OpenOptions,
) -> Result<Box<dyn EventSource>, IoError> {
    match format {
        Format::Evt3 => prophesee::open_raw(path, opened, Some(RawEncoding::Evt3), opts.size),
        Format::Evt2 => prophesee::open_raw(path, opened, Some(RawEncoding::Evt2), opts.size),
        Format::Dat => prophesee::open_dat(path, opened, opts.size),
        Format::Csv => csv::open_csv(path, opened, &opts.csv, opts.size),
        Format::Npy => npy::open_npy(path, opened, &opts.csv, opts.size),
        Format::Npz => npy::open_npz(path, &opts.csv, opts.size),
        Format::DsecH5 => {
            drop(opened);
            let src = super::dsec::DsecEventFile::open(path)?.into_source();
            Ok(clip(Box::new(src), opts.size))
        }
        Format::EvsnowH5 => {
            drop(opened);
            let src = super::evsnow_h5::EvsnowH5Reader::open(path)?;
            Ok(clip(Box::new(src), opts.size))
        }
        Format::MetavisionH5 => Err(detect::metavision_error(path)),
    }
}

/// Open events held in memory (`path` only labels messages). Formats are sniffed from
/// the bytes; HDF5 needs a file and is refused. Used by the fuzz targets.
pub fn open_bytes(
    path: &Path,
    bytes: Vec<u8>,
    opts: &OpenOptions,
) -> Result<Box<dyn EventSource>, IoError> {
    let format = match opts.format {
        Some(f) => f,
        None => match detect::sniff(&bytes).map_err(|m| IoError::format(path, m))? {
            detect::Sniffed::Format(f) => f,
            detect::Sniffed::Hdf5 => {
                return Err(IoError::Unsupported {
                    path: path.to_path_buf(),
                    message: "HDF5 can only be read from a file".into(),
                })
            }
        },
    };
    if format == Format::Npz {
        return npy::open_npz_from(path, std::io::Cursor::new(bytes), &opts.csv, opts.size);
    }
    if matches!(
        format,
        Format::DsecH5 | Format::EvsnowH5 | Format::MetavisionH5
    ) {
        return Err(IoError::Unsupported {
            path: path.to_path_buf(),
            message: "HDF5 can only be read from a file".into(),
        });
    }
    let opened = Opened {
        probe: bytes,
        rest: Box::new(std::io::empty()),
    };
    open_as(path, opened, format, opts)
}

/// Read a whole event file into memory. Returns the events and the sensor size the file
/// declares (or that `opts.size` sets).
pub fn read_all(path: &Path, opts: &OpenOptions) -> Result<(Events, Option<SensorSize>), IoError> {
    let mut src = open_events(path, opts)?;
    let mut all = Events::new();
    while let Some(b) = src.next_batch(1 << 22)? {
        if all.is_empty() {
            all = b;
        } else {
            all.extend_from(&b);
        }
    }
    Ok((all, src.sensor_size()))
}

/// Create a streaming writer at `path`; the format is `to` or comes from the extension
/// (`.raw` EVT 3.0, `.dat`, `.csv`/`.txt`, `.npy`, `.npz`, `.h5` DSEC). Output goes to a
/// temporary file in the same folder and is renamed into place by `finish`.
pub fn create_sink(
    path: &Path,
    to: Option<Format>,
    size: SensorSize,
) -> Result<Box<dyn EventSink>, IoError> {
    create_sink_with(path, to, size, None)
}

/// [`create_sink`] with the compression of an HDF5 output (`None`: the format's default,
/// [`Compression::DEFAULT`] for the DSEC layout, gzip for EVSnow files); a compression for
/// any other format is an error naming the file.
pub fn create_sink_with(
    path: &Path,
    to: Option<Format>,
    size: SensorSize,
    compression: Option<super::Compression>,
) -> Result<Box<dyn EventSink>, IoError> {
    let format = match to.or_else(|| Format::from_extension(path)) {
        Some(f) => f,
        None => {
            return Err(IoError::format(
                path,
                "cannot tell the output format from the extension (use .raw, .dat, .csv, \
                 .npy, .npz, .h5, or pass --to)",
            ))
        }
    };
    if let (Some(c), false) = (
        compression,
        matches!(format, Format::DsecH5 | Format::EvsnowH5),
    ) {
        return Err(IoError::format(
            path,
            format!(
                "--compression {c} applies to HDF5 outputs (DSEC or EVSnow .h5), not to {}",
                format.describe()
            ),
        ));
    }
    Ok(match format {
        Format::Evt3 => Box::new(prophesee::RawSink::create(path, size, true)?),
        Format::Evt2 => Box::new(prophesee::RawSink::create(path, size, false)?),
        Format::Dat => Box::new(prophesee::DatSink::create(path, size)?),
        Format::Csv => Box::new(csv::CsvSink::create(path)?),
        Format::Npy => Box::new(npy::NpySink::create(path)?),
        Format::Npz => Box::new(npy::NpzSink::create(path)?),
        Format::DsecH5 => Box::new(super::dsec::DsecWriter::create(
            path,
            super::dsec::DsecWriteOptions {
                compression: compression.unwrap_or_default(),
                ..Default::default()
            },
        )?),
        Format::EvsnowH5 => Box::new(super::evsnow_h5::EvsnowH5Writer::create_with(
            path,
            false,
            compression.unwrap_or(super::evsnow_h5::EVSNOW_COMPRESSION),
        )?),
        Format::MetavisionH5 => {
            return Err(IoError::Unsupported {
                path: path.to_path_buf(),
                message: "writing Metavision HDF5 (ECF) is not supported; write RAW (.raw) \
                          instead"
                    .into(),
            })
        }
    })
}

/// Adds detection notes to a source's report.
struct WithNotes {
    inner: Box<dyn EventSource>,
    notes: Vec<String>,
}

impl EventSource for WithNotes {
    fn sensor_size(&self) -> Option<SensorSize> {
        self.inner.sensor_size()
    }
    fn next_batch(&mut self, max: usize) -> Result<Option<Events>, IoError> {
        self.inner.next_batch(max)
    }
    fn next_batch_into(&mut self, max: usize, out: &mut Events) -> Result<bool, IoError> {
        self.inner.next_batch_into(max, out)
    }
    fn summarize_rest(&mut self) -> Result<crate::events::EventSummary, IoError> {
        self.inner.summarize_rest()
    }
    fn dropped(&self) -> u64 {
        self.inner.dropped()
    }
    fn report(&self) -> DecodeReport {
        let mut r = self.inner.report();
        let mut notes = self.notes.clone();
        notes.append(&mut r.notes);
        r.notes = notes;
        r
    }
}

/// With a size override, drop (and count) events outside it; HDF5 files declare no size.
fn clip(src: Box<dyn EventSource>, size: Option<SensorSize>) -> Box<dyn EventSource> {
    match size {
        None => src,
        Some(size) => Box::new(Clip {
            inner: src,
            size,
            dropped: 0,
        }),
    }
}

struct Clip {
    inner: Box<dyn EventSource>,
    size: SensorSize,
    dropped: u64,
}

impl EventSource for Clip {
    fn sensor_size(&self) -> Option<SensorSize> {
        Some(self.size)
    }
    fn next_batch(&mut self, max: usize) -> Result<Option<Events>, IoError> {
        loop {
            let Some(mut b) = self.inner.next_batch(max)? else {
                return Ok(None);
            };
            let before = b.len();
            let (w, h) = (self.size.width, self.size.height);
            let (xs, ys) = (b.x.clone(), b.y.clone());
            b.retain_by_index(|i| xs[i] < w && ys[i] < h);
            self.dropped += (before - b.len()) as u64;
            if !b.is_empty() {
                return Ok(Some(b));
            }
        }
    }
    fn dropped(&self) -> u64 {
        self.inner.dropped() + self.dropped
    }
    fn report(&self) -> DecodeReport {
        let mut r = self.inner.report();
        r.dropped_outside += self.dropped;
        r
    }
}

/// Raises times that go back to the previous event's time, counting them.
struct ClampBackwards {
    inner: Box<dyn EventSource>,
    last: Option<i64>,
    clamped: u64,
}

impl EventSource for ClampBackwards {
    fn sensor_size(&self) -> Option<SensorSize> {
        self.inner.sensor_size()
    }
    fn next_batch(&mut self, max: usize) -> Result<Option<Events>, IoError> {
        let Some(mut b) = self.inner.next_batch(max)? else {
            return Ok(None);
        };
        let mut last = self.last.unwrap_or(i64::MIN);
        for t in &mut b.t {
            if *t < last {
                *t = last;
                self.clamped += 1;
            }
            last = *t;
        }
        self.last = b.t.last().copied().or(self.last);
        Ok(Some(b))
    }
    fn dropped(&self) -> u64 {
        self.inner.dropped()
    }
    fn report(&self) -> DecodeReport {
        let mut r = self.inner.report();
        r.clamped += self.clamped;
        r
    }
}
