//! The hot loops of the compositor, per block of at most [`BLOCK`] decided background
//! events: (1) the refractory and contrast rules for the snow events that come before the
//! block's last background event (they do not depend on the background); (2) one loop that
//! decides every background event of the block against the per-pixel state, applying the
//! snow intervals that start by its time (one cursor), and writes it to the output after
//! the kept snow events before it, by (time, background first). The loops are short and
//! branch-light, and the block's data stays in cache between them.

use super::prefetch::{prefetch, Ahead};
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
    /// Scratch of one block: held positions of the kept snow events and their polarity.
    pub kept_snow: Vec<u32>,
    pub kept_snow_p: Vec<u8>,
    /// Write output times with non-temporal stores (see [`Out`]): set for a large
    /// in-memory output, which is not read again soon.
    pub streaming_stores: bool,
}

/// Background events decided per block (offsets in a block fit `u16`).
pub const BLOCK: usize = 1 << 14;

/// Largest window accepted (`w`, `m`): keeps relative ends inside `i32`.
pub const MAX_WINDOW_US: i64 = 1 << 29;
/// Move the origin (before applying intervals) when the background is this far past it:
/// an applied end is at most `t + w + max(w, m) <= t + 2^30` for a background time `t`, so
/// relative ends stay within `i32::MAX` and are exact.
const REBASE_AFTER: i64 = (1 << 30) - 1;

#[inline(always)]
fn rel(v: i64, origin: i64) -> i32 {
    v.saturating_sub(origin)
        .clamp(i32::MIN as i64, i32::MAX as i64) as i32
}

/// Move the origin of relative ends forward by `d > 0`.
#[cold]
fn rebase(occ_end: &mut [i32], d: i64) {
    for v in occ_end {
        *v = rel(*v as i64, d);
    }
}

/// Global snow indices: next occluded interval to apply, next event to emit.
#[derive(Debug, Default, Clone, Copy)]
pub(super) struct Cursor {
    pub apply: u64,
    pub emit: u64,
}

/// Output columns being appended to: every event is written at slot `k` and `k` advances
/// when it is kept (branch-free). The columns are the vectors' spare capacity, so nothing
/// is zero-filled first; slots `0..k` are always written. With `nt`, the times (8 of the
/// 14 bytes per event) are written with non-temporal stores, which skip reading each
/// output cache line from memory before writing it (an output of hundreds of MB is not
/// in cache): 15-20 % faster on the 20 M + 4 M event bench.
struct Out<'a> {
    nt: bool,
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
        #[cfg(target_arch = "x86_64")]
        if self.nt {
            let slot: *mut MaybeUninit<i64> = &mut self.t[k];
            // SAFETY: `slot` is a valid, 8-byte aligned slot of the spare capacity
            // (bounds-checked above); `append` fences the non-temporal stores before
            // the vectors' lengths are set.
            unsafe { std::arch::x86_64::_mm_stream_si64(slot.cast(), t) };
        } else {
            self.t[k].write(t);
        }
        #[cfg(not(target_arch = "x86_64"))]
        self.t[k].write(t);
        self.p[k].write(p);
        self.l[k].write(l);
        self.k = k + keep as usize;
    }
}

/// Run `f` with room for `extra` more events at the end of `out`; what it puts is appended.
fn append<R>(out: &mut Composited, extra: usize, nt: bool, f: impl FnOnce(&mut Out<'_>) -> R) -> R {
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
        nt,
        x: &mut ev.x.spare_capacity_mut()[..extra],
        y: &mut ev.y.spare_capacity_mut()[..extra],
        t: &mut ev.t.spare_capacity_mut()[..extra],
        p: &mut ev.p.spare_capacity_mut()[..extra],
        l: &mut out.labels.spare_capacity_mut()[..extra],
        k: 0,
    };
    let r = f(&mut o);
    #[cfg(target_arch = "x86_64")]
    if nt {
        // SAFETY: SSE is part of x86_64; orders the non-temporal stores before what
        // follows (other threads may read the output after it is handed over).
        unsafe { std::arch::x86_64::_mm_sfence() };
    }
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
        self.snow_rules(tr, cur, limit, c);
        let (ks, kp) = (&self.kept_snow, &self.kept_snow_p);
        append(out, ks.len(), self.streaming_stores, |o| {
            for (&j, &p) in ks.iter().zip(kp) {
                let j = j as usize;
                o.put(tr.x[j], tr.y[j], tr.t[j], p, LABEL_SNOW, true);
            }
        });
    }

    /// Refractory filter, contrast rule and polarity of the held snow events from
    /// `cur.emit` with time `< limit`: the kept ones go to `kept_snow` / `kept_snow_p`.
    fn snow_rules(&mut self, tr: &SnowTrack, cur: &mut Cursor, limit: i64, c: &mut Counts) {
        let base = tr.base();
        let start = (cur.emit - base) as usize;
        let stop = start + tr.t[start..].partition_point(|&t| t < limit);
        cur.emit = base + stop as u64;
        self.kept_snow.clear();
        self.kept_snow_p.clear();
        let n = stop - start;
        self.kept_snow.resize(n, 0);
        self.kept_snow_p.resize(n, 0);
        let (mut k, mut refractory) = (0usize, 0u64);
        let width = self.width;
        for j in start..stop {
            let (x, y, t, p) = (tr.x[j], tr.y[j], tr.t[j], tr.p[j]);
            let px = y as usize * width + x as usize;
            if self.refractory > 0 {
                let slot = &mut self.refr_last[2 * px + (p & 1) as usize];
                if *slot != i64::MIN && t.saturating_sub(*slot) < self.refractory {
                    refractory += 1;
                    continue;
                }
                *slot = t;
            }
            let f = self.flags[px];
            self.kept_snow[k] = j as u32;
            self.kept_snow_p[k] = p ^ ((f & INVERT != 0) as u8);
            k += (f & KEEP != 0) as usize;
        }
        self.kept_snow.truncate(k);
        self.kept_snow_p.truncate(k);
        c.snow_kept += k as u64;
        c.snow_dropped += (n - k) as u64;
        c.snow_refractory += refractory;
    }

    /// Apply the occluded intervals of the held snow events from `cur.apply` while their
    /// time is `<= reach`, before any background event is decided (an output window's
    /// skipped start, see `Compositor::set_output_window`): their ends must be final
    /// (`reach < t_last - m`), and the first background event decided, at `t >= reach`,
    /// would have applied them all itself (those starting by `t + w`), so its state is the
    /// same. `origin` is the time origin of the relative ends if none is set yet.
    pub fn apply_before(&mut self, tr: &SnowTrack, cur: &mut Cursor, reach: i64, origin: i64) {
        let origin = *self.origin.get_or_insert(origin);
        let base = tr.base();
        let (sx, sy, st, se) = (&tr.x[..], &tr.y[..], &tr.t[..], &tr.end[..]);
        let mut apply = (cur.apply - base) as usize;
        while apply < st.len() && st[apply] <= reach {
            let px = sy[apply] as usize * self.width + sx[apply] as usize;
            let slot = &mut self.occ_end[px];
            *slot = (*slot).max(rel(se[apply], origin));
            self.active[px >> 6] |= 1 << (px & 63);
            apply += 1;
        }
        cur.apply = base + apply as u64;
    }

    /// Merge the decided background events `bg[range]` (global index `index0 + i`) with
    /// the snow events before each of them, block by block.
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
        for start in range.clone().step_by(BLOCK) {
            let r = start..(start + BLOCK).min(range.end);
            // The snow rules do not depend on the background: the kept snow events before
            // the block's last background event are known first, and the decide loop
            // writes both into the output in order.
            self.snow_rules(tr, cur, bg.t[r.end - 1], c);
            let ks = std::mem::take(&mut self.kept_snow);
            let kp = std::mem::take(&mut self.kept_snow_p);
            let nt = self.streaming_stores;
            append(out, r.len() + ks.len(), nt, |o| match self.thin {
                None => self.decide::<false>(tr, cur, bg, r.clone(), index0, c, (&ks, &kp), o),
                Some(_) => self.decide::<true>(tr, cur, bg, r.clone(), index0, c, (&ks, &kp), o),
            });
            self.kept_snow = ks;
            self.kept_snow_p = kp;
        }
    }

    /// Decide the background events `bg[range]` (at most [`BLOCK`]): apply the snow
    /// intervals that start by each one's time, keep it iff its pixel's largest end is
    /// before it (and, with thinning, its uniform is below the keep probability). Each
    /// goes to the output (branch-free: written, and the slot advances if kept) after the
    /// kept snow events `snow` (held positions, output polarities) that are before it.
    #[inline(never)]
    #[allow(clippy::too_many_arguments)]
    fn decide<const THIN: bool>(
        &mut self,
        tr: &SnowTrack,
        cur: &mut Cursor,
        bg: &Events,
        range: std::ops::Range<usize>,
        index0: u64,
        c: &mut Counts,
        snow: (&[u32], &[u8]),
        o: &mut Out<'_>,
    ) {
        let base = tr.base();
        let n = tr.len();
        let (sx, sy, st, se) = (&tr.x[..], &tr.y[..], &tr.t[..], &tr.end[..]);
        let mut apply = (cur.apply - base) as usize;
        let (width, w) = (self.width, self.w);
        let thin = self.thin;
        let total = range.len();
        let (mut occluded, mut thinned) = (0u64, 0u64);
        let r0 = range.start;
        let (bx, by, bt, bp) = (
            &bg.x[range.clone()],
            &bg.y[range.clone()],
            &bg.t[range.clone()],
            &bg.p[range.clone()],
        );
        // The next block's input, fetched into L2 while this one is decided, so its first
        // pass (the input check) does not wait for memory.
        let ahead = Ahead::of(bg, range.end..range.end + total);
        let mut origin = self.origin.unwrap_or(bt[0]);
        let (ks, kp) = snow;
        let mut b = 0usize;
        let snow_t = |b: usize| ks.get(b).map_or(i64::MAX, |&j| st[j as usize]);
        let mut next_snow = snow_t(0);
        let occ_end = &mut self.occ_end[..];
        let active = &mut self.active[..];
        let start_of = |j: usize| st.get(j).map_or(i64::MAX, |&t| t.saturating_sub(w));
        let mut next = start_of(apply);
        for i in 0..total {
            ahead.touch(i);
            let tb = bt[i];
            if tb >= next {
                if tb - origin > REBASE_AFTER {
                    rebase(occ_end, tb - origin);
                    origin = tb;
                }
                let reach = tb.saturating_add(w);
                while apply < n && st[apply] <= reach {
                    // The end table is larger than L1: fetch the slot of a later interval
                    // now, so its miss overlaps this one.
                    if let (Some(&ax), Some(&ay)) = (sx.get(apply + 8), sy.get(apply + 8)) {
                        if let Some(slot) = occ_end.get(ay as usize * width + ax as usize) {
                            prefetch(slot);
                        }
                    }
                    let px = sy[apply] as usize * width + sx[apply] as usize;
                    let slot = &mut occ_end[px];
                    *slot = (*slot).max(rel(se[apply], origin));
                    active[px >> 6] |= 1 << (px & 63);
                    apply += 1;
                }
                next = start_of(apply);
            }
            let px = by[i] as usize * width + bx[i] as usize;
            let word = &mut active[px >> 6];
            let bit = (*word >> (px & 63)) & 1 != 0;
            // Branch-free: with a clear bit read the (hot) slot 0 and ignore it.
            let e = occ_end[if bit { px } else { 0 }];
            let visible = !bit || (e as i64) < tb - origin;
            *word &= !(((bit & visible) as u64) << (px & 63));
            occluded += !visible as u64;
            let mut keep = visible;
            if THIN {
                if let Some(th) = &thin {
                    let pass = th.uniform(index0 + (r0 + i) as u64) < self.keep[px];
                    thinned += (visible && !pass) as u64;
                    keep &= pass;
                }
            }
            if tb > next_snow {
                // Kept snow strictly before this event (background first at equal times).
                while b < ks.len() && st[ks[b] as usize] < tb {
                    let j = ks[b] as usize;
                    o.put(sx[j], sy[j], st[j], kp[b], LABEL_SNOW, true);
                    b += 1;
                }
                next_snow = snow_t(b);
            }
            o.put(bx[i], by[i], tb, bp[i], LABEL_BACKGROUND, keep);
        }
        // The kept snow is before the block's last event, so none is left; stay exact
        // anyway.
        for (&j, &p) in ks[b..].iter().zip(&kp[b..]) {
            let j = j as usize;
            o.put(sx[j], sy[j], st[j], p, LABEL_SNOW, true);
        }
        self.origin = Some(origin);
        cur.apply = base + apply as u64;
        c.background_dropped += occluded + thinned;
        c.background_thinned += thinned;
        c.background_kept += total as u64 - occluded - thinned;
    }
}
