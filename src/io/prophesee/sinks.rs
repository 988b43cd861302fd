//! File sinks for EVT 3.0 / EVT 2.0 RAW and DAT (temporary file, renamed on finish).

use super::dat::{dat_header, encode_dat};
use super::evt2::Evt2Encoder;
use super::evt3_write::{check_event, check_geometry, raw_header, Evt3Encoder};
use crate::events::{Events, SensorSize};
use crate::io::atomic::AtomicFile;
use crate::io::{EventSink, IoError};
use std::path::Path;

enum Enc {
    Evt3(Evt3Encoder),
    Evt2 {
        enc: Evt2Encoder,
        size: SensorSize,
        count: u64,
        last: Option<i64>,
    },
}

/// Writes a RAW file (EVT 3.0 or EVT 2.0).
pub struct RawSink {
    file: AtomicFile,
    enc: Enc,
    buf: Vec<u8>,
}

fn enc_err(path: &Path, e: impl std::fmt::Display) -> IoError {
    IoError::format(path, e.to_string())
}

fn check_all(
    path: &Path,
    events: &Events,
    size: SensorSize,
    count: u64,
    last: &mut Option<i64>,
    max_t: i64,
) -> Result<(), IoError> {
    for i in 0..events.len() {
        let (x, y, t, p) = (events.x[i], events.y[i], events.t[i], events.p[i]);
        check_event(count + i as u64, x, y, t, p, *last, size).map_err(|e| enc_err(path, e))?;
        if t > max_t {
            return Err(IoError::format(
                path,
                format!(
                    "event {}: time {t} µs does not fit this format (at most {max_t} µs; use \
                     `--time-shift first`)",
                    count + i as u64
                ),
            ));
        }
        *last = Some(t);
    }
    Ok(())
}

impl RawSink {
    /// EVT 3.0 (`evt3 == true`) or EVT 2.0 RAW at `path`.
    pub fn create(path: &Path, size: SensorSize, evt3: bool) -> Result<Self, IoError> {
        check_geometry(size).map_err(|e| enc_err(path, e))?;
        let enc = if evt3 {
            Enc::Evt3(Evt3Encoder::new(size).map_err(|e| enc_err(path, e))?)
        } else {
            Enc::Evt2 {
                enc: Evt2Encoder::new(),
                size,
                count: 0,
                last: None,
            }
        };
        let mut file = AtomicFile::create(path)?;
        file.write_all(raw_header(if evt3 { "3.0" } else { "2.0" }, size).as_bytes())?;
        Ok(Self {
            file,
            enc,
            buf: Vec::new(),
        })
    }
}

impl EventSink for RawSink {
    fn write(&mut self, events: &Events) -> Result<(), IoError> {
        self.buf.clear();
        match &mut self.enc {
            Enc::Evt3(e) => e
                .encode(events, &mut self.buf)
                .map_err(|e| enc_err(self.file.path(), e))?,
            Enc::Evt2 {
                enc,
                size,
                count,
                last,
            } => {
                check_all(self.file.path(), events, *size, *count, last, i64::MAX)?;
                enc.encode(events, &mut self.buf);
                *count += events.len() as u64;
            }
        }
        self.file.write_all(&self.buf)
    }

    fn finish(self: Box<Self>) -> Result<(), IoError> {
        self.file.commit()
    }
}

/// Writes a DAT file (times must fit 32 bits).
pub struct DatSink {
    file: AtomicFile,
    size: SensorSize,
    count: u64,
    last: Option<i64>,
    buf: Vec<u8>,
}

impl DatSink {
    pub fn create(path: &Path, size: SensorSize) -> Result<Self, IoError> {
        if size.width == 0 || size.height == 0 || size.width > 16384 || size.height > 16384 {
            return Err(IoError::format(
                path,
                format!("sensor {size} does not fit DAT"),
            ));
        }
        let mut file = AtomicFile::create(path)?;
        file.write_all(&dat_header(size))?;
        Ok(Self {
            file,
            size,
            count: 0,
            last: None,
            buf: Vec::new(),
        })
    }
}

impl EventSink for DatSink {
    fn write(&mut self, events: &Events) -> Result<(), IoError> {
        let max = u32::MAX as i64;
        check_all(
            self.file.path(),
            events,
            self.size,
            self.count,
            &mut self.last,
            max,
        )?;
        self.count += events.len() as u64;
        self.buf.clear();
        encode_dat(events, &mut self.buf);
        self.file.write_all(&self.buf)
    }

    fn finish(self: Box<Self>) -> Result<(), IoError> {
        self.file.commit()
    }
}
