//! The ASCII `% key value` header of Prophesee RAW and DAT files, and sensor geometry
//! inference from it.

use crate::events::SensorSize;

/// Longest header accepted (bytes). Real headers are a few hundred bytes; the cap keeps a
/// garbage file that happens to start with `% ` from being scanned to its end.
pub const MAX_HEADER_BYTES: usize = 1 << 20;

/// The event encoding named by a RAW header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RawEncoding {
    Evt3,
    Evt2,
}

/// A parsed `%` header.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RawHeader {
    /// `(key, value)` pairs in file order (value trimmed, may be empty).
    pub fields: Vec<(String, String)>,
    /// Byte offset of the first data byte.
    pub data_offset: usize,
    /// Whether an explicit `% end` line closed the header.
    pub has_end: bool,
}

/// Where the geometry of a recording came from (reported to the user).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GeometrySource {
    FormatLine,
    GeometryLine,
    WidthHeightLines,
    PluginName,
    SystemId,
}

impl std::fmt::Display for GeometrySource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            GeometrySource::FormatLine => "`% format` line",
            GeometrySource::GeometryLine => "`% geometry` line",
            GeometrySource::WidthHeightLines => "`% Width`/`% Height` lines",
            GeometrySource::PluginName => "`% plugin_name` (sensor inferred)",
            GeometrySource::SystemId => "`% system_ID` (sensor inferred)",
        })
    }
}

impl RawHeader {
    /// Parse the header at the start of `bytes` (which may be only the first part of the
    /// file). A header line starts with `% ` (or is exactly `%`) and ends with `\n`; the
    /// data starts at the first line that does not, or right after `% end`.
    /// Returns `None` when the header does not end within `bytes` (or the cap).
    pub fn parse(bytes: &[u8]) -> Option<RawHeader> {
        let mut h = RawHeader::default();
        let mut pos = 0usize;
        let limit = bytes.len().min(MAX_HEADER_BYTES);
        loop {
            let rest = &bytes[pos..limit];
            let is_header = rest.starts_with(b"% ") || rest.starts_with(b"%\n");
            if !is_header {
                break;
            }
            let nl = rest.iter().position(|&b| b == b'\n')?;
            let line = String::from_utf8_lossy(&rest[1..nl]);
            let line = line.trim();
            pos += nl + 1;
            if line == "end" {
                h.has_end = true;
                break;
            }
            let (k, v) = match line.split_once(char::is_whitespace) {
                Some((k, v)) => (k.to_string(), v.trim().to_string()),
                None => (line.to_string(), String::new()),
            };
            h.fields.push((k, v));
        }
        h.data_offset = pos;
        Some(h)
    }

    /// The value of the first field named `key` (case-insensitive).
    pub fn get(&self, key: &str) -> Option<&str> {
        self.fields
            .iter()
            .find(|(k, _)| k.eq_ignore_ascii_case(key))
            .map(|(_, v)| v.as_str())
    }

    /// Whether the header has any field at all.
    pub fn is_empty(&self) -> bool {
        self.fields.is_empty()
    }

    /// The encoding from `% evt 3.0` / `% evt 2.0` or the `% format` line.
    pub fn encoding(&self) -> Option<RawEncoding> {
        if let Some(v) = self.get("evt") {
            match v.trim() {
                "3.0" | "3" => return Some(RawEncoding::Evt3),
                "2.0" | "2" => return Some(RawEncoding::Evt2),
                _ => {}
            }
        }
        let name = self
            .get("format")?
            .split(';')
            .next()?
            .trim()
            .to_ascii_uppercase();
        match name.as_str() {
            "EVT3" | "EVT30" | "EVT3.0" => Some(RawEncoding::Evt3),
            "EVT2" | "EVT20" | "EVT2.0" => Some(RawEncoding::Evt2),
            _ => None,
        }
    }

    /// The geometry declared or implied by the header, and where it came from.
    pub fn geometry(&self) -> Option<(SensorSize, GeometrySource)> {
        if let Some(s) = self.get("format").and_then(parse_format_geometry) {
            return Some((s, GeometrySource::FormatLine));
        }
        if let Some(s) = self.get("geometry").and_then(parse_geometry) {
            return Some((s, GeometrySource::GeometryLine));
        }
        let w = self.get("width").and_then(|v| v.parse::<u16>().ok());
        let h = self.get("height").and_then(|v| v.parse::<u16>().ok());
        if let (Some(w), Some(h)) = (w, h) {
            if w > 0 && h > 0 {
                return Some((SensorSize::new(w, h), GeometrySource::WidthHeightLines));
            }
        }
        if let Some(s) = self.get("plugin_name").and_then(sensor_from_plugin) {
            return Some((s, GeometrySource::PluginName));
        }
        let id = self
            .get("system_ID")
            .and_then(|v| v.trim().parse::<i64>().ok())?;
        sensor_from_system_id(id).map(|s| (s, GeometrySource::SystemId))
    }
}

/// `EVT3;height=720;width=1280` -> 1280 x 720.
fn parse_format_geometry(v: &str) -> Option<SensorSize> {
    let mut w = None;
    let mut h = None;
    for part in v.split(';').skip(1) {
        let (k, val) = part.split_once('=')?;
        match k.trim() {
            "width" => w = val.trim().parse::<u16>().ok(),
            "height" => h = val.trim().parse::<u16>().ok(),
            _ => {}
        }
    }
    match (w?, h?) {
        (0, _) | (_, 0) => None,
        (w, h) => Some(SensorSize::new(w, h)),
    }
}

/// `1280x720` -> 1280 x 720.
fn parse_geometry(v: &str) -> Option<SensorSize> {
    let (w, h) = v.trim().split_once(['x', 'X'])?;
    let w = w.trim().parse::<u16>().ok()?;
    let h = h.trim().parse::<u16>().ok()?;
    (w > 0 && h > 0).then_some(SensorSize::new(w, h))
}

const HD: SensorSize = SensorSize::new(1280, 720);
const VGA: SensorSize = SensorSize::new(640, 480);

/// Sensor from a HAL plugin name such as `hal_plugin_gen41_evk3` or `hal_plugin_gen3_fx3`.
fn sensor_from_plugin(name: &str) -> Option<SensorSize> {
    let n = name.to_ascii_lowercase();
    if n.contains("gen4") || n.contains("imx636") {
        Some(HD)
    } else if n.contains("gen3") {
        Some(VGA)
    } else {
        None
    }
}

/// Sensor from openeb's system IDs (written in decimal in the header): Gen3 / Gen3.1
/// boards are 640 x 480, Gen4 / Gen4.1 / IMX636 boards 1280 x 720.
fn sensor_from_system_id(id: i64) -> Option<SensorSize> {
    const GEN3: &[i64] = &[
        0x15, 0x17, 0x97, 0x19, 0x99, 0x1D, 0x21, 0xA1, 0x22, 0xA2, 0x1C, 0x23, 0x29, 0x28,
    ];
    const GEN4: &[i64] = &[
        0x1A, 0x9A, 0x1E, 0x1F, 0x20, 0x27, 0x30, 0x31, 0x32, 0x3A, 0x42,
    ];
    if GEN3.contains(&id) {
        Some(VGA)
    } else if GEN4.contains(&id) {
        Some(HD)
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_fields_and_offset() {
        let b = b"% evt 3.0\n% format EVT3;height=720;width=1280\n% end\n\x00\x80";
        let h = RawHeader::parse(b).unwrap();
        assert_eq!(h.encoding(), Some(RawEncoding::Evt3));
        assert_eq!(h.data_offset, b.len() - 2);
        assert!(h.has_end);
        let (s, src) = h.geometry().unwrap();
        assert_eq!(s, SensorSize::new(1280, 720));
        assert_eq!(src, GeometrySource::FormatLine);
    }

    #[test]
    fn infers_from_plugin_and_system_id() {
        let h = RawHeader::parse(b"% plugin_name hal_plugin_gen3_fx3\n\x01").unwrap();
        assert_eq!(h.geometry().unwrap().0, VGA);
        let h = RawHeader::parse(b"% system_ID 48\n\x01").unwrap();
        assert_eq!(h.geometry().unwrap(), (HD, GeometrySource::SystemId));
        let h = RawHeader::parse(b"% system_ID 5\n\x01").unwrap();
        assert_eq!(h.geometry(), None);
    }

    #[test]
    fn geometry_line_and_no_header() {
        let h = RawHeader::parse(b"% geometry 640x480\n% evt 2.0\n").unwrap();
        assert_eq!(h.geometry().unwrap().0, VGA);
        assert_eq!(h.encoding(), Some(RawEncoding::Evt2));
        let h = RawHeader::parse(b"\x00\x80\x00\x80").unwrap();
        assert!(h.is_empty());
        assert_eq!(h.data_offset, 0);
    }

    #[test]
    fn unterminated_header_is_none() {
        assert_eq!(RawHeader::parse(b"% evt 3.0"), None);
    }
}
