//! EVT 3.0 decoder: 16-bit little-endian words, `type = w >> 12` (see docs/formats.md).
//!
//! State carries across calls, so a stream can be fed in blocks of any even length.

use super::raw::WordDecoder;
use super::spare::{with_spare, Discard, Put};
use crate::events::{Events, Run, SensorSize, Tally};
use crate::io::DecodeReport;

const TIME_HIGH_RANGE: i64 = 1 << 24;
/// A TIME_HIGH that goes back by this much (half its 12-bit range) is a rollover.
const ROLLOVER_THRESHOLD: u32 = 2048;

/// Streaming EVT 3.0 decoder (openeb rules).
#[derive(Debug, Clone)]
pub struct Evt3Decoder {
    width: u32,
    height: u32,
    started: bool,
    time_high: u32,
    loops: i64,
    /// `loops * 2^24 + (time_high << 12)`.
    time_base: i64,
    t: i64,
    y: u16,
    y_inside: bool,
    base_x: u32,
    pol: u8,
    /// What [`Evt3Decoder::sync`] has seen (bits: time high, row, vector base).
    synced: u8,
    report: DecodeReport,
}

/// Words decoded per chunk of output room (at most 12 events per word).
const CHUNK_WORDS: usize = 4096;

impl Evt3Decoder {
    pub fn new(size: SensorSize) -> Self {
        Self {
            width: size.width as u32,
            height: size.height as u32,
            started: false,
            time_high: 0,
            loops: 0,
            time_base: 0,
            t: 0,
            y: 0,
            y_inside: 0 < size.height,
            base_x: 0,
            pol: 0,
            synced: 0,
            report: DecodeReport::default(),
        }
    }

    /// Decode whole words of `bytes` (a trailing odd byte is ignored: the caller carries
    /// it to the next block), appending events to `out`.
    pub fn decode(&mut self, bytes: &[u8], out: &mut Events) {
        let bytes = self.start(&bytes[..bytes.len() & !1]);
        for chunk in bytes.chunks(2 * CHUNK_WORDS) {
            with_spare(out, 12 * (chunk.len() / 2), |s| self.decode_chunk(chunk, s));
        }
    }

    /// [`Evt3Decoder::decode`] into a running summary instead of event arrays.
    ///
    /// The word loop of [`Self::step`] specialised for the common words (ADDR_Y, ADDR_X,
    /// TIME_LOW): the row, time and the counts and sums of the events since the last
    /// time change ([`Run`]) stay in locals (registers), and the tally takes a run at
    /// each time change, so an event costs a few adds and compares and no time compare.
    /// Other words flush the run and take the general path, so the tally sees the same
    /// events in the same order as event by event.
    pub fn tally(&mut self, bytes: &[u8], out: &mut Tally) {
        let bytes = self.start(&bytes[..bytes.len() & !1]);
        // A local copy: the tally's fields stay in registers across the loop.
        let mut acc = *out;
        let (width, height) = (self.width, self.height);
        let (mut y, mut y_inside, mut t) = (self.y, self.y_inside, self.t);
        let mut run = Run::default();
        let mut dropped = 0u64;
        for c in bytes.chunks_exact(2) {
            let w = u16::from_le_bytes([c[0], c[1]]);
            match w >> 12 {
                0x0 => {
                    y = w & 0x7FF;
                    y_inside = (y as u32) < height;
                }
                0x2 => {
                    let x = w & 0x7FF;
                    if y_inside && (x as u32) < width {
                        run.put(x, y, ((w >> 11) & 1) as u8);
                    } else {
                        dropped += 1;
                    }
                }
                0x6 => {
                    run.flush(t, &mut acc);
                    t = self.time_base | (w & 0xFFF) as i64;
                }
                _ => {
                    run.flush(t, &mut acc);
                    (self.y, self.y_inside, self.t) = (y, y_inside, t);
                    self.step(w, &mut acc);
                    (y, y_inside, t) = (self.y, self.y_inside, self.t);
                }
            }
        }
        run.flush(t, &mut acc);
        (self.y, self.y_inside, self.t) = (y, y_inside, t);
        self.report.dropped_outside += dropped;
        *out = acc;
    }

    /// Before the first TIME_HIGH: skip (and count) the words before it, take it, and
    /// return the words after it.
    fn start<'b>(&mut self, bytes: &'b [u8]) -> &'b [u8] {
        if self.started {
            return bytes;
        }
        match bytes.chunks_exact(2).position(|c| (c[1] >> 4) == 0x8) {
            Some(i) => {
                self.report.skipped_before_time += i as u64;
                self.started = true;
                let w = u16::from_le_bytes([bytes[2 * i], bytes[2 * i + 1]]);
                self.time_high = (w & 0xFFF) as u32;
                self.time_base = (self.time_high as i64) << 12;
                self.t = self.time_base;
                &bytes[2 * i + 2..]
            }
            None => {
                self.report.skipped_before_time += (bytes.len() / 2) as u64;
                &[]
            }
        }
    }

    /// [`Self::step`] over the words of `bytes`, the common words (ADDR_Y, ADDR_X,
    /// TIME_LOW) with the row and time in locals.
    #[inline(always)]
    fn decode_chunk<S: Put>(&mut self, bytes: &[u8], out: &mut S) {
        let (width, height) = (self.width, self.height);
        let (mut y, mut y_inside, mut t) = (self.y, self.y_inside, self.t);
        let mut dropped = 0u64;
        for c in bytes.chunks_exact(2) {
            let w = u16::from_le_bytes([c[0], c[1]]);
            match w >> 12 {
                0x0 => {
                    y = w & 0x7FF;
                    y_inside = (y as u32) < height;
                }
                0x2 => {
                    let x = w & 0x7FF;
                    if y_inside && (x as u32) < width {
                        out.put(x, y, t, ((w >> 11) & 1) as u8);
                    } else {
                        dropped += 1;
                    }
                }
                0x6 => t = self.time_base | (w & 0xFFF) as i64,
                _ => {
                    (self.y, self.y_inside, self.t) = (y, y_inside, t);
                    self.step(w, out);
                    (y, y_inside, t) = (self.y, self.y_inside, self.t);
                }
            }
        }
        (self.y, self.y_inside, self.t) = (y, y_inside, t);
        self.report.dropped_outside += dropped;
    }

    /// One word (the decoder has started).
    #[inline(always)]
    fn step<S: Put>(&mut self, w: u16, out: &mut S) {
        match w >> 12 {
            0x0 => {
                let y = w & 0x7FF;
                self.y = y;
                self.y_inside = (y as u32) < self.height;
            }
            0x2 => {
                let x = w & 0x7FF;
                let p = ((w >> 11) & 1) as u8;
                if self.y_inside && (x as u32) < self.width {
                    out.put(x, self.y, self.t, p);
                } else {
                    self.report.dropped_outside += 1;
                }
            }
            0x3 => {
                self.base_x = (w & 0x7FF) as u32;
                self.pol = ((w >> 11) & 1) as u8;
            }
            0x4 => self.vector((w & 0xFFF) as u32, 12, out),
            0x5 => self.vector((w & 0xFF) as u32, 8, out),
            0x6 => self.t = self.time_base | (w & 0xFFF) as i64,
            0x8 => self.time_high((w & 0xFFF) as u32),
            0xA => self.report.triggers += 1,
            _ => {}
        }
    }

    /// Resynchronise a decoder started in the middle of a stream (see `prophesee::par`):
    /// take the words of `bytes` (state carries across calls) until a TIME_HIGH and, after
    /// it, a Y_ADDR and a VECT_BASE_X have been seen. From there on the decoder's state
    /// (time high and low, row, vector base and polarity) is what a decoder that read the
    /// stream from its start has, except for the count of time-high rollovers. Returns the
    /// number of bytes taken when that point is in `bytes`. Events are not emitted and the
    /// report counts whatever the words hold (the caller resets it).
    pub(crate) fn sync(&mut self, bytes: &[u8]) -> Option<usize> {
        const TIME: u8 = 1;
        const Y: u8 = 2;
        const BASE: u8 = 4;
        for (i, c) in bytes.chunks_exact(2).enumerate() {
            let w = u16::from_le_bytes([c[0], c[1]]);
            let ty = w >> 12;
            if ty == 0x8 {
                self.started = true;
                self.synced |= TIME;
            } else if self.synced & TIME != 0 {
                self.synced |= match ty {
                    0x0 => Y,
                    0x3 => BASE,
                    _ => 0,
                };
            }
            self.step(w, &mut Discard);
            if self.synced == TIME | Y | BASE {
                return Some(2 * i + 2);
            }
        }
        None
    }

    /// Time-high rollovers counted so far.
    pub(crate) fn loops(&self) -> i64 {
        self.loops
    }

    /// Count `n` more rollovers (times move by `n * 2^24` µs).
    pub(crate) fn add_loops(&mut self, n: i64) {
        self.loops += n;
        self.time_base += n * TIME_HIGH_RANGE;
        self.t += n * TIME_HIGH_RANGE;
    }

    #[inline(always)]
    fn vector<S: Put>(&mut self, mut mask: u32, n: u32, out: &mut S) {
        let base = self.base_x;
        self.base_x += n;
        if self.y_inside && base + n <= self.width {
            if mask != 0 {
                out.put_mask(base, mask, self.y, self.t, self.pol);
            }
        } else {
            while mask != 0 {
                let x = base + mask.trailing_zeros();
                if self.y_inside && x < self.width {
                    out.put(x as u16, self.y, self.t, self.pol);
                } else {
                    self.report.dropped_outside += 1;
                }
                mask &= mask - 1;
            }
        }
    }

    /// A back-step of 2048 or more is a rollover; a smaller one a glitch (new value taken).
    #[inline(always)]
    fn time_high(&mut self, new: u32) {
        if new < self.time_high && self.time_high - new >= ROLLOVER_THRESHOLD {
            self.loops += 1;
        }
        self.time_high = new;
        self.time_base = self.loops * TIME_HIGH_RANGE + ((new as i64) << 12);
        self.t = self.time_base;
    }
}

impl WordDecoder for Evt3Decoder {
    const WORD: usize = 2;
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

#[cfg(test)]
mod tests {
    use super::*;

    fn words(ws: &[u16]) -> Vec<u8> {
        ws.iter().flat_map(|w| w.to_le_bytes()).collect()
    }

    fn decode(ws: &[u16]) -> (Events, DecodeReport) {
        let mut d = Evt3Decoder::new(SensorSize::new(1280, 720));
        let mut out = Events::new();
        d.decode(&words(ws), &mut out);
        (out, d.report.clone())
    }

    #[test]
    fn skips_before_first_time_high() {
        let (e, r) = decode(&[0x0005, 0x2003, 0x8001, 0x6010, 0x0007, 0x2803]);
        assert_eq!(r.skipped_before_time, 2);
        assert_eq!(e.x, vec![3]);
        assert_eq!(e.y, vec![7]);
        assert_eq!(e.p, vec![1]);
        assert_eq!(e.t, vec![(1 << 12) | 0x10]);
    }

    #[test]
    fn vectors_emit_set_bits_and_advance_base() {
        // base x 100, ON; VECT_12 bits 0 and 11; VECT_8 bit 1 -> x 100, 111, 113.
        let (e, _) = decode(&[0x8000, 0x0002, 0x3864, 0x4801, 0x5002]);
        assert_eq!(e.x, vec![100, 111, 113]);
        assert!(e.p.iter().all(|&p| p == 1));
    }

    #[test]
    fn time_high_rollover_and_glitch() {
        // 0xFFF -> 0x001 goes back by 4094 >= 2048: rollover. 0x010 -> 0x008: glitch.
        let (e, _) = decode(&[
            0x8FFF, 0x0001, 0x2001, 0x8001, 0x2001, 0x8010, 0x8008, 0x2001,
        ]);
        assert_eq!(
            e.t,
            vec![0xFFF << 12, (1 << 24) + (1 << 12), (1 << 24) + (8 << 12)]
        );
    }

    #[test]
    fn time_low_going_back_adds_no_overflow() {
        let (e, _) = decode(&[0x8002, 0x6F00, 0x0001, 0x2001, 0x6010, 0x2001]);
        assert_eq!(e.t, vec![(2 << 12) | 0xF00, (2 << 12) | 0x10]);
    }

    #[test]
    fn drops_outside_geometry_with_count() {
        let mut d = Evt3Decoder::new(SensorSize::new(640, 480));
        let mut out = Events::new();
        // y 500 outside; then y 1, x 639 inside, x 700 outside; vector at 632: bits 0..12.
        let ws = [
            0x8000, 0x01F4, 0x2001, 0x0001, 0x227F, 0x22BC, 0x3278, 0x4FFF,
        ];
        d.decode(&words(&ws), &mut out);
        assert_eq!(out.x, vec![639, 632, 633, 634, 635, 636, 637, 638, 639]);
        assert_eq!(d.report.dropped_outside, 2 + 4);
    }

    #[test]
    fn triggers_are_skipped_and_counted() {
        let (e, r) = decode(&[0x8000, 0xA001, 0x0001, 0x2001]);
        assert_eq!(e.len(), 1);
        assert_eq!(r.triggers, 1);
    }
}
