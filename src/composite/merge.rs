//! The hot loop of the compositor: one merge pass over decided background events and the
//! held snow events, with per-pixel state arrays and branch-free output writes.

use super::presence::{SnowTrack, NO_PAIR};
use super::rules::{ThinningStream, INVERT, KEEP};
use super::{Composited, Counts, LABEL_BACKGROUND, LABEL_SNOW};
use crate::events::Events;

/// Per-pixel state and per-pixel rules.
#[derive(Debug)]
pub(super) struct PixelState {
    pub width: usize,
    pub w: i64,
    pub refractory: i64,
    /// [`KEEP`] / [`INVERT`] per pixel (contrast rule and physical polarity, precomputed).
    pub flags: Vec<u8>,
    /// Haze-thinning keep probability per pixel (empty when thinning is off).
    pub keep: Vec<f64>,
    pub thin: Option<ThinningStream>,
    /// Largest end of the occluded intervals applied so far, relative to `origin` and
    /// clamped below at `i32::MIN` (an end that far back is before every event to come).
    /// Half the size of absolute times, so the table stays in cache.
    pub occ_end: Vec<i32>,
    /// Time origin of `occ_end`, set at the first background event, moved forward by
    /// [`REBASE_AFTER`] steps.
    pub origin: Option<i64>,
    /// One bit per pixel, set when an interval is applied there and cleared when a
    /// background event finds it expired: a clear bit means `occ_end < t` of every event
    /// still to come, so most events never touch `occ_end` (the bitmap stays in L1/L2).
    pub active: Vec<u64>,
    /// Last surviving snow time per pixel and polarity (refractory filter).
    pub refr_last: Vec<i64>,
}

/// Largest window accepted (`w`, `m`): keeps relative ends inside `i32`.
pub const MAX_WINDOW_US: i64 = 1 << 29;
/// Move the origin when the background is this far past it.
const REBASE_AFTER: i64 = 1 << 30;

#[inline(always)]
fn rel(v: i64, origin: i64) -> i32 {
    v.saturating_sub(origin)
        .clamp(i32::MIN as i64, i32::MAX as i64) as i32
}

/// Global snow indices: next window interval to apply, next ON..OFF interval, next to emit.
#[derive(Debug, Default, Clone, Copy)]
pub(super) struct Cursor {
    pub window: u64,
    pub pair: u64,
    pub emit: u64,
}

/// Mutable output slices, pre-sized; events are written at `k` and `k` advances on keep.
struct Out<'a> {
    x: &'a mut [u16],
    y: &'a mut [u16],
    t: &'a mut [i64],
    p: &'a mut [u8],
    l: &'a mut [u8],
}

impl Out<'_> {
    #[inline(always)]
    fn put(&mut self, k: usize, x: u16, y: u16, t: i64, p: u8, l: u8) {
        self.x[k] = x;
        self.y[k] = y;
        self.t[k] = t;
        self.p[k] = p;
        self.l[k] = l;
    }
}

/// Grow the output by `extra` slots; returns the previous length.
fn grow(out: &mut Composited, extra: usize) -> usize {
    let n = out.labels.len();
    let m = n + extra;
    out.events.x.resize(m, 0);
    out.events.y.resize(m, 0);
    out.events.t.resize(m, 0);
    out.events.p.resize(m, 0);
    out.labels.resize(m, 0);
    n
}

fn truncate(out: &mut Composited, k: usize) {
    out.events.x.truncate(k);
    out.events.y.truncate(k);
    out.events.t.truncate(k);
    out.events.p.truncate(k);
    out.labels.truncate(k);
}

fn slices(out: &mut Composited) -> Out<'_> {
    Out {
        x: &mut out.events.x,
        y: &mut out.events.y,
        t: &mut out.events.t,
        p: &mut out.events.p,
        l: &mut out.labels,
    }
}

impl PixelState {
    /// Refractory filter, contrast rule and polarity of held snow event `i`, written at `k`.
    #[inline(always)]
    fn emit_snow(
        &mut self,
        tr: &SnowTrack,
        i: usize,
        o: &mut Out<'_>,
        k: usize,
        c: &mut Counts,
    ) -> usize {
        let (x, y, t, p) = (tr.x[i], tr.y[i], tr.t[i], tr.p[i]);
        let px = y as usize * self.width + x as usize;
        if self.refractory > 0 {
            let slot = &mut self.refr_last[2 * px + (p & 1) as usize];
            if *slot != i64::MIN && t.saturating_sub(*slot) < self.refractory {
                c.snow_refractory += 1;
                c.snow_dropped += 1;
                return k;
            }
            *slot = t;
        }
        let f = self.flags[px];
        let keep = f & KEEP != 0;
        let inv = (f & INVERT != 0) as u8;
        o.put(k, x, y, t, p ^ inv, LABEL_SNOW);
        c.snow_kept += keep as u64;
        c.snow_dropped += !keep as u64;
        k + keep as usize
    }

    /// Move the origin of `occ_end` from `old` to `new` (`new > old`).
    #[cold]
    fn rebase(&mut self, old: i64, new: i64) {
        let d = new - old;
        for v in &mut self.occ_end {
            *v = rel(*v as i64, d);
        }
    }

    /// Emit held snow events from `cur.emit` while their time is `< limit` (all when
    /// `limit == i64::MAX`).
    pub fn emit_snow_before(
        &mut self,
        tr: &SnowTrack,
        cur: &mut Cursor,
        limit: i64,
        out: &mut Composited,
        c: &mut Counts,
    ) {
        let base = tr.base();
        let mut ic = (cur.emit - base) as usize;
        let n = tr.len();
        let stop = if limit == i64::MAX {
            n
        } else {
            ic + tr.t[ic..].partition_point(|&t| t < limit)
        };
        let mut k = grow(out, stop - ic);
        let mut o = slices(out);
        while ic < stop {
            k = self.emit_snow(tr, ic, &mut o, k, c);
            ic += 1;
        }
        truncate(out, k);
        cur.emit = base + ic as u64;
    }

    /// Merge the decided background events `bg[range]` (global index `index0 + i`) with
    /// the snow events before each of them.
    #[allow(clippy::too_many_arguments)]
    pub fn merge_range(
        &mut self,
        tr: &SnowTrack,
        cur: &mut Cursor,
        bg: &Events,
        range: std::ops::Range<usize>,
        index0: u64,
        out: &mut Composited,
        c: &mut Counts,
    ) {
        match self.thin {
            None => self.merge::<false>(tr, cur, bg, range, index0, out, c),
            Some(_) => self.merge::<true>(tr, cur, bg, range, index0, out, c),
        }
    }

    #[allow(clippy::too_many_arguments)]
    #[inline(never)]
    fn merge<const THIN: bool>(
        &mut self,
        tr: &SnowTrack,
        cur: &mut Cursor,
        bg: &Events,
        range: std::ops::Range<usize>,
        index0: u64,
        out: &mut Composited,
        c: &mut Counts,
    ) {
        let base = tr.base();
        let n = tr.len();
        let mut cs = Cursors {
            window: (cur.window - base) as usize,
            pair: (cur.pair - base) as usize,
            emit: (cur.emit - base) as usize,
        };
        let width = self.width;
        let thin = self.thin;
        let total = range.len() as u64;
        let (mut occluded, mut thinned) = (0u64, 0u64);
        let mut k = grow(out, range.len() + (n - cs.emit));
        let mut o = slices(out);
        let (bx, by, bt, bp) = (&bg.x[..], &bg.y[..], &bg.t[..], &bg.p[..]);
        let mut origin = match (self.origin, range.clone().next()) {
            (Some(o), _) => o,
            (None, Some(i0)) => bt[i0],
            (None, None) => 0,
        };
        let mut next = cs.trigger(tr, self.w);
        for i in range {
            let tb = bt[i];
            if tb - origin > REBASE_AFTER {
                self.rebase(origin, tb);
                origin = tb;
            }
            if tb >= next {
                self.advance(tr, &mut cs, tb, origin, &mut o, &mut k, c);
                next = cs.trigger(tr, self.w);
            }
            let px = by[i] as usize * width + bx[i] as usize;
            let word = &mut self.active[px >> 6];
            let bit = (*word >> (px & 63)) & 1 != 0;
            // Branch-free: with a clear bit read the (hot) slot 0 and ignore it.
            let e = self.occ_end[if bit { px } else { 0 }];
            let visible = !bit || e < (tb - origin) as i32;
            *word &= !(((bit & visible) as u64) << (px & 63));
            occluded += !visible as u64;
            let mut keep = visible;
            if THIN {
                if let Some(th) = &thin {
                    let pass = th.uniform(index0 + i as u64) < self.keep[px];
                    thinned += (visible && !pass) as u64;
                    keep &= pass;
                }
            }
            o.put(k, bx[i], by[i], tb, bp[i], LABEL_BACKGROUND);
            k += keep as usize;
        }
        truncate(out, k);
        if total > 0 {
            self.origin = Some(origin);
        }
        cur.window = base + cs.window as u64;
        cur.pair = base + cs.pair as u64;
        cur.emit = base + cs.emit as u64;
        c.background_dropped += occluded + thinned;
        c.background_thinned += thinned;
        c.background_kept += total - occluded - thinned;
    }

    /// Move the snow cursors up to background time `tb`: emit the snow before `tb`, apply
    /// the windows that start by `tb` and the ON..OFF intervals that start by `tb`.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn advance(
        &mut self,
        tr: &SnowTrack,
        cs: &mut Cursors,
        tb: i64,
        origin: i64,
        o: &mut Out<'_>,
        k: &mut usize,
        c: &mut Counts,
    ) {
        let n = tr.len();
        let (w, width) = (self.w, self.width);
        let (sx, sy, st, spe) = (&tr.x[..], &tr.y[..], &tr.t[..], &tr.pair_end[..]);
        while cs.emit < n && st[cs.emit] < tb {
            *k = self.emit_snow(tr, cs.emit, o, *k, c);
            cs.emit += 1;
        }
        let reach = tb.saturating_add(w);
        while cs.window < n && st[cs.window] <= reach {
            let j = cs.window;
            let px = sy[j] as usize * width + sx[j] as usize;
            let e = rel(st[j].saturating_add(w), origin);
            let slot = &mut self.occ_end[px];
            *slot = (*slot).max(e);
            self.active[px >> 6] |= 1 << (px & 63);
            cs.window += 1;
        }
        while cs.pair < n && st[cs.pair] <= tb {
            let j = cs.pair;
            if spe[j] != NO_PAIR {
                let px = sy[j] as usize * width + sx[j] as usize;
                let slot = &mut self.occ_end[px];
                *slot = (*slot).max(rel(spe[j], origin));
                self.active[px >> 6] |= 1 << (px & 63);
            }
            cs.pair += 1;
        }
    }
}

/// Local (held-buffer) positions of the three snow cursors.
struct Cursors {
    window: usize,
    pair: usize,
    emit: usize,
}

impl Cursors {
    /// Earliest background time at which one of the cursors moves.
    #[inline(always)]
    fn trigger(&self, tr: &SnowTrack, w: i64) -> i64 {
        let st = &tr.t[..];
        let at = |i: usize, f: fn(i64, i64) -> i64| st.get(i).map_or(i64::MAX, |&t| f(t, w));
        let a = at(self.window, |t, w| t.saturating_sub(w));
        let b = at(self.pair, |t, _| t);
        let c = at(self.emit, |t, _| t.saturating_add(1));
        a.min(b).min(c)
    }
}
