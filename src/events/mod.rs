//! Event streams as a struct of arrays, time windows, validation and sorted merges.
//!
//! Times are absolute microseconds ([`Micros`]). Polarity is `1` ON (brighter), `0` OFF.

mod merge;
pub mod pages;
mod summary;
mod units;

pub use merge::{kmerge, kmerge_by_index};
pub use summary::{EventSummary, Run, Tally};
pub use units::{Micros, SensorSize};

use thiserror::Error;

/// Problems found when validating an event stream.
#[derive(Debug, Error, PartialEq, Eq)]
pub enum EventsError {
    #[error("arrays have different lengths (x {x}, y {y}, t {t}, p {p})")]
    LengthMismatch {
        x: usize,
        y: usize,
        t: usize,
        p: usize,
    },
    #[error(
        "event {index} goes back in time ({t} µs after {prev} µs): the stream must be sorted by t"
    )]
    Unsorted { index: usize, prev: i64, t: i64 },
    #[error("event {index} at ({x}, {y}) is outside the {width} x {height} sensor")]
    OutOfSensor {
        index: usize,
        x: u16,
        y: u16,
        width: u16,
        height: u16,
    },
    #[error("event {index} has polarity {p}; only 0 (OFF) and 1 (ON) are allowed")]
    BadPolarity { index: usize, p: u8 },
}

/// A batch of events as a struct of arrays.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Events {
    pub x: Vec<u16>,
    pub y: Vec<u16>,
    /// Absolute time in microseconds.
    pub t: Vec<i64>,
    /// 1 = ON, 0 = OFF.
    pub p: Vec<u8>,
}

impl Events {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn with_capacity(n: usize) -> Self {
        Self {
            x: Vec::with_capacity(n),
            y: Vec::with_capacity(n),
            t: Vec::with_capacity(n),
            p: Vec::with_capacity(n),
        }
    }

    /// Build from arrays, checking that their lengths agree.
    pub fn from_arrays(
        x: Vec<u16>,
        y: Vec<u16>,
        t: Vec<i64>,
        p: Vec<u8>,
    ) -> Result<Self, EventsError> {
        if x.len() != y.len() || x.len() != t.len() || x.len() != p.len() {
            return Err(EventsError::LengthMismatch {
                x: x.len(),
                y: y.len(),
                t: t.len(),
                p: p.len(),
            });
        }
        Ok(Self { x, y, t, p })
    }

    pub fn len(&self) -> usize {
        self.t.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    #[inline]
    pub fn push(&mut self, x: u16, y: u16, t: i64, p: u8) {
        self.x.push(x);
        self.y.push(y);
        self.t.push(t);
        self.p.push(p);
    }

    /// Append the events `other[range]`.
    pub fn extend_from_range(&mut self, other: &Events, range: std::ops::Range<usize>) {
        self.x.extend_from_slice(&other.x[range.clone()]);
        self.y.extend_from_slice(&other.y[range.clone()]);
        self.t.extend_from_slice(&other.t[range.clone()]);
        self.p.extend_from_slice(&other.p[range]);
    }

    /// Append all events of `other`.
    pub fn extend_from(&mut self, other: &Events) {
        self.x.extend_from_slice(&other.x);
        self.y.extend_from_slice(&other.y);
        self.t.extend_from_slice(&other.t);
        self.p.extend_from_slice(&other.p);
    }

    /// Room for `n` more events.
    pub fn reserve(&mut self, n: usize) {
        self.x.reserve(n);
        self.y.reserve(n);
        self.t.reserve(n);
        self.p.reserve(n);
    }

    /// Split in two at `k`: `self` keeps `[0, k)`, the rest is returned (only the tail is
    /// copied).
    pub fn split_off(&mut self, k: usize) -> Events {
        Events {
            x: self.x.split_off(k),
            y: self.y.split_off(k),
            t: self.t.split_off(k),
            p: self.p.split_off(k),
        }
    }

    pub fn clear(&mut self) {
        self.x.clear();
        self.y.clear();
        self.t.clear();
        self.p.clear();
    }

    pub fn first_t(&self) -> Option<Micros> {
        self.t.first().copied().map(Micros)
    }

    pub fn last_t(&self) -> Option<Micros> {
        self.t.last().copied().map(Micros)
    }

    /// Index range of the half-open window `[t0, t1)` of a time-sorted stream.
    pub fn window_range(&self, t0: Micros, t1: Micros) -> std::ops::Range<usize> {
        let a = self.t.partition_point(|&t| t < t0.0);
        let b = self.t.partition_point(|&t| t < t1.0).max(a);
        a..b
    }

    /// Copy of the events in `[t0, t1)` of a time-sorted stream.
    pub fn window(&self, t0: Micros, t1: Micros) -> Events {
        self.slice(self.window_range(t0, t1))
    }

    /// Copy of the events in an index range.
    pub fn slice(&self, r: std::ops::Range<usize>) -> Events {
        Events {
            x: self.x[r.clone()].to_vec(),
            y: self.y[r.clone()].to_vec(),
            t: self.t[r.clone()].to_vec(),
            p: self.p[r].to_vec(),
        }
    }

    /// Keep the events for which `keep(i)` is true, preserving order.
    pub fn retain_by_index(&mut self, mut keep: impl FnMut(usize) -> bool) {
        let mut w = 0;
        for r in 0..self.len() {
            if keep(r) {
                self.x[w] = self.x[r];
                self.y[w] = self.y[r];
                self.t[w] = self.t[r];
                self.p[w] = self.p[r];
                w += 1;
            }
        }
        self.x.truncate(w);
        self.y.truncate(w);
        self.t.truncate(w);
        self.p.truncate(w);
    }

    /// Check array lengths, polarity values and time order.
    pub fn validate_sorted(&self) -> Result<(), EventsError> {
        if self.x.len() != self.t.len()
            || self.y.len() != self.t.len()
            || self.p.len() != self.t.len()
        {
            return Err(EventsError::LengthMismatch {
                x: self.x.len(),
                y: self.y.len(),
                t: self.t.len(),
                p: self.p.len(),
            });
        }
        for i in 1..self.t.len() {
            if self.t[i] < self.t[i - 1] {
                return Err(EventsError::Unsorted {
                    index: i,
                    prev: self.t[i - 1],
                    t: self.t[i],
                });
            }
        }
        if let Some(i) = self.p.iter().position(|&p| p > 1) {
            return Err(EventsError::BadPolarity {
                index: i,
                p: self.p[i],
            });
        }
        Ok(())
    }

    /// Check that every event lies inside a `width x height` sensor.
    pub fn validate_inside(&self, size: SensorSize) -> Result<(), EventsError> {
        for i in 0..self.len() {
            if self.x[i] >= size.width || self.y[i] >= size.height {
                return Err(EventsError::OutOfSensor {
                    index: i,
                    x: self.x[i],
                    y: self.y[i],
                    width: size.width,
                    height: size.height,
                });
            }
        }
        Ok(())
    }

    /// Both checks of a stream meant for a `size` sensor.
    pub fn validate(&self, size: SensorSize) -> Result<(), EventsError> {
        self.validate_sorted()?;
        self.validate_inside(size)
    }
}

#[cfg(test)]
mod tests;
