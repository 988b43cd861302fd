//! The streaming compositor: two time-sorted inputs fed in batches of any size, output
//! emitted as soon as it is decided. A background event at `t` is decided once the snow
//! stream has been seen past `t + L`, `L = max(w, m)` (or has ended), so memory is bounded
//! by the events of one look-ahead, and the output does not depend on the batch sizes.
//!
//! State per pixel: the largest end of the occluded intervals that started so far
//! (`occ_end`), and the last surviving snow time per polarity (refractory filter). Window
//! intervals `[t_s - w, t_s + w]` are applied when the background reaches `t_s - w`, ON..OFF
//! intervals `[t_on, t_off]` when it reaches `t_on`; a background event at `t` is occluded
//! iff `occ_end >= t` (every interval that started by `t` has been applied).

use super::presence::{SnowTrack, NO_PAIR};
use super::rules::{pixel_flags, ThinningStream, INVERT, KEEP};
use super::{CompositeError, CompositeParams, Composited, Counts, Frame};
use crate::events::{Events, EventsError, SensorSize};

/// Streaming operator of §4–§6. Feed with [`push_snow`](Self::push_snow) /
/// [`push_background`](Self::push_background), collect with [`process`](Self::process),
/// end with [`finish_snow`](Self::finish_snow), [`finish_background`](Self::finish_background)
/// and [`finish`](Self::finish).
#[derive(Debug)]
pub struct Compositor {
    size: SensorSize,
    width: usize,
    w: i64,
    look_ahead: i64,
    refractory: i64,
    flags: Vec<u8>,
    keep: Vec<f64>,
    thin: Option<ThinningStream>,
    track: SnowTrack,
    occ_end: Vec<i64>,
    refr_last: Vec<i64>,
    /// Global snow indices: next window to apply, next pair to apply, next to emit.
    next_window: u64,
    next_pair: u64,
    next_emit: u64,
    bg_buf: Events,
    /// Global index (in the background input) of `bg_buf[0]`.
    bg_base: u64,
    bg_last_t: Option<i64>,
    snow_last_t: Option<i64>,
    bg_done: bool,
    snow_done: bool,
    counts: Counts,
}

impl Compositor {
    /// A compositor for the frame's sensor; `snow_capacity` pre-allocates the snow buffer.
    pub fn new(
        frame: &Frame,
        params: &CompositeParams,
        snow_capacity: usize,
    ) -> Result<Self, CompositeError> {
        params.validate()?;
        frame.validate()?;
        let flags = frame
            .luminance
            .iter()
            .zip(&frame.brightness)
            .map(|(&l, &b)| {
                pixel_flags(
                    l,
                    b,
                    params.alpha,
                    params.blend,
                    params.contrast,
                    params.polarity,
                )
            })
            .collect();
        let (thin, keep) = match &params.thinning {
            None => (None, Vec::new()),
            Some(key) => {
                let k = frame.keep_probability.clone().ok_or(CompositeError::Param {
                    key: "haze_thinning",
                    value: "true".into(),
                    reason: "needs a per-pixel keep probability (Frame::keep_probability / --keep-probability)",
                })?;
                (Some(key.stream()), k)
            }
        };
        let n = frame.size.pixels();
        let pp = params.presence();
        Ok(Self {
            size: frame.size,
            width: frame.size.width as usize,
            w: params.overlap_window_us,
            look_ahead: pp.look_ahead().0,
            refractory: params.refractory_us,
            flags,
            keep,
            thin,
            track: SnowTrack::new(frame.size, pp, snow_capacity),
            occ_end: vec![i64::MIN; n],
            refr_last: vec![i64::MIN; 2 * n],
            next_window: 0,
            next_pair: 0,
            next_emit: 0,
            bg_buf: Events::new(),
            bg_base: 0,
            bg_last_t: None,
            snow_last_t: None,
            bg_done: false,
            snow_done: false,
            counts: Counts::default(),
        })
    }

    /// Counts so far.
    pub fn counts(&self) -> Counts {
        self.counts
    }

    /// Events held in buffers (background waiting for snow look-ahead, snow look-back).
    pub fn buffered(&self) -> usize {
        self.bg_buf.len() + self.track.len()
    }

    /// Append the next batch of placed snow events.
    pub fn push_snow(&mut self, ev: &Events) -> Result<(), CompositeError> {
        if self.snow_done {
            return Err(CompositeError::AfterFinish { stream: "snow" });
        }
        check_batch(ev, self.snow_last_t, self.track.end(), self.size).map_err(|source| {
            CompositeError::Stream {
                stream: "snow",
                source,
            }
        })?;
        self.track.extend(ev);
        if let Some(&t) = ev.t.last() {
            self.snow_last_t = Some(t);
        }
        Ok(())
    }

    /// Append the next batch of background events.
    pub fn push_background(&mut self, ev: &Events) -> Result<(), CompositeError> {
        self.check_background(ev)?;
        self.bg_buf.extend_from(ev);
        if let Some(&t) = ev.t.last() {
            self.bg_last_t = Some(t);
        }
        Ok(())
    }

    fn check_background(&self, ev: &Events) -> Result<(), CompositeError> {
        if self.bg_done {
            return Err(CompositeError::AfterFinish {
                stream: "background",
            });
        }
        let index0 = self.bg_base + self.bg_buf.len() as u64;
        check_batch(ev, self.bg_last_t, index0, self.size).map_err(|source| {
            CompositeError::Stream {
                stream: "background",
                source,
            }
        })
    }

    /// No more snow will come.
    pub fn finish_snow(&mut self) {
        self.snow_done = true;
    }

    /// No more background will come.
    pub fn finish_background(&mut self) {
        self.bg_done = true;
    }

    /// Push a background batch and process it; when all snow is in and nothing is buffered
    /// the batch is merged straight from `bg` without copying (the in-memory fast path).
    pub fn run_background(
        &mut self,
        bg: &Events,
        last: bool,
        out: &mut Composited,
    ) -> Result<(), CompositeError> {
        if self.snow_done && self.bg_buf.is_empty() {
            self.check_background(bg)?;
            self.merge_range(bg, 0..bg.len(), self.bg_base, out);
            self.bg_base += bg.len() as u64;
            if let Some(&t) = bg.t.last() {
                self.bg_last_t = Some(t);
            }
            if last {
                self.bg_done = true;
            }
            self.emit_decided_snow(None, out);
        } else {
            self.push_background(bg)?;
            if last {
                self.bg_done = true;
            }
            self.process(out);
        }
        out.counts = self.counts;
        Ok(())
    }

    /// Append to `out` every event whose fate is decided by what has been pushed so far.
    pub fn process(&mut self, out: &mut Composited) {
        let bg = std::mem::take(&mut self.bg_buf);
        let end = if self.snow_done {
            bg.len()
        } else {
            match self.snow_last_t {
                None => 0,
                Some(ls) => {
                    let lim = ls.saturating_sub(self.look_ahead);
                    bg.t.partition_point(|&t| t < lim)
                }
            }
        };
        self.merge_range(&bg, 0..end, self.bg_base, out);
        self.emit_decided_snow(bg.t.get(end).copied(), out);
        self.bg_buf = bg;
        self.bg_buf.retain_by_index(|i| i >= end);
        self.bg_base += end as u64;
        let consumed = self.next_window.min(self.next_pair).min(self.next_emit);
        self.track.evict_before(consumed);
        out.counts = self.counts;
    }

    /// End of both streams: decide and emit everything left.
    pub fn finish(&mut self, out: &mut Composited) {
        self.snow_done = true;
        self.bg_done = true;
        self.process(out);
    }

    /// Emit the snow events that no undecided background event can precede: those before
    /// `next_bg` (the first undecided background time), or before the last background time
    /// seen while the background may continue, or all once it has ended.
    fn emit_decided_snow(&mut self, next_bg: Option<i64>, out: &mut Composited) {
        let limit = match next_bg {
            Some(t) => t,
            None if self.bg_done => i64::MAX,
            None => self.bg_last_t.unwrap_or(i64::MIN),
        };
        let base = self.track.base();
        let mut ic = (self.next_emit - base) as usize;
        let n = self.track.len();
        while ic < n && (self.track.t[ic] < limit || limit == i64::MAX) {
            self.emit_snow(ic, out);
            ic += 1;
        }
        self.next_emit = base + ic as u64;
    }

    /// Refractory filter, contrast rule and polarity of the held snow event `i`.
    #[inline(always)]
    fn emit_snow(&mut self, i: usize, out: &mut Composited) {
        let tr = &self.track;
        let (x, y, t, p) = (tr.x[i], tr.y[i], tr.t[i], tr.p[i]);
        let px = y as usize * self.width + x as usize;
        if self.refractory > 0 {
            let slot = &mut self.refr_last[2 * px + p as usize];
            if *slot != i64::MIN && t.saturating_sub(*slot) < self.refractory {
                self.counts.snow_refractory += 1;
                self.counts.snow_dropped += 1;
                return;
            }
            *slot = t;
        }
        let f = self.flags[px];
        if f & KEEP != 0 {
            let inv = (f & INVERT != 0) as u8;
            out.push(x, y, t, p ^ inv, super::LABEL_SNOW);
            self.counts.snow_kept += 1;
        } else {
            self.counts.snow_dropped += 1;
        }
    }

    /// Merge the decided background events `bg[range]` (global index `index0 + i`) with the
    /// snow events before each of them.
    fn merge_range(
        &mut self,
        bg: &Events,
        range: std::ops::Range<usize>,
        index0: u64,
        out: &mut Composited,
    ) {
        let base = self.track.base();
        let n = self.track.len();
        let mut ia = (self.next_window - base) as usize;
        let mut ib = (self.next_pair - base) as usize;
        let mut ic = (self.next_emit - base) as usize;
        let (w, width) = (self.w, self.width);
        let (mut kept, mut dropped, mut thinned) = (0u64, 0u64, 0u64);
        let (bx, by, bt, bp) = (&bg.x[..], &bg.y[..], &bg.t[..], &bg.p[..]);
        for i in range {
            let tb = bt[i];
            while ic < n && self.track.t[ic] < tb {
                self.emit_snow(ic, out);
                ic += 1;
            }
            let reach = tb.saturating_add(w);
            while ia < n && self.track.t[ia] <= reach {
                let px = self.track.y[ia] as usize * width + self.track.x[ia] as usize;
                let e = self.track.t[ia].saturating_add(w);
                let o = &mut self.occ_end[px];
                *o = (*o).max(e);
                ia += 1;
            }
            while ib < n && self.track.t[ib] <= tb {
                let pe = self.track.pair_end[ib];
                if pe != NO_PAIR {
                    let px = self.track.y[ib] as usize * width + self.track.x[ib] as usize;
                    let o = &mut self.occ_end[px];
                    *o = (*o).max(pe);
                }
                ib += 1;
            }
            let px = by[i] as usize * width + bx[i] as usize;
            if self.occ_end[px] >= tb {
                dropped += 1;
                continue;
            }
            if let Some(th) = &self.thin {
                if th.uniform(index0 + i as u64) >= self.keep[px] {
                    dropped += 1;
                    thinned += 1;
                    continue;
                }
            }
            out.push(bx[i], by[i], tb, bp[i], super::LABEL_BACKGROUND);
            kept += 1;
        }
        self.next_window = base + ia as u64;
        self.next_pair = base + ib as u64;
        self.next_emit = base + ic as u64;
        self.counts.background_kept += kept;
        self.counts.background_dropped += dropped;
        self.counts.background_thinned += thinned;
    }
}

/// One pass over a batch: equal lengths, polarity 0/1, inside the sensor, sorted (also
/// against the previous batch's last time). Indices in errors are global.
fn check_batch(
    ev: &Events,
    prev_last: Option<i64>,
    index0: u64,
    size: SensorSize,
) -> Result<(), EventsError> {
    let n = ev.t.len();
    if ev.x.len() != n || ev.y.len() != n || ev.p.len() != n {
        return Err(EventsError::LengthMismatch {
            x: ev.x.len(),
            y: ev.y.len(),
            t: n,
            p: ev.p.len(),
        });
    }
    let mut prev = prev_last.unwrap_or(i64::MIN);
    let mut bad = false;
    for i in 0..n {
        let t = ev.t[i];
        bad |= (t < prev) | (ev.x[i] >= size.width) | (ev.y[i] >= size.height) | (ev.p[i] > 1);
        prev = t;
    }
    if !bad {
        return Ok(());
    }
    // Slow path: find and describe the first problem.
    let mut prev = prev_last.unwrap_or(i64::MIN);
    for i in 0..n {
        let index = (index0 + i as u64) as usize;
        if ev.t[i] < prev {
            return Err(EventsError::Unsorted {
                index,
                prev,
                t: ev.t[i],
            });
        }
        if ev.x[i] >= size.width || ev.y[i] >= size.height {
            return Err(EventsError::OutOfSensor {
                index,
                x: ev.x[i],
                y: ev.y[i],
                width: size.width,
                height: size.height,
            });
        }
        if ev.p[i] > 1 {
            return Err(EventsError::BadPolarity { index, p: ev.p[i] });
        }
        prev = ev.t[i];
    }
    Ok(())
}
