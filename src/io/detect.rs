//! Format detection from content: RAW/DAT `%` header, HDF5 signature (then the layout
//! inside: DSEC, EVSnow, Metavision), NumPy magic, zip (npz), else CSV/text.

use super::prophesee::{RawEncoding, RawHeader};
use super::{Format, IoError};
use std::path::Path;

/// HDF5 superblock signature (at offset 0, 512, 1024, ... with a user block).
pub const HDF5_MAGIC: &[u8; 8] = b"\x89HDF\r\n\x1a\n";
pub const NPY_MAGIC: &[u8; 6] = b"\x93NUMPY";
pub const ZIP_MAGIC: &[u8; 4] = b"PK\x03\x04";

/// A detected format and notes for the user (e.g. the extension disagrees).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Detected {
    pub format: Format,
    pub notes: Vec<String>,
}

/// What the first bytes say, without opening HDF5 files (`None` for HDF5 is resolved by
/// [`detect`]). Pure function of the bytes: fuzzed.
pub fn sniff(probe: &[u8]) -> Result<Sniffed, String> {
    if is_hdf5(probe) {
        return Ok(Sniffed::Hdf5);
    }
    if probe.starts_with(NPY_MAGIC) {
        return Ok(Sniffed::Format(Format::Npy));
    }
    if probe.starts_with(ZIP_MAGIC) || probe.starts_with(b"PK\x05\x06") {
        return Ok(Sniffed::Format(Format::Npz));
    }
    if probe.starts_with(b"% ") || probe.starts_with(b"%\n") {
        let h = RawHeader::parse(probe).ok_or_else(|| {
            "starts like a Prophesee header (`% `) but the header does not end".to_string()
        })?;
        return match h.encoding() {
            Some(RawEncoding::Evt3) => Ok(Sniffed::Format(Format::Evt3)),
            Some(RawEncoding::Evt2) => Ok(Sniffed::Format(Format::Evt2)),
            None if looks_like_dat(probe, &h) => Ok(Sniffed::Format(Format::Dat)),
            None => Err(
                "a Prophesee `%` header without `% evt` or `% format` line and \
                         not a DAT file: pass --format evt3 or --format evt2"
                    .into(),
            ),
        };
    }
    if looks_like_text(probe) {
        return Ok(Sniffed::Format(Format::Csv));
    }
    Err(
        "not a known event file (no RAW/DAT `%` header, HDF5, NumPy or zip signature, \
         and not text); a RAW file without header needs --format evt3|evt2 and \
         --width/--height"
            .into(),
    )
}

/// Result of [`sniff`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sniffed {
    Format(Format),
    Hdf5,
}

fn is_hdf5(probe: &[u8]) -> bool {
    [0usize, 512, 1024, 2048, 4096]
        .iter()
        .any(|&o| probe.get(o..o + 8) == Some(&HDF5_MAGIC[..]))
}

/// DAT: after the header, an event type byte (0x0C CD or 0x00) and size byte 8.
fn looks_like_dat(probe: &[u8], h: &RawHeader) -> bool {
    let o = h.data_offset;
    matches!(probe.get(o..o + 2), Some([0x0C | 0x00, 8]))
        || h.fields.iter().any(|(k, v)| {
            k.eq_ignore_ascii_case("data") && v.to_ascii_lowercase().contains("file containing")
        })
}

fn looks_like_text(probe: &[u8]) -> bool {
    let head = &probe[..probe.len().min(4096)];
    if head.is_empty() {
        return false;
    }
    // A cut in the middle of a multi-byte character at the end is fine.
    let s = match std::str::from_utf8(head) {
        Ok(s) => s,
        Err(e) if e.valid_up_to() + 4 >= head.len() => {
            std::str::from_utf8(&head[..e.valid_up_to()]).unwrap_or("")
        }
        Err(_) => return false,
    };
    !s.is_empty()
        && s.chars()
            .all(|c| !c.is_control() || c.is_ascii_whitespace())
        && s.chars().any(|c| c.is_ascii_digit())
}

/// Detect the format of `path` from its first bytes; HDF5 files are opened to tell the
/// layouts apart. Adds a note when the extension says something else.
pub fn detect(path: &Path, probe: &[u8]) -> Result<Detected, IoError> {
    let format = match sniff(probe).map_err(|m| IoError::format(path, m))? {
        Sniffed::Format(f) => f,
        Sniffed::Hdf5 => hdf5_layout(path)?,
    };
    let mut notes = Vec::new();
    if let Some(ext) = path.extension().and_then(|e| e.to_str()) {
        let ext_l = ext.to_ascii_lowercase();
        let expected: &[Format] = match ext_l.as_str() {
            "raw" => &[Format::Evt3, Format::Evt2],
            "dat" => &[Format::Dat],
            "csv" | "txt" => &[Format::Csv],
            "npy" => &[Format::Npy],
            "npz" => &[Format::Npz],
            "h5" | "hdf5" => &[Format::DsecH5, Format::EvsnowH5, Format::MetavisionH5],
            _ => &[],
        };
        if !expected.is_empty() && !expected.contains(&format) {
            notes.push(format!(
                "{}: the extension `.{ext}` does not match the content, which is {}; reading \
                 it as {} (pass --format to override)",
                path.display(),
                format.describe(),
                format.name()
            ));
        }
    }
    Ok(Detected { format, notes })
}

/// Tell DSEC (`/events/x`), EVSnow (root `x`) and Metavision (`/CD/events`) apart.
pub fn hdf5_layout(path: &Path) -> Result<Format, IoError> {
    use super::dsec::h5util;
    let f = h5util::open_file(path, 1 << 20)?;
    let has = |name: &str| h5util::link_exists(&f, name);
    if has("CD/events") {
        return Ok(Format::MetavisionH5);
    }
    if has("events/x") && has("events/t") {
        return Ok(Format::DsecH5);
    }
    if ["x", "y", "t", "p"].iter().all(|n| has(n)) {
        return Ok(Format::EvsnowH5);
    }
    Err(IoError::Hdf5 {
        path: path.to_path_buf(),
        object: "/".into(),
        message: "an HDF5 file without a known event layout (expected /events/{x,y,t,p} as \
                  in DSEC, root x, y, t, p as in EVSnow, or /CD/events as in Metavision)"
            .into(),
    })
}

/// The error for Metavision HDF5 files (ECF codec).
pub fn metavision_error(path: &Path) -> IoError {
    IoError::Unsupported {
        path: path.to_path_buf(),
        message: "a Metavision HDF5 event file: `/CD/events` holds {x u16, y u16, p i16, \
                  t i64} records compressed with Prophesee's ECF codec (Event Compression \
                  Format, HDF5 filter 0x8ECF), a C++ codec without a written spec that \
                  snowkey does not decode. Convert it with the Metavision SDK first, e.g. \
                  `metavision_file_to_dat -i FILE.hdf5` (DAT) or `metavision_file_to_csv -i \
                  FILE.hdf5` (CSV) or the `metavision_raw_evt_encoder` sample (RAW EVT 2.0), \
                  then run snowkey on the result"
            .into(),
    }
}

/// Kind of HDF5 event file, from its objects.
pub fn hdf5_kind(path: &Path) -> Result<&'static str, IoError> {
    let f = super::dsec::h5util::open_file(path, 1 << 20)?;
    if super::dsec::h5util::link_exists(&f, "events/t") {
        Ok("dsec")
    } else if f.link_exists("t") && f.link_exists("x") {
        Ok("evsnow")
    } else if super::dsec::h5util::link_exists(&f, "CD/events") {
        Err(IoError::Unsupported {
            path: path.to_path_buf(),
            message: "Metavision HDF5 (`CD/events`, ECF filter 0x8ECF) is not supported: \
                      convert the recording to RAW (EVT 2.0/3.0) and read that"
                .into(),
        })
    } else {
        Err(IoError::format(
            path,
            "HDF5 file with neither `events/{x,y,t,p}` (DSEC) nor root `x, y, t, p` (EVSnow)",
        ))
    }
}

/// Whether the file starts with the HDF5 signature (at 0, 512, 1024 or 2048).
pub fn is_hdf5_file(path: &Path) -> Result<bool, IoError> {
    use std::io::{Read, Seek, SeekFrom};
    const SIG: [u8; 8] = [0x89, b'H', b'D', b'F', b'\r', b'\n', 0x1a, b'\n'];
    let mut f = std::fs::File::open(path).map_err(|e| IoError::os(path, e))?;
    for off in [0u64, 512, 1024, 2048] {
        let mut b = [0u8; 8];
        f.seek(SeekFrom::Start(off))
            .map_err(|e| IoError::os(path, e))?;
        if f.read_exact(&mut b).is_ok() && b == SIG {
            return Ok(true);
        }
    }
    Ok(false)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sniffs_magic_numbers() {
        assert_eq!(sniff(b"\x89HDF\r\n\x1a\n...."), Ok(Sniffed::Hdf5));
        assert_eq!(
            sniff(b"\x93NUMPY\x01\x00"),
            Ok(Sniffed::Format(Format::Npy))
        );
        assert_eq!(sniff(b"PK\x03\x04abc"), Ok(Sniffed::Format(Format::Npz)));
        assert_eq!(
            sniff(b"% evt 3.0\n\x00\x80"),
            Ok(Sniffed::Format(Format::Evt3))
        );
        assert_eq!(sniff(b"% evt 2.0\n"), Ok(Sniffed::Format(Format::Evt2)));
        assert_eq!(
            sniff(b"% Width 640\n\x0c\x08"),
            Ok(Sniffed::Format(Format::Dat))
        );
        assert_eq!(
            sniff(b"t,x,y,p\n1,2,3,1\n"),
            Ok(Sniffed::Format(Format::Csv))
        );
        assert!(sniff(b"% date x\n\x01\x02\x03").is_err());
        assert!(sniff(b"\x00\x80\x01\x60\xff\xfe").is_err());
        assert!(sniff(b"").is_err());
    }
}
