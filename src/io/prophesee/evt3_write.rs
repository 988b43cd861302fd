//! EVT 3.0 encoder and RAW writer. Runs of events with the same time, row and polarity
//! whose columns rise within 12 pixels become VECT_BASE_X + VECT_12 words (VECT_BASE_X
//! omitted only when a VECT_12 continues the previous one on the same row); the rest are
//! ADDR_X words. TIME_HIGH words step at most 2047 units at a time, so the decoder's
//! rollover rule (a back-step of 2048 or more) recovers absolute times of any size up
//! to [`MAX_EVT3_TIME_US`]. Each TIME_HIGH is followed by a TIME_LOW (even a low part of
//! 0), so decoders that keep the low part across a TIME_HIGH read the same times as
//! openeb's, which resets it. Decoding the output gives back the same events in the same
//! order.

use crate::events::{Events, SensorSize};
use std::io::Write;
use thiserror::Error;

/// Largest time the encoder accepts (2^42 µs, ~51 days): the TIME_HIGH ramp from 0 up to
/// the first event costs two words (TIME_HIGH, TIME_LOW) per 8.4 s, ~2 MB at this limit.
pub const MAX_EVT3_TIME_US: i64 = 1 << 42;
const MAX_STEP: i64 = 2047;

/// Why events cannot be encoded.
#[derive(Debug, Error, PartialEq, Eq)]
pub enum EncodeError {
    #[error("event {index}: time {t} µs is negative; RAW files store times >= 0 (use `--time-shift first`)")]
    NegativeTime { index: u64, t: i64 },
    #[error("event {index}: time {t} µs is larger than the {max} µs the EVT writer accepts (use `--time-shift first`)")]
    TooLate { index: u64, t: i64, max: i64 },
    #[error("event {index}: time {t} µs is before the previous event's {prev} µs (sort the stream by t)")]
    Unsorted { index: u64, t: i64, prev: i64 },
    #[error("event {index} at ({x}, {y}) is outside the {size} sensor (pass the right --width/--height or use --roi)")]
    Outside {
        index: u64,
        x: u16,
        y: u16,
        size: SensorSize,
    },
    #[error("event {index} has polarity {p}; only 0 and 1 can be encoded")]
    Polarity { index: u64, p: u8 },
    #[error(
        "sensor {0} does not fit the 11-bit addresses of EVT (at most 2048 x 2048, at least 1 x 1)"
    )]
    Geometry(SensorSize),
}

/// Check one event against the writer's rules (shared with the EVT 2.0 sink).
pub(crate) fn check_event(
    index: u64,
    x: u16,
    y: u16,
    t: i64,
    p: u8,
    prev: Option<i64>,
    size: SensorSize,
) -> Result<(), EncodeError> {
    if t < 0 {
        return Err(EncodeError::NegativeTime { index, t });
    }
    if t > MAX_EVT3_TIME_US {
        let max = MAX_EVT3_TIME_US;
        return Err(EncodeError::TooLate { index, t, max });
    }
    if let Some(prev) = prev.filter(|&prev| t < prev) {
        return Err(EncodeError::Unsorted { index, t, prev });
    }
    if x >= size.width || y >= size.height {
        return Err(EncodeError::Outside { index, x, y, size });
    }
    if p > 1 {
        return Err(EncodeError::Polarity { index, p });
    }
    Ok(())
}

pub(crate) fn check_geometry(size: SensorSize) -> Result<(), EncodeError> {
    if size.width == 0 || size.height == 0 || size.width > 2048 || size.height > 2048 {
        return Err(EncodeError::Geometry(size));
    }
    Ok(())
}

/// The RAW header snowkey writes: encoding, geometry (both spellings) and generator.
pub fn raw_header(evt: &str, size: SensorSize) -> String {
    let fmt = if evt == "3.0" { "EVT3" } else { "EVT2" };
    format!(
        "% evt {evt}\n% format {fmt};height={h};width={w}\n% geometry {w}x{h}\n\
         % generator snowkey {v}\n% end\n",
        h = size.height,
        w = size.width,
        v = crate::VERSION
    )
}

/// Streaming EVT 3.0 encoder (state carries across calls).
#[derive(Debug, Clone)]
pub struct Evt3Encoder {
    size: SensorSize,
    /// Absolute `t >> 12` of the last TIME_HIGH written.
    high: Option<i64>,
    /// The time the decoder currently holds.
    t: i64,
    y: Option<u16>,
    /// Vector base x and polarity the decoder holds, while a VECT_12 may continue it:
    /// forgotten after an ADDR_Y or ADDR_X word, so VECT_BASE_X is omitted only between
    /// vectors of one row with no single event in between (decoders agree there).
    base: Option<(u32, u8)>,
    count: u64,
}

impl Evt3Encoder {
    pub fn new(size: SensorSize) -> Result<Self, EncodeError> {
        check_geometry(size)?;
        Ok(Self {
            size,
            high: None,
            t: 0,
            y: None,
            base: None,
            count: 0,
        })
    }

    /// Events encoded so far.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Validate and append the words of `events` to `out`. On error nothing is appended.
    pub fn encode(&mut self, events: &Events, out: &mut Vec<u8>) -> Result<(), EncodeError> {
        let mut prev = self.high.map(|_| self.t);
        for i in 0..events.len() {
            let (x, y, t, p) = (events.x[i], events.y[i], events.t[i], events.p[i]);
            check_event(self.count + i as u64, x, y, t, p, prev, self.size)?;
            prev = Some(t);
        }
        let start = out.len();
        out.reserve(events.len() * 2 + 16);
        let n = events.len();
        let mut i = 0;
        while i < n {
            let (t, y, p, x0) = (events.t[i], events.y[i], events.p[i], events.x[i] as u32);
            self.set_time(t, out);
            if self.y != Some(y) {
                push(out, y);
                self.y = Some(y);
                self.base = None;
            }
            let mut mask = 1u32;
            let mut j = i + 1;
            while j < n
                && events.t[j] == t
                && events.y[j] == y
                && events.p[j] == p
                && events.x[j] > events.x[j - 1]
                && (events.x[j] as u32) < x0 + 12
            {
                mask |= 1 << (events.x[j] as u32 - x0);
                j += 1;
            }
            if j - i >= 2 {
                if self.base != Some((x0, p)) {
                    push(out, 0x3000 | ((p as u16) << 11) | x0 as u16);
                }
                push(out, 0x4000 | mask as u16);
                self.base = Some((x0 + 12, p));
            } else {
                push(out, 0x2000 | ((p as u16) << 11) | x0 as u16);
                // Some decoders (expelliarmus) take a vector's polarity from the last
                // ADDR_X: restate the base after one.
                self.base = None;
            }
            i = j;
        }
        debug_assert!(out.len() >= start);
        self.count += n as u64;
        Ok(())
    }

    /// Every TIME_HIGH is followed by a TIME_LOW, as the sensor sends them: decoders
    /// disagree on the low part right after a TIME_HIGH (openeb resets it to 0, others
    /// keep the previous one; docs/formats.md), so the writer never relies on either.
    fn set_time(&mut self, t: i64, out: &mut Vec<u8>) {
        let high = t >> 12;
        if self.high != Some(high) {
            let mut cur = self.high.unwrap_or(0);
            while high - cur > MAX_STEP {
                cur += MAX_STEP;
                push(out, 0x8000 | (cur & 0xFFF) as u16);
                push(out, 0x6000);
            }
            push(out, 0x8000 | (high & 0xFFF) as u16);
            push(out, 0x6000 | (t & 0xFFF) as u16);
            self.high = Some(high);
            self.t = t;
        } else if self.t != t {
            push(out, 0x6000 | (t & 0xFFF) as u16);
            self.t = t;
        }
    }
}

#[inline(always)]
fn push(out: &mut Vec<u8>, w: u16) {
    out.extend_from_slice(&w.to_le_bytes());
}

/// A complete EVT 3.0 RAW file (header and words) in memory.
pub fn encode_evt3(events: &Events, size: SensorSize) -> Result<Vec<u8>, EncodeError> {
    let mut enc = Evt3Encoder::new(size)?;
    let mut out = raw_header("3.0", size).into_bytes();
    enc.encode(events, &mut out)?;
    Ok(out)
}

/// Writes an EVT 3.0 RAW stream (header first) to any writer.
pub struct Evt3Writer<W: Write> {
    inner: W,
    enc: Evt3Encoder,
    buf: Vec<u8>,
}

/// Errors of [`Evt3Writer`].
#[derive(Debug, Error)]
pub enum WriteError {
    #[error(transparent)]
    Encode(#[from] EncodeError),
    #[error(transparent)]
    Io(#[from] std::io::Error),
}

impl<W: Write> Evt3Writer<W> {
    /// Writes the header immediately.
    pub fn new(mut inner: W, size: SensorSize) -> Result<Self, WriteError> {
        let enc = Evt3Encoder::new(size)?;
        inner.write_all(raw_header("3.0", size).as_bytes())?;
        Ok(Self {
            inner,
            enc,
            buf: Vec::new(),
        })
    }

    /// Append a time-sorted batch (continuing the previous one).
    pub fn write(&mut self, events: &Events) -> Result<(), WriteError> {
        self.buf.clear();
        self.enc.encode(events, &mut self.buf)?;
        self.inner.write_all(&self.buf)?;
        Ok(())
    }

    /// Events written so far.
    pub fn count(&self) -> u64 {
        self.enc.count()
    }

    /// Flush and return the inner writer.
    pub fn finish(mut self) -> Result<W, WriteError> {
        self.inner.flush()?;
        Ok(self.inner)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn words(events: &Events) -> Vec<u16> {
        let mut enc = Evt3Encoder::new(SensorSize::new(640, 480)).unwrap();
        let mut out = Vec::new();
        enc.encode(events, &mut out).unwrap();
        out.chunks_exact(2)
            .map(|c| u16::from_le_bytes([c[0], c[1]]))
            .collect()
    }

    fn events(ev: &[(u16, u16, i64, u8)]) -> Events {
        let mut e = Events::new();
        for &(x, y, t, p) in ev {
            e.push(x, y, t, p);
        }
        e
    }

    #[test]
    fn every_time_high_is_followed_by_a_time_low() {
        // A multiple of 4096 after a non-zero low part, the 2^24 rollover, a long gap.
        let ts = [
            4095,
            4096,
            8192,
            (1 << 24) - 1,
            1 << 24,
            (1 << 24) + 40_000_000,
        ];
        let ev = events(&ts.map(|t| (1, 2, t, 1)));
        let w = words(&ev);
        let highs: Vec<usize> = (0..w.len()).filter(|&i| w[i] >> 12 == 0x8).collect();
        assert!(highs.len() > 6, "the long gap needs ramp words: {highs:?}");
        for &i in &highs {
            assert_eq!(
                w.get(i + 1).map(|v| v >> 12),
                Some(0x6),
                "word {i}: {w:04x?}"
            );
        }
        // The word after the TIME_HIGH of t = 4096 states a low part of 0.
        assert_eq!(&w[4..6], &[0x8001, 0x6000], "{w:04x?}");
    }

    #[test]
    fn an_addr_x_between_vectors_restates_the_vector_base() {
        // Row 5, OFF: x 100..=111 (a VECT_12), then x 112, 113 continue its base.
        let run: Vec<_> = (100..114).map(|x| (x, 5, 10, 0)).collect();
        let w = words(&events(&run));
        let bases = w.iter().filter(|&&v| v >> 12 == 0x3).count();
        assert_eq!(bases, 1, "a continued vector needs no new base: {w:04x?}");
        // The same with an ON event in between on the same row: the base is restated.
        let mut ev = run[..12].to_vec();
        ev.push((300, 5, 10, 1));
        ev.extend_from_slice(&run[12..]);
        let w = words(&events(&ev));
        let bases: Vec<_> = w.iter().filter(|&&v| v >> 12 == 0x3).collect();
        assert_eq!(bases, [&0x3064, &0x3070], "{w:04x?}");
    }
}
