//! Writing decoded events straight into the spare capacity of the four output vectors:
//! no per-event capacity check or length update, one `set_len` per chunk of words.

use crate::events::{Events, Tally};
use std::mem::MaybeUninit;

/// Uninitialised room for up to `cap` events.
pub(crate) struct Spare<'a> {
    x: &'a mut [MaybeUninit<u16>],
    y: &'a mut [MaybeUninit<u16>],
    t: &'a mut [MaybeUninit<i64>],
    p: &'a mut [MaybeUninit<u8>],
    n: usize,
}

/// Where a decoder puts its events: event arrays ([`Spare`]) or a running summary
/// ([`Tally`], `snowkey inspect`).
pub(crate) trait Put {
    fn put(&mut self, x: u16, y: u16, t: i64, p: u8);
    /// The events at `x = base + i` for every set bit `i` of `mask` (non-zero), in row `y`
    /// at time `t` with polarity `p`, in increasing `x` (every `x` fits in `u16`).
    #[inline(always)]
    fn put_mask(&mut self, base: u32, mut mask: u32, y: u16, t: i64, p: u8) {
        while mask != 0 {
            self.put((base + mask.trailing_zeros()) as u16, y, t, p);
            mask &= mask - 1;
        }
    }
}

impl Put for Tally {
    #[inline(always)]
    fn put(&mut self, x: u16, y: u16, t: i64, p: u8) {
        Tally::put(self, x, y, t, p);
    }
    #[inline(always)]
    fn put_mask(&mut self, base: u32, mask: u32, y: u16, t: i64, p: u8) {
        Tally::put_mask(self, base, mask, y, t, p);
    }
}

/// Drops every event (resynchronising a decoder, see `prophesee::par`).
pub(crate) struct Discard;

impl Put for Discard {
    #[inline(always)]
    fn put(&mut self, _: u16, _: u16, _: i64, _: u8) {}
    #[inline(always)]
    fn put_mask(&mut self, _: u32, _: u32, _: u16, _: i64, _: u8) {}
}

impl Put for Spare<'_> {
    /// Append one event. Panics (a bug, not bad input) past the reserved room.
    #[inline(always)]
    fn put(&mut self, x: u16, y: u16, t: i64, p: u8) {
        let n = self.n;
        self.x[n].write(x);
        self.y[n].write(y);
        self.t[n].write(t);
        self.p[n].write(p);
        self.n = n + 1;
    }
}

/// Run `f` with room for `cap` more events in `out`, then commit what it wrote.
#[inline(always)]
pub(crate) fn with_spare<R>(
    out: &mut Events,
    cap: usize,
    f: impl FnOnce(&mut Spare<'_>) -> R,
) -> R {
    super::raw::reserve(out, cap);
    let (r, n) = {
        let mut s = Spare {
            x: &mut out.x.spare_capacity_mut()[..cap],
            y: &mut out.y.spare_capacity_mut()[..cap],
            t: &mut out.t.spare_capacity_mut()[..cap],
            p: &mut out.p.spare_capacity_mut()[..cap],
            n: 0,
        };
        let r = f(&mut s);
        (r, s.n)
    };
    // SAFETY: `Spare::put` wrote elements `0..n` of the spare capacity of all four vectors
    // (each write is bounds-checked against `cap`, which `reserve` guaranteed), so the
    // first `len + n` elements of each vector are initialised.
    unsafe {
        out.x.set_len(out.x.len() + n);
        out.y.set_len(out.y.len() + n);
        out.t.set_len(out.t.len() + n);
        out.p.set_len(out.p.len() + n);
    }
    r
}
