//! Presence intervals (spec/compositing.md §4): where and when snow occludes the background.
//! One function family serves both the event rules and the image side (the coverage matte):
//! [`SnowTrack`] finds the ON..OFF intervals as snow events arrive, and
//! [`window_interval`] / [`pair_interval`] give the two kinds of interval of one event.
//!
//! For one snow event at `t` the union of its window `[t - w, t + w]` and its ON..OFF
//! interval `[t, t_off]` (when it opens one) is the single interval
//! `[t - w, max(t + w, t_off)]` ([`event_interval`]): the window contains `t`.

use super::prefetch::{prefetch, Ahead};
use crate::events::pages::advise_huge;
use crate::events::{Events, Micros, SensorSize};

/// Marker for "no event" in global-index fields.
pub const NONE: u64 = u64::MAX;
/// Marker for "this event opens no ON..OFF interval".
pub const NO_PAIR: i64 = i64::MIN;

/// Parameters of the presence rules.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PresenceParams {
    /// `w`: every snow event occludes `[t - w, t + w]`.
    pub overlap_window: Micros,
    /// `m`: longest ON..OFF occlusion.
    pub max_occlusion: Micros,
}

impl Default for PresenceParams {
    fn default() -> Self {
        Self {
            overlap_window: Micros(500),
            max_occlusion: Micros(10_000),
        }
    }
}

impl PresenceParams {
    /// The look-ahead `L = max(w, m)`: a decision depends only on events within `L`.
    pub fn look_ahead(&self) -> Micros {
        Micros(self.overlap_window.0.max(self.max_occlusion.0))
    }
}

/// The window interval `[t - w, t + w]` of a snow event.
#[inline]
pub fn window_interval(t: i64, w: i64) -> (i64, i64) {
    (t.saturating_sub(w), t.saturating_add(w))
}

/// The ON..OFF interval `[t_on, t_off]` an ON event opens, if it opens one.
#[inline]
pub fn pair_interval(t_on: i64, pair_end: i64) -> Option<(i64, i64)> {
    (pair_end != NO_PAIR).then_some((t_on, pair_end))
}

/// Union of the window and ON..OFF intervals of one event (a single closed interval).
#[inline]
pub fn event_interval(t: i64, pair_end: i64, w: i64) -> (i64, i64) {
    let (a, b) = window_interval(t, w);
    (a, b.max(pair_end))
}

/// Placed snow events, each with the end of its occluded interval.
///
/// The union of an event's window `[t - w, t + w]` and of the ON..OFF interval `[t, t_off]`
/// it opens (when it opens one) is the single interval `[t - w, max(t + w, t_off)]`
/// ([`event_interval`]), so one end per event is stored. Events are appended in stream
/// order with [`SnowTrack::push`]; the pairing is causal (an OFF looks back at most `m`),
/// so the end of an event is final once the stream has been seen past `t + m`. Events are addressed by their global index in the stream; a prefix can be
/// dropped with [`SnowTrack::evict_before`] to bound memory.
#[derive(Debug, Clone)]
pub struct SnowTrack {
    width: usize,
    m: i64,
    w: i64,
    /// Per pixel: global indices of the latest and of the first ON since the pixel's
    /// previous OFF (`[NONE, NONE]` when none), side by side in one cache line.
    pending: Vec<[u64; 2]>,
    base: u64,
    pub(crate) x: Vec<u16>,
    pub(crate) y: Vec<u16>,
    pub(crate) t: Vec<i64>,
    pub(crate) p: Vec<u8>,
    /// For an ON: distance (in events) back to the previous ON since the last OFF at its
    /// pixel, 0 if none (or if it was evicted: then it is older than any OFF to come - m).
    prev: Vec<u32>,
    /// `max(t + w, t_off)`: the occluded interval of the event is `[t - w, end]`.
    pub(crate) end: Vec<i64>,
}

/// Most snow events a [`SnowTrack`] holds at once (ON chains are 32-bit distances).
pub const MAX_HELD: usize = u32::MAX as usize;

impl SnowTrack {
    pub fn new(size: SensorSize, params: PresenceParams, capacity: usize) -> Self {
        Self {
            width: size.width as usize,
            m: params.max_occlusion.0,
            w: params.overlap_window.0,
            pending: vec![[NONE; 2]; size.pixels()],
            base: 0,
            x: Vec::with_capacity(capacity),
            y: Vec::with_capacity(capacity),
            t: Vec::with_capacity(capacity),
            p: Vec::with_capacity(capacity),
            prev: Vec::with_capacity(capacity),
            end: Vec::with_capacity(capacity),
        }
    }

    /// Forget every event (back to the state of [`SnowTrack::new`], capacity kept).
    pub fn reset(&mut self) {
        self.pending.fill([NONE; 2]);
        self.base = 0;
        self.x.clear();
        self.y.clear();
        self.t.clear();
        self.p.clear();
        self.prev.clear();
        self.end.clear();
    }

    /// Global index of the first event still held.
    pub fn base(&self) -> u64 {
        self.base
    }

    /// Global index one past the last event pushed.
    pub fn end(&self) -> u64 {
        self.base + self.t.len() as u64
    }

    /// Append one event (inside the sensor, in stream order) and pair it if it is an OFF.
    #[inline]
    pub fn push(&mut self, x: u16, y: u16, t: i64, p: u8) {
        self.x.push(x);
        self.y.push(y);
        self.t.push(t);
        self.p.push(p);
        self.prev.push(0);
        self.end.push(t.saturating_add(self.w));
        let i = self.t.len() - 1;
        self.pairing().pair(i);
    }

    /// Append a whole batch (events inside the sensor, in stream order). The batch is
    /// copied and paired in pieces small enough to stay in cache, so each input byte is
    /// read from memory once.
    pub fn extend(&mut self, ev: &Events) {
        self.extend_checked(ev, |_| Ok::<(), std::convert::Infallible>(()))
            .unwrap_or_else(|e| match e {});
    }

    /// [`SnowTrack::extend`], with `check(range)` run on each piece of `ev` before it is
    /// appended (the input check reads the piece from memory, the copy then finds it in
    /// cache). On an error the pieces before the bad one stay appended.
    pub fn extend_checked<E>(
        &mut self,
        ev: &Events,
        mut check: impl FnMut(std::ops::Range<usize>) -> Result<(), E>,
    ) -> Result<(), E> {
        const PIECE: usize = 4096;
        // How many events ahead the pixel table entry is prefetched.
        const AHEAD: usize = 16;
        let n = ev.len();
        self.x.reserve(n);
        self.y.reserve(n);
        self.t.reserve(n);
        self.p.reserve(n);
        self.prev.reserve(n);
        self.end.reserve(n);
        // Nothing held yet: the buffers' pages may not have been touched.
        if self.t.is_empty() {
            advise_huge(&self.x);
            advise_huge(&self.y);
            advise_huge(&self.t);
            advise_huge(&self.p);
            advise_huge(&self.prev);
            advise_huge(&self.end);
        }
        let w = self.w;
        for a in (0..n).step_by(PIECE) {
            let b = (a + PIECE).min(n);
            check(a..b)?;
            let start = self.t.len();
            self.x.extend_from_slice(&ev.x[a..b]);
            self.y.extend_from_slice(&ev.y[a..b]);
            self.t.extend_from_slice(&ev.t[a..b]);
            self.p.extend_from_slice(&ev.p[a..b]);
            self.prev.resize(self.t.len(), 0);
            self.end
                .extend(ev.t[a..b].iter().map(|&t| t.saturating_add(w)));
            let end = self.t.len();
            // The next piece, fetched into L2 while this one is paired.
            let next = Ahead::of(ev, b..b + PIECE);
            let mut v = self.pairing();
            for (q, i) in (start..end).enumerate() {
                // The pixel table (8 bytes per pixel) is larger than L2: ask for the entry
                // of an event a few places ahead, so its miss overlaps this one's work.
                if i + AHEAD < end {
                    prefetch(&v.pending[v.pixel(i + AHEAD)]);
                }
                next.touch(q);
                v.pair(i);
            }
        }
        Ok(())
    }

    /// The pairing state, borrowed field by field (so the hot loop keeps them in registers).
    fn pairing(&mut self) -> Pairing<'_> {
        Pairing {
            width: self.width,
            m: self.m,
            base: self.base,
            pending: &mut self.pending,
            x: &self.x,
            y: &self.y,
            t: &self.t,
            p: &self.p,
            prev: &mut self.prev,
            end: &mut self.end,
        }
    }

    /// Drop the events before global index `g`, but never one that an OFF still to come
    /// could pair with (time `>= t_last - m`).
    pub fn evict_before(&mut self, g: u64) {
        let n = self.evictable(g);
        self.drain_front(n);
    }

    /// How many held events [`SnowTrack::evict_before`]`(g)` drops: those before `g` whose
    /// ends are final (time `< t_last - m`).
    pub fn evictable(&self, g: u64) -> usize {
        let Some(&last) = self.t.last() else { return 0 };
        let keep_t = last.saturating_sub(self.m);
        let by_time = self.t.partition_point(|&t| t < keep_t) as u64;
        (g.saturating_sub(self.base)).min(by_time) as usize
    }

    /// Drop the first `n` held events (at most [`SnowTrack::evictable`] of them, or their
    /// pairing would be lost).
    fn drain_front(&mut self, n: usize) {
        if n == 0 {
            return;
        }
        self.x.drain(..n);
        self.y.drain(..n);
        self.t.drain(..n);
        self.p.drain(..n);
        self.prev.drain(..n);
        self.end.drain(..n);
        self.base += n as u64;
    }

    pub fn len(&self) -> usize {
        self.t.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// The occluded interval `[t - w, end]` of the held event at local position `i`.
    pub fn interval_at(&self, i: usize) -> (i64, i64) {
        (self.t[i].saturating_sub(self.w), self.end[i])
    }
}

/// The fields of a [`SnowTrack`] that pairing reads and writes.
struct Pairing<'a> {
    width: usize,
    m: i64,
    base: u64,
    pending: &'a mut [[u64; 2]],
    x: &'a [u16],
    y: &'a [u16],
    t: &'a [i64],
    p: &'a [u8],
    prev: &'a mut [u32],
    end: &'a mut [i64],
}

impl Pairing<'_> {
    #[inline(always)]
    fn pixel(&self, i: usize) -> usize {
        self.y[i] as usize * self.width + self.x[i] as usize
    }

    /// Pairing of the event stored at local position `i`: an ON joins its pixel's pending
    /// ONs; an OFF closes them, extending the first ON within `m`'s interval to the OFF.
    #[inline(always)]
    fn pair(&mut self, i: usize) {
        let g = self.base + i as u64;
        let t = self.t[i];
        let px = self.pixel(i);
        let slot = &mut self.pending[px];
        if self.p[i] != 0 {
            let [k, first] = *slot;
            if k != NONE && k >= self.base {
                // Held events number at most MAX_HELD, so the distance fits.
                self.prev[i] = (g - k) as u32;
                *slot = [g, first];
            } else {
                // A new chain (or one whose earlier ONs were evicted: older than any OFF
                // to come - m, so never chosen).
                *slot = [g, g];
            }
        } else {
            let [k, first] = std::mem::replace(slot, [NONE; 2]);
            if let Some(j) = self.first_on_within(k, first, t) {
                let e = &mut self.end[j];
                *e = (*e).max(t);
            }
        }
    }

    /// The local position of the first pending ON with `t_off - t_k <= m`, from the
    /// latest pending ON `k` and the first one `first` (global). Usually the first is
    /// within `m` (a flake's ONs and OFFs at a pixel are close in time), so the chain is
    /// not walked; otherwise walk back from `k` while the ONs stay within `m`. ONs older
    /// than the held prefix are older than `t_off - m` (see `evict_before`).
    #[inline]
    fn first_on_within(&self, k: u64, first: u64, t_off: i64) -> Option<usize> {
        if k == NONE || k < self.base {
            return None;
        }
        if first >= self.base {
            let f = (first - self.base) as usize;
            if t_off - self.t[f] <= self.m {
                return Some(f);
            }
        }
        let mut j = (k - self.base) as usize;
        if t_off - self.t[j] > self.m {
            return None;
        }
        loop {
            let d = self.prev[j] as usize;
            if d == 0 || d > j || t_off - self.t[j - d] > self.m {
                return Some(j);
            }
            j -= d;
        }
    }
}

/// Per pixel (row-major), the number of microseconds of `[t0, t1]` covered by `P(x, y)`,
/// computed from placed snow events (time-sorted, ties in source order). Events outside
/// the sensor are ignored; an empty or reversed exposure covers nothing.
pub fn covered_us(
    snow: &Events,
    size: SensorSize,
    t0: Micros,
    t1: Micros,
    params: PresenceParams,
) -> Vec<u32> {
    if t1.0 <= t0.0 {
        return vec![0; size.pixels()];
    }
    let mut track = SnowTrack::new(size, params, snow.len());
    let inside = |i: usize| snow.x[i] < size.width && snow.y[i] < size.height;
    if (0..snow.len()).all(inside) {
        track.extend(snow);
    } else {
        let mut kept = snow.clone();
        kept.retain_by_index(inside);
        track.extend(&kept);
    }
    track.covered_us(t0, t1)
}

impl SnowTrack {
    /// [`covered_us`] of the held events: per pixel, the microseconds of `[t0, t1]` covered
    /// by the union of their occluded intervals. Exact when the track holds every event
    /// within `max(w, m)` before `t0` and after `t1` (the ends of those events are
    /// final).
    pub fn covered_us(&self, t0: Micros, t1: Micros) -> Vec<u32> {
        let mut acc = Coverage::new(self, t0, t1);
        // Only events whose interval `[t - w, end]` (end <= t + max(w, m)) meets [t0, t1].
        let back = self.w.max(self.m);
        let lo = self.t.partition_point(|&t| t < t0.0.saturating_sub(back));
        let hi = self
            .t
            .partition_point(|&t| t.saturating_sub(self.w) <= t1.0);
        acc.feed(self, lo..hi.max(lo));
        acc.finish()
    }
}

/// The coverage of one exposure `[t0, t1]`, accumulated from a [`SnowTrack`]'s events in
/// stream order once their ends are final (before they are evicted, then the rest at the
/// end): the per-pixel union of the occluded intervals, measured within the exposure. The
/// compositor keeps one when asked ([`super::Compositor::measure_coverage`]), so a sample's
/// matte and its event rules share one pass of pairing, in bounded memory.
#[derive(Debug, Clone)]
pub struct Coverage {
    width: usize,
    w: i64,
    t0: i64,
    t1: i64,
    runs: Runs,
}

/// Per pixel the current merged interval and the covered time so far.
#[derive(Debug, Clone)]
enum Runs {
    /// Exposures under 2^32 µs: the interval clipped to `[t0, t1]`, relative to `t0`, start
    /// in the high half and end in the low half (8 bytes a pixel, so the table stays
    /// closer to the cache); clipping keeps the starts' order and every union's measure.
    Narrow { cur: Vec<u64>, covered: Vec<u32> },
    /// Longer exposures: absolute clipped intervals.
    Wide {
        cur: Vec<(i64, i64)>,
        covered: Vec<u64>,
    },
}

const EMPTY: u64 = u64::MAX;

impl Coverage {
    /// Nothing covered yet, for the pixels of `track`'s sensor. An empty or reversed
    /// exposure covers nothing.
    pub fn new(track: &SnowTrack, t0: Micros, t1: Micros) -> Self {
        let npx = track.pending.len();
        let span = t1.0.saturating_sub(t0.0);
        let runs = if span < u32::MAX as i64 {
            Runs::Narrow {
                cur: vec![EMPTY; npx],
                covered: vec![0; npx],
            }
        } else {
            Runs::Wide {
                cur: vec![(i64::MAX, i64::MIN); npx],
                covered: vec![0; npx],
            }
        };
        Self {
            width: track.width,
            w: track.w,
            t0: t0.0,
            t1: t1.0,
            runs,
        }
    }

    /// Merge the held events `range` (local positions, the next ones of the stream; their
    /// ends final) into the per-pixel runs.
    pub fn feed(&mut self, tr: &SnowTrack, range: std::ops::Range<usize>) {
        let (t0, t1, w, width) = (self.t0, self.t1, self.w, self.width);
        if t1 <= t0 {
            return;
        }
        match &mut self.runs {
            Runs::Narrow { cur, covered } => {
                for i in range {
                    let (a, b) = (tr.t[i].saturating_sub(w), tr.end[i]);
                    if b < t0 || a > t1 {
                        continue;
                    }
                    let a = (a.max(t0) - t0) as u32;
                    let b = (b.min(t1) - t0) as u32;
                    let px = tr.y[i] as usize * width + tr.x[i] as usize;
                    let c = &mut cur[px];
                    if *c == EMPTY {
                        *c = (a as u64) << 32 | b as u64;
                        continue;
                    }
                    let (ca, cb) = ((*c >> 32) as u32, *c as u32);
                    if a <= cb {
                        *c = (ca as u64) << 32 | cb.max(b) as u64;
                    } else {
                        covered[px] += cb - ca;
                        *c = (a as u64) << 32 | b as u64;
                    }
                }
            }
            Runs::Wide { cur, covered } => {
                for i in range {
                    let (a, b) = (tr.t[i].saturating_sub(w), tr.end[i]);
                    if b < t0 || a > t1 {
                        continue;
                    }
                    let (a, b) = (a.max(t0), b.min(t1));
                    let px = tr.y[i] as usize * width + tr.x[i] as usize;
                    let c = &mut cur[px];
                    if c.1 == i64::MIN {
                        *c = (a, b);
                    } else if a <= c.1 {
                        c.1 = c.1.max(b);
                    } else {
                        covered[px] += (c.1 - c.0) as u64;
                        *c = (a, b);
                    }
                }
            }
        }
    }

    /// Per pixel (row-major) the covered microseconds of `[t0, t1]`.
    pub fn finish(self) -> Vec<u32> {
        match self.runs {
            Runs::Narrow { cur, mut covered } => {
                for (px, &c) in cur.iter().enumerate() {
                    if c != EMPTY {
                        covered[px] += c as u32 - (c >> 32) as u32;
                    }
                }
                covered
            }
            Runs::Wide { cur, mut covered } => {
                for (px, c) in cur.iter().enumerate() {
                    if c.1 != i64::MIN {
                        covered[px] += (c.1 - c.0) as u64;
                    }
                }
                covered
                    .into_iter()
                    .map(|c| c.min(u32::MAX as u64) as u32)
                    .collect()
            }
        }
    }
}

/// The 16-bit matte value of a coverage: `floor(c * 65535 + 0.5)` with
/// `c = covered / T`, exactly `(2 * covered * 65535 + T) div (2 T)`. `T <= 0` gives 0
/// (an empty exposure is an input error the caller reports).
pub fn coverage_to_u16(covered: u32, exposure_us: i64) -> u16 {
    if exposure_us <= 0 {
        return 0;
    }
    let t = exposure_us as u128;
    let c = (covered as u128).min(t);
    ((2 * c * 65535 + t) / (2 * t)) as u16
}

/// The coverage matte of `[t0, t1]` as 16-bit values (row-major).
pub fn coverage_matte(
    snow: &Events,
    size: SensorSize,
    t0: Micros,
    t1: Micros,
    params: PresenceParams,
) -> Vec<u16> {
    let t = t1.0 - t0.0;
    covered_us(snow, size, t0, t1, params)
        .into_iter()
        .map(|c| coverage_to_u16(c, t))
        .collect()
}
