//! The hot loop of the compositor: one merge pass over decided background events and the
//! held snow events, with per-pixel state arrays and branch-free output writes.

use super::presence::SnowTrack;
use super::rules::{ThinningStream, INVERT, KEEP};
use super::{Composited, Counts, LABEL_BACKGROUND, LABEL_SNOW};
use crate::events::Events;
use std::mem::MaybeUninit;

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

/// Global snow indices: next occluded interval to apply, next event to emit.
#[derive(Debug, Default, Clone, Copy)]
pub(super) struct Cursor {
    pub apply: u64,
    pub emit: u64,
}

/// Output columns being appended to: every event is written at slot `k` and `k` advances
/// when it is kept (branch-free). The columns are the vectors' spare capacity, so nothing
/// is zero-filled first; slots `0..k` are always written.
struct Out<'a> {
    x: &'a mut [MaybeUninit<u16>],
    y: &'a mut [MaybeUninit<u16>],
    t: &'a mut [MaybeUninit<i64>],
    p: &'a mut [MaybeUninit<u8>],
    l: &'a mut [MaybeUninit<u8>],
    k: usize,
}

impl Out<'_> {
    #[inline(always)]
    fn put(&mut self, x: u16, y: u16, t: i64, p: u8, l: u8, keep: bool) {
        let k = self.k;
        self.x[k].write(x);
        self.y[k].write(y);
        self.t[k].write(t);
        self.p[k].write(p);
        self.l[k].write(l);
        self.k = k + keep as usize;
    }
}

/// Run `f` with room for `extra` more events at the end of `out`; what it puts is appended.
fn append<R>(out: &mut Composited, extra: usize, f: impl FnOnce(&mut Out<'_>) -> R) -> R {
    let ev = &mut out.events;
    ev.x.reserve(extra);
    ev.y.reserve(extra);
    ev.t.reserve(extra);
    ev.p.reserve(extra);
    out.labels.reserve(extra);
    let n = ev.t.len();
    debug_assert!(ev.x.len() == n && ev.y.len() == n && ev.p.len() == n);
    debug_assert!(out.labels.len() == n);
    let mut o = Out {
        x: &mut ev.x.spare_capacity_mut()[..extra],
        y: &mut ev.y.spare_capacity_mut()[..extra],
        t: &mut ev.t.spare_capacity_mut()[..extra],
        p: &mut ev.p.spare_capacity_mut()[..extra],
        l: &mut out.labels.spare_capacity_mut()[..extra],
        k: 0,
    };
    let r = f(&mut o);
    let k = o.k;
    // SAFETY: `Out::put` writes slot `k` of all five columns before `k` can advance past
    // it, so slots `0..k` of each column's spare capacity are initialised, and `k <= extra`
    // (slot indices are bounds-checked against the `extra`-long slices), within the
    // capacity reserved above.
    unsafe {
        ev.x.set_len(ev.x.len() + k);
        ev.y.set_len(ev.y.len() + k);
        ev.t.set_len(ev.t.len() + k);
        ev.p.set_len(ev.p.len() + k);
        out.labels.set_len(out.labels.len() + k);
    }
    r
}

impl PixelState {
    /// Back to the initial state (no interval applied, no snow seen).
    pub fn reset(&mut self) {
        self.occ_end.fill(i32::MIN);
        self.origin = None;
        self.active.fill(0);
        self.refr_last.fill(i64::MIN);
    }

    /// Refractory filter, contrast rule and polarity of held snow event `i`.
    #[inline(always)]
    fn emit_snow(&mut self, tr: &SnowTrack, i: usize, o: &mut Out<'_>, c: &mut Counts) {
        let (x, y, t, p) = (tr.x[i], tr.y[i], tr.t[i], tr.p[i]);
        let px = y as usize * self.width + x as usize;
        if self.refractory > 0 {
            let slot = &mut self.refr_last[2 * px + (p & 1) as usize];
            if *slot != i64::MIN && t.saturating_sub(*slot) < self.refractory {
                c.snow_refractory += 1;
                c.snow_dropped += 1;
                return;
            }
            *slot = t;
        }
        let f = self.flags[px];
        let keep = f & KEEP != 0;
        let inv = (f & INVERT != 0) as u8;
        o.put(x, y, t, p ^ inv, LABEL_SNOW, keep);
        c.snow_kept += keep as u64;
        c.snow_dropped += !keep as u64;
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
        let start = (cur.emit - base) as usize;
        let stop = start + tr.t[start..].partition_point(|&t| t < limit);
        append(out, stop - start, |o| {
            for i in start..stop {
                self.emit_snow(tr, i, o, c);
            }
        });
        cur.emit = base + stop as u64;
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
        let Some(&t_last) = range.clone().last().map(|i| &bg.t[i]) else {
            return;
        };
        let base = tr.base();
        let emit = (cur.emit - base) as usize;
        // Snow emitted here comes before some background event of the range.
        let n_snow = tr.t[emit..].partition_point(|&t| t < t_last);
        let extra = range.len() + n_snow;
        append(out, extra, |o| match self.thin {
            None => self.merge::<false>(tr, cur, bg, range, index0, o, c),
            Some(_) => self.merge::<true>(tr, cur, bg, range, index0, o, c),
        });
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
        o: &mut Out<'_>,
        c: &mut Counts,
    ) {
        let base = tr.base();
        let mut cs = Cursors {
            apply: (cur.apply - base) as usize,
            emit: (cur.emit - base) as usize,
        };
        let width = self.width;
        let thin = self.thin;
        let total = range.len() as u64;
        let (mut occluded, mut thinned) = (0u64, 0u64);
        let (bx, by, bt, bp) = (&bg.x[..], &bg.y[..], &bg.t[..], &bg.p[..]);
        let mut origin = match self.origin {
            Some(o) => o,
            None => bt[range.start],
        };
        let mut next = cs.trigger(tr, self.w);
        for i in range {
            let tb = bt[i];
            if tb - origin > REBASE_AFTER {
                self.rebase(origin, tb);
                origin = tb;
            }
            if tb >= next {
                self.advance(tr, &mut cs, tb, origin, o, c);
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
            o.put(bx[i], by[i], tb, bp[i], LABEL_BACKGROUND, keep);
        }
        self.origin = Some(origin);
        cur.apply = base + cs.apply as u64;
        cur.emit = base + cs.emit as u64;
        c.background_dropped += occluded + thinned;
        c.background_thinned += thinned;
        c.background_kept += total - occluded - thinned;
    }

    /// Move the snow cursors up to background time `tb`: emit the snow before `tb` and
    /// apply the occluded intervals `[t - w, end]` that start by `tb`.
    #[inline(always)]
    fn advance(
        &mut self,
        tr: &SnowTrack,
        cs: &mut Cursors,
        tb: i64,
        origin: i64,
        o: &mut Out<'_>,
        c: &mut Counts,
    ) {
        let n = tr.len();
        let width = self.width;
        let (sx, sy, st, se) = (&tr.x[..], &tr.y[..], &tr.t[..], &tr.end[..]);
        while cs.emit < n && st[cs.emit] < tb {
            self.emit_snow(tr, cs.emit, o, c);
            cs.emit += 1;
        }
        let reach = tb.saturating_add(self.w);
        while cs.apply < n && st[cs.apply] <= reach {
            let j = cs.apply;
            let px = sy[j] as usize * width + sx[j] as usize;
            let slot = &mut self.occ_end[px];
            *slot = (*slot).max(rel(se[j], origin));
            self.active[px >> 6] |= 1 << (px & 63);
            cs.apply += 1;
        }
    }
}

/// Local (held-buffer) positions of the two snow cursors.
struct Cursors {
    apply: usize,
    emit: usize,
}

impl Cursors {
    /// Earliest background time at which one of the cursors moves.
    #[inline(always)]
    fn trigger(&self, tr: &SnowTrack, w: i64) -> i64 {
        let st = &tr.t[..];
        let a = st
            .get(self.apply)
            .map_or(i64::MAX, |&t| t.saturating_sub(w));
        let e = st.get(self.emit).map_or(i64::MAX, |&t| t.saturating_add(1));
        a.min(e)
    }
}
