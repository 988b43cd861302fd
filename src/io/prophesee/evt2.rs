//! EVT 2.0 decoder: 32-bit little-endian words, `type = w >> 28` (see docs/formats.md),
//! and a small encoder (used by tests, benchmarks and `snowkey convert --to evt2`).

use super::raw::WordDecoder;
use super::spare::{with_spare, Put};
use crate::events::{Events, SensorSize, Tally};
use crate::io::DecodeReport;

/// `t_high` is 28 bits of `t >> 6`: the 34-bit time rolls over every 2^34 µs (~4.8 h).
const TIME_RANGE: i64 = 1 << 34;
const ROLLOVER_THRESHOLD: u32 = 1 << 27;

/// Streaming EVT 2.0 decoder (openeb rules).
#[derive(Debug, Clone)]
pub struct Evt2Decoder {
    width: u32,
    height: u32,
    started: bool,
    time_high: u32,
    /// `loops * 2^34 + (time_high << 6)`.
    time_base: i64,
    loops: i64,
    report: DecodeReport,
}

impl Evt2Decoder {
    pub fn new(size: SensorSize) -> Self {
        Self {
            width: size.width as u32,
            height: size.height as u32,
            started: false,
            time_high: 0,
            time_base: 0,
            loops: 0,
            report: DecodeReport::default(),
        }
    }

    /// Decode whole words of `bytes` (trailing bytes of a partial word are ignored: the
    /// caller carries them to the next block), appending events to `out`.
    pub fn decode(&mut self, bytes: &[u8], out: &mut Events) {
        let bytes = &bytes[..bytes.len() & !3];
        for chunk in bytes.chunks(4 * 8192) {
            with_spare(out, chunk.len() / 4, |s| self.decode_chunk(chunk, s));
        }
    }

    /// [`Evt2Decoder::decode`] into a running summary instead of event arrays.
    pub fn tally(&mut self, bytes: &[u8], out: &mut Tally) {
        self.decode_chunk(&bytes[..bytes.len() & !3], out);
    }

    /// Resynchronise a decoder started in the middle of a stream (see `prophesee::par`):
    /// take the words of `bytes` up to and including the first TIME_HIGH, after which the
    /// state is that of a decoder that read the stream from its start, except for the
    /// count of rollovers. Returns the number of bytes taken when the TIME_HIGH is in
    /// `bytes`.
    pub(crate) fn sync(&mut self, bytes: &[u8]) -> Option<usize> {
        let i = bytes.chunks_exact(4).position(|c| (c[3] >> 4) == 0x8)?;
        let w = u32::from_le_bytes([
            bytes[4 * i],
            bytes[4 * i + 1],
            bytes[4 * i + 2],
            bytes[4 * i + 3],
        ]);
        self.time_high(w & 0x0FFF_FFFF);
        Some(4 * i + 4)
    }

    /// Rollovers counted so far.
    pub(crate) fn loops(&self) -> i64 {
        self.loops
    }

    /// Count `n` more rollovers (times move by `n * 2^34` µs).
    pub(crate) fn add_loops(&mut self, n: i64) {
        self.loops += n;
        self.time_base += n * TIME_RANGE;
    }

    #[inline(always)]
    fn decode_chunk<S: Put>(&mut self, bytes: &[u8], out: &mut S) {
        for c in bytes.chunks_exact(4) {
            let w = u32::from_le_bytes([c[0], c[1], c[2], c[3]]);
            match w >> 28 {
                0x0 | 0x1 => {
                    if !self.started {
                        self.report.skipped_before_time += 1;
                        continue;
                    }
                    let x = (w >> 11) & 0x7FF;
                    let y = w & 0x7FF;
                    let t = self.time_base | ((w >> 22) & 0x3F) as i64;
                    if x < self.width && y < self.height {
                        out.put(x as u16, y as u16, t, (w >> 28) as u8);
                    } else {
                        self.report.dropped_outside += 1;
                    }
                }
                0x8 => self.time_high(w & 0x0FFF_FFFF),
                0xA => self.report.triggers += 1,
                _ => {}
            }
        }
    }

    #[inline(always)]
    fn time_high(&mut self, new: u32) {
        if self.started && new < self.time_high {
            // A back-step over half the range is a rollover; a smaller one a glitch.
            if self.time_high - new >= ROLLOVER_THRESHOLD {
                self.loops += 1;
            }
        }
        self.started = true;
        self.time_high = new;
        self.time_base = self.loops * TIME_RANGE + ((new as i64) << 6);
    }
}

impl WordDecoder for Evt2Decoder {
    const WORD: usize = 4;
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

/// Streaming EVT 2.0 encoder of time-sorted events with non-negative times (the caller
/// validates, see `RawSink`). A TIME_HIGH word is written whenever `t >> 6` changes, and
/// at least every 2^27 - 1 steps of it (starting from 0) so that a decoder follows
/// 34-bit rollovers across long gaps and recovers absolute times.
#[derive(Debug, Clone, Default)]
pub struct Evt2Encoder {
    high: Option<i64>,
}

impl Evt2Encoder {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn encode(&mut self, events: &Events, out: &mut Vec<u8>) {
        out.reserve(events.len() * 4 + 8);
        for i in 0..events.len() {
            let t = events.t[i];
            let high = t >> 6;
            if self.high != Some(high) {
                let mut c = self.high.unwrap_or(0);
                while high - c >= ROLLOVER_THRESHOLD as i64 {
                    c += ROLLOVER_THRESHOLD as i64 - 1;
                    out.extend_from_slice(&time_high_word(c).to_le_bytes());
                }
                out.extend_from_slice(&time_high_word(high).to_le_bytes());
                self.high = Some(high);
            }
            let w = ((events.p[i] as u32 & 1) << 28)
                | (((t & 0x3F) as u32) << 22)
                | ((events.x[i] as u32 & 0x7FF) << 11)
                | (events.y[i] as u32 & 0x7FF);
            out.extend_from_slice(&w.to_le_bytes());
        }
    }
}

fn time_high_word(high: i64) -> u32 {
    0x8000_0000u32 | (high as u32 & 0x0FFF_FFFF)
}

/// One-shot [`Evt2Encoder`]: the words of `events` (no header) appended to `out`.
pub fn encode_evt2(events: &Events, out: &mut Vec<u8>) {
    Evt2Encoder::new().encode(events, out);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decode(ws: &[u32]) -> (Events, DecodeReport) {
        let bytes: Vec<u8> = ws.iter().flat_map(|w| w.to_le_bytes()).collect();
        let mut d = Evt2Decoder::new(SensorSize::new(640, 480));
        let mut out = Events::new();
        d.decode(&bytes, &mut out);
        (out, d.report.clone())
    }

    fn cd(p: u32, tlow: u32, x: u32, y: u32) -> u32 {
        (p << 28) | (tlow << 22) | (x << 11) | y
    }

    #[test]
    fn skips_before_time_high_and_decodes() {
        let (e, r) = decode(&[
            cd(1, 1, 2, 3),
            0x8000_0010,
            cd(1, 5, 10, 20),
            cd(0, 6, 11, 21),
        ]);
        assert_eq!(r.skipped_before_time, 1);
        assert_eq!(e.x, vec![10, 11]);
        assert_eq!(e.y, vec![20, 21]);
        assert_eq!(e.p, vec![1, 0]);
        assert_eq!(e.t, vec![(0x10 << 6) | 5, (0x10 << 6) | 6]);
    }

    #[test]
    fn rollover_of_34_bit_time() {
        let (e, _) = decode(&[0x8FFF_FFFF, cd(0, 0, 1, 1), 0x8000_0001, cd(0, 0, 1, 1)]);
        assert_eq!(e.t, vec![0x0FFF_FFFF << 6, (1 << 34) + (1 << 6)]);
    }

    #[test]
    fn drops_outside_and_counts_triggers() {
        let (e, r) = decode(&[0x8000_0000, cd(0, 0, 640, 1), cd(0, 0, 1, 480), 0xA000_0000]);
        assert!(e.is_empty());
        assert_eq!(r.dropped_outside, 2);
        assert_eq!(r.triggers, 1);
    }

    #[test]
    fn encode_decode_round_trip_with_gap() {
        let mut ev = Events::new();
        ev.push(1, 2, 5, 1);
        ev.push(3, 4, 70, 0);
        ev.push(5, 6, 3 * (1 << 34) / 2, 1); // a gap longer than half the 34-bit range
        let mut bytes = Vec::new();
        encode_evt2(&ev, &mut bytes);
        let mut d = Evt2Decoder::new(SensorSize::new(640, 480));
        let mut out = Events::new();
        d.decode(&bytes, &mut out);
        assert_eq!(out, ev);
    }
}
