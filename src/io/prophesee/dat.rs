//! Prophesee DAT: `%` header, one byte event type (0x0C CD, or 0x00 for old 2-D files),
//! one byte event size (8), then records of `u32 t` and `u32` with `x` bits 0–13,
//! `y` bits 14–27, `p` bits 28–31. Also a writer.

use super::raw::WordDecoder;
use super::spare::{with_spare, Put, Spare};
use crate::events::{Events, SensorSize};
use crate::io::DecodeReport;

const T_RANGE: i64 = 1 << 32;

/// Streaming DAT record decoder.
#[derive(Debug, Clone)]
pub struct DatDecoder {
    width: u32,
    height: u32,
    last_raw: Option<u32>,
    loops: i64,
    report: DecodeReport,
}

impl DatDecoder {
    pub fn new(size: SensorSize) -> Self {
        Self {
            width: size.width as u32,
            height: size.height as u32,
            last_raw: None,
            loops: 0,
            report: DecodeReport::default(),
        }
    }

    /// Decode whole 8-byte records of `bytes`.
    pub fn decode(&mut self, bytes: &[u8], out: &mut Events) {
        for chunk in bytes.chunks(8 * 8192) {
            with_spare(out, chunk.len() / 8, |s| self.decode_chunk(chunk, s));
        }
    }

    #[inline(always)]
    fn decode_chunk(&mut self, bytes: &[u8], out: &mut Spare<'_>) {
        for c in bytes.chunks_exact(8) {
            let traw = u32::from_le_bytes([c[0], c[1], c[2], c[3]]);
            let w = u32::from_le_bytes([c[4], c[5], c[6], c[7]]);
            if let Some(last) = self.last_raw {
                // The 32-bit time wraps every ~71.6 min: a back-step over half the range.
                if traw < last && last - traw >= 1 << 31 {
                    self.loops += 1;
                }
            }
            self.last_raw = Some(traw);
            let t = self.loops * T_RANGE + traw as i64;
            let x = w & 0x3FFF;
            let y = (w >> 14) & 0x3FFF;
            let p = w >> 28;
            if p > 1 {
                self.report.dropped_invalid += 1;
                continue;
            }
            if x >= self.width || y >= self.height {
                self.report.dropped_outside += 1;
                continue;
            }
            out.put(x as u16, y as u16, t, p as u8);
        }
    }
}

impl WordDecoder for DatDecoder {
    const WORD: usize = 8;
    fn decode_block(&mut self, bytes: &[u8], out: &mut Events) {
        self.decode(bytes, out);
    }
    fn report(&self) -> &DecodeReport {
        &self.report
    }
    fn report_mut(&mut self) -> &mut DecodeReport {
        &mut self.report
    }
}

/// The DAT header snowkey writes, including the type/size bytes.
pub fn dat_header(size: SensorSize) -> Vec<u8> {
    let mut h = format!(
        "% Data file containing CD events.\n% Version 2\n% Width {w}\n% Height {h}\n\
         % geometry {w}x{h}\n% generator snowkey {v}\n",
        w = size.width,
        h = size.height,
        v = crate::VERSION
    )
    .into_bytes();
    h.extend_from_slice(&[0x0C, 8]);
    h
}

/// Append DAT records of validated events with `0 <= t < 2^32` (see `DatSink`).
pub fn encode_dat(events: &Events, out: &mut Vec<u8>) {
    out.reserve(events.len() * 8);
    for i in 0..events.len() {
        out.extend_from_slice(&(events.t[i] as u32).to_le_bytes());
        let w = (events.x[i] as u32 & 0x3FFF)
            | ((events.y[i] as u32 & 0x3FFF) << 14)
            | ((events.p[i] as u32 & 1) << 28);
        out.extend_from_slice(&w.to_le_bytes());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_bad_polarity() {
        let mut ev = Events::new();
        ev.push(1, 2, 10, 1);
        ev.push(639, 479, 20, 0);
        let mut bytes = Vec::new();
        encode_dat(&ev, &mut bytes);
        bytes.extend_from_slice(&30u32.to_le_bytes());
        bytes.extend_from_slice(&(3u32 << 28).to_le_bytes());
        let mut d = DatDecoder::new(SensorSize::new(640, 480));
        let mut out = Events::new();
        d.decode(&bytes, &mut out);
        assert_eq!(out, ev);
        assert_eq!(d.report.dropped_invalid, 1);
    }
}
