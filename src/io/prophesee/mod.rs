//! Prophesee files: RAW (EVT 3.0, EVT 2.0) and DAT readers, and RAW/DAT writers.
//! The rules are in `docs/formats.md`.

pub mod dat;
pub mod evt2;
pub mod evt3;
pub mod evt3_write;
pub mod header;
pub mod par;
pub mod raw;
mod sinks;
mod spare;
pub mod synth;

pub use dat::DatDecoder;
pub use evt2::{encode_evt2, Evt2Decoder, Evt2Encoder};
pub use evt3::Evt3Decoder;
pub use evt3_write::{encode_evt3, EncodeError, Evt3Encoder, Evt3Writer, WriteError};
pub use header::{GeometrySource, RawEncoding, RawHeader};
pub use par::{ParallelReader, ResyncDecoder, PAR_BLOCK_BYTES};
pub use raw::BlockReader;
pub use sinks::{DatSink, RawSink};

use crate::events::SensorSize;
use crate::io::{EventSource, IoError};
use std::io::{Cursor, Read};
use std::path::Path;

/// The first bytes of a file (`probe`, at least the header) and a reader for the rest.
pub struct Opened {
    pub probe: Vec<u8>,
    pub rest: Box<dyn Read + Send>,
}

fn header_of(path: &Path, probe: &[u8]) -> Result<RawHeader, IoError> {
    RawHeader::parse(probe).ok_or_else(|| {
        IoError::format(
            path,
            format!(
                "the `%` header does not end within the first {} bytes (not a Prophesee \
                 RAW/DAT file, or a damaged header)",
                header::MAX_HEADER_BYTES
            ),
        )
    })
}

/// Geometry from the override or the header, with a note on where it came from.
fn geometry(
    path: &Path,
    h: &RawHeader,
    size: Option<SensorSize>,
    notes: &mut Vec<String>,
) -> Result<SensorSize, IoError> {
    let declared = h.geometry();
    match (size, declared) {
        (Some(s), Some((d, src))) if s != d => {
            notes.push(format!(
                "{}: using the given geometry {s} instead of {d} from the {src}",
                path.display()
            ));
            Ok(s)
        }
        (Some(s), _) => Ok(s),
        (None, Some((d, src))) => {
            if matches!(src, GeometrySource::PluginName | GeometrySource::SystemId) {
                notes.push(format!(
                    "{}: geometry {d} inferred from the {src}",
                    path.display()
                ));
            }
            Ok(d)
        }
        (None, None) => Err(IoError::format(
            path,
            "the header declares no sensor geometry (no `% format ...;width=;height=`, \
             `% geometry WxH`, known `% plugin_name` or `% system_ID`): pass --width and \
             --height",
        )),
    }
}

/// Open a RAW file. `encoding` overrides the header's (`--format`).
pub fn open_raw(
    path: &Path,
    file: Opened,
    encoding: Option<RawEncoding>,
    size: Option<SensorSize>,
) -> Result<Box<dyn EventSource>, IoError> {
    let h = header_of(path, &file.probe)?;
    let enc = match encoding.or_else(|| h.encoding()) {
        Some(e) => e,
        None if h.is_empty() => {
            return Err(IoError::format(
                path,
                "no RAW header (`% evt 3.0` / `% evt 2.0`): pass --format evt3 or evt2, and \
                 --width/--height",
            ))
        }
        None => {
            return Err(IoError::format(
                path,
                "the RAW header names no encoding (no `% evt` or `% format` line): pass \
                 --format evt3 or --format evt2",
            ))
        }
    };
    let mut notes = Vec::new();
    let size = geometry(path, &h, size, &mut notes)?;
    let off = h.data_offset;
    let mut head = Cursor::new(file.probe);
    head.set_position(off as u64);
    let reader: Box<dyn Read + Send> = Box::new(head.chain(file.rest));
    let src: Box<dyn EventSource> = match enc {
        RawEncoding::Evt3 => {
            let d = Evt3Decoder::new(size);
            let mut r = ParallelReader::new(path, reader, d, size, off as u64);
            r.notes_mut().append(&mut notes);
            Box::new(r)
        }
        RawEncoding::Evt2 => {
            let d = Evt2Decoder::new(size);
            let mut r = ParallelReader::new(path, reader, d, size, off as u64);
            r.notes_mut().append(&mut notes);
            Box::new(r)
        }
    };
    Ok(src)
}

/// Open a DAT file.
pub fn open_dat(
    path: &Path,
    file: Opened,
    size: Option<SensorSize>,
) -> Result<Box<dyn EventSource>, IoError> {
    let h = header_of(path, &file.probe)?;
    let off = h.data_offset;
    let (ty, sz) = match file.probe.get(off..off + 2) {
        Some(b) => (b[0], b[1]),
        None => {
            return Err(IoError::Corrupt {
                path: path.to_path_buf(),
                offset: off as u64,
                message: "DAT file ends before the event type/size bytes".into(),
            })
        }
    };
    if sz != 8 || !(ty == 0x0C || ty == 0x00) {
        return Err(IoError::Unsupported {
            path: path.to_path_buf(),
            message: format!(
                "DAT event type 0x{ty:02X} of size {sz}: only CD events (type 0x0C or 0x00, \
                 8 bytes) are supported"
            ),
        });
    }
    let mut notes = Vec::new();
    let size = geometry(path, &h, size, &mut notes)?;
    let mut head = Cursor::new(file.probe);
    head.set_position(off as u64 + 2);
    let reader: Box<dyn Read + Send> = Box::new(head.chain(file.rest));
    let mut r = BlockReader::new(path, reader, DatDecoder::new(size), size, off as u64 + 2);
    r.notes_mut().append(&mut notes);
    Ok(Box::new(r))
}
