//! The streaming compositor: two time-sorted inputs fed in batches of any size, output
//! emitted as soon as it is decided. A background event at `t` is decided once the snow
//! stream has been seen past `t + w + m` (or has ended): the snow events that start an
//! interval by `t` are those up to `t + w`, and their ON..OFF ends are known `m` later. So
//! memory is bounded by the events of one look-ahead, and the output does not depend on the
//! batch sizes.
//!
//! State per pixel: the largest end of the occluded intervals that started so far
//! (`occ_end`), and the last surviving snow time per polarity (refractory filter). A snow
//! event's interval `[t_s - w, max(t_s + w, t_off)]` (the union of its window and the
//! ON..OFF interval it opens) is applied when the background reaches `t_s - w`; a
//! background event at `t` is occluded iff `occ_end >= t` (every interval that started by
//! `t` has been applied, and the union of those covers `t` iff their largest end does).

use super::merge::{Cursor, PixelState, BLOCK};
use super::presence::{Coverage, SnowTrack, MAX_HELD};
use super::rules::pixel_flags;
use super::{CompositeError, CompositeParams, Composited, Counts, Frame};
use crate::events::{Events, EventsError, Micros, SensorSize};

/// With lazy eviction the compositor holds up to 4/3 of the snow its look-ahead needs
/// (see [`Compositor::process`]): reserve `needed + needed / HELD_SLACK`.
pub const HELD_SLACK: usize = 3;

/// Streaming operator of §4–§6. Feed with [`push_snow`](Self::push_snow) /
/// [`push_background`](Self::push_background), collect with [`process`](Self::process),
/// end with [`finish_snow`](Self::finish_snow), [`finish_background`](Self::finish_background)
/// and [`finish`](Self::finish).
#[derive(Debug)]
pub struct Compositor {
    size: SensorSize,
    /// `w + m`: a background event at `t` is decided once the snow is seen past `t + w + m`.
    look_ahead: i64,
    px: PixelState,
    track: SnowTrack,
    cur: Cursor,
    bg_buf: Events,
    /// Global index (in the background input) of `bg_buf[0]`.
    bg_base: u64,
    bg_last_t: Option<i64>,
    snow_last_t: Option<i64>,
    bg_done: bool,
    snow_done: bool,
    counts: Counts,
    /// The coverage of one exposure, when asked for.
    coverage: Option<Coverage>,
    /// `[w0, w1)`: only the events of this span are output (see
    /// [`set_output_window`](Self::set_output_window)).
    window: Option<(i64, i64)>,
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
            look_ahead: params
                .overlap_window_us
                .saturating_add(params.max_occlusion_us),
            px: PixelState {
                width: frame.size.width as usize,
                w: params.overlap_window_us,
                refractory: params.refractory_us,
                flags,
                keep,
                thin,
                occ_end: vec![i32::MIN; n],
                origin: None,
                active: vec![0; n.div_ceil(64)],
                refr_last: vec![i64::MIN; 2 * n],
                kept_snow: Vec::new(),
                streaming_stores: false,
                kept_snow_p: Vec::new(),
            },
            track: SnowTrack::new(frame.size, pp, snow_capacity),
            cur: Cursor::default(),
            bg_buf: Events::new(),
            bg_base: 0,
            bg_last_t: None,
            snow_last_t: None,
            bg_done: false,
            snow_done: false,
            counts: Counts::default(),
            coverage: None,
            window: None,
        })
    }

    /// Back to the state of [`Compositor::new`] (same frame and parameters), keeping the
    /// buffers' capacity: compositing many stream pairs with one compositor does not
    /// allocate (and page-fault) them again.
    pub fn reset(&mut self) {
        self.px.reset();
        self.px.streaming_stores = false;
        self.track.reset();
        self.cur = Cursor::default();
        self.bg_buf.clear();
        self.bg_base = 0;
        self.bg_last_t = None;
        self.snow_last_t = None;
        self.bg_done = false;
        self.snow_done = false;
        self.counts = Counts::default();
        self.coverage = None;
        self.window = None;
    }

    /// Counts so far.
    /// Write the output's times with non-temporal stores, for an output far larger than
    /// the caches that is not read again right away (see [`crate::composite::composite`]).
    /// Until [`Compositor::reset`]. The output is the same either way.
    pub fn set_streaming_stores(&mut self, on: bool) {
        self.px.streaming_stores = on;
    }

    pub fn counts(&self) -> Counts {
        self.counts
    }

    /// Events held in buffers (background waiting for snow look-ahead, snow look-back).
    pub fn buffered(&self) -> usize {
        self.bg_buf.len() + self.track.len()
    }

    /// Append the next batch of placed snow events. On an input error the pieces of the
    /// batch before the bad one are already held: [`reset`](Self::reset) the compositor
    /// before using it again.
    pub fn push_snow(&mut self, ev: &Events) -> Result<(), CompositeError> {
        if self.snow_done {
            return Err(CompositeError::AfterFinish { stream: "snow" });
        }
        let err = |source| CompositeError::Stream {
            stream: "snow",
            source,
        };
        check_lengths(ev).map_err(err)?;
        if self.track.len() + ev.len() > MAX_HELD {
            return Err(CompositeError::TooManyHeld {
                held: self.track.len() + ev.len(),
            });
        }
        // Checked piece by piece as it is appended (one pass over the input's memory).
        let (prev_last, index0, size) = (self.snow_last_t, self.track.end(), self.size);
        self.track
            .extend_checked(ev, |r| {
                let before = if r.start == 0 {
                    prev_last
                } else {
                    Some(ev.t[r.start - 1])
                };
                check_range(ev, r, before, index0, size)
            })
            .map_err(err)?;
        if let Some(&t) = ev.t.last() {
            self.snow_last_t = Some(t);
        }
        Ok(())
    }

    /// Measure the coverage of exposure `[t0, t1]` from the snow to be pushed (call before
    /// the first snow; [`take_coverage`](Self::take_coverage) after [`finish`](Self::finish)):
    /// the coverage matte from the same presence pairing the event rules use, each event
    /// merged once its end is final, before it is evicted, so memory stays bounded. Exact
    /// when the snow pushed holds every event within `max(w, m)` of the exposure.
    pub fn measure_coverage(&mut self, t0: Micros, t1: Micros) {
        debug_assert!(self.track.is_empty() && self.track.base() == 0);
        self.coverage = Some(Coverage::new(&self.track, t0, t1));
    }

    /// The coverage asked for with [`measure_coverage`](Self::measure_coverage), per pixel
    /// (row-major) the covered microseconds of the exposure; `None` if none was asked for.
    /// Call once the snow is finished.
    pub fn take_coverage(&mut self) -> Option<Vec<u32>> {
        let mut acc = self.coverage.take()?;
        acc.feed(&self.track, 0..self.track.len());
        Some(acc.finish())
    }

    /// Output only the events with `w0 <= t < w1` (call before the first push): the
    /// events kept are exactly those of the whole output in that span, but the others are
    /// not decided where nothing depends on them. Background events outside the span are
    /// checked and skipped (their indices still count, so haze thinning draws the same
    /// uniforms); snow events before `w0` are skipped when there is no refractory filter
    /// (with one, they still run through it: its state carries into the span), snow events
    /// from `w1` on are never decided. Snow of the whole range must still be pushed: it
    /// gives the occluded intervals and the coverage. [`counts`](Self::counts) then count
    /// the decided events only.
    pub fn set_output_window(&mut self, w0: Micros, w1: Micros) {
        debug_assert!(self.bg_base == 0 && self.bg_buf.is_empty() && self.cur.emit == 0);
        self.window = Some((w0.0, w1.0));
    }

    /// Append the next batch of background events.
    pub fn push_background(&mut self, ev: &Events) -> Result<(), CompositeError> {
        self.check_background(ev)?;
        if let Some((w0, w1)) = self.window {
            let r = ev.window_range(Micros(w0), Micros(w1));
            // Events before `w0` come before any buffered one (batches are sorted and
            // nothing before `w0` is buffered), so the buffer is empty when they exist.
            debug_assert!(r.start == 0 || self.bg_buf.is_empty());
            self.bg_base += r.start as u64;
            self.bg_buf.extend_from_range(ev, r);
            if let Some(&t) = ev.t.last() {
                self.bg_last_t = Some(t);
            }
            return Ok(());
        }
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
    /// the batch is checked and merged straight from `bg` in blocks of [`BLOCK`] events,
    /// without copying (the in-memory fast path). On an input error `out` may hold the
    /// output of the blocks before the bad one; the compositor must not be used further.
    pub fn run_background(
        &mut self,
        bg: &Events,
        last: bool,
        out: &mut Composited,
    ) -> Result<(), CompositeError> {
        if self.snow_done && self.bg_buf.is_empty() {
            if self.bg_done {
                return Err(CompositeError::AfterFinish {
                    stream: "background",
                });
            }
            let err = |source| CompositeError::Stream {
                stream: "background",
                source,
            };
            check_lengths(bg).map_err(err)?;
            let index0 = self.bg_base;
            for start in (0..bg.len()).step_by(BLOCK) {
                let r = start..(start + BLOCK).min(bg.len());
                check_range(bg, r.clone(), self.bg_last_t, index0, self.size).map_err(err)?;
                self.bg_last_t = Some(bg.t[r.end - 1]);
                self.px.merge_range(
                    &self.track,
                    &mut self.cur,
                    bg,
                    r,
                    index0,
                    out,
                    &mut self.counts,
                );
            }
            self.bg_base += bg.len() as u64;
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
        self.skip_snow_before_window();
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
        self.px.merge_range(
            &self.track,
            &mut self.cur,
            &bg,
            0..end,
            self.bg_base,
            out,
            &mut self.counts,
        );
        self.emit_decided_snow(bg.t.get(end).copied(), out);
        self.bg_buf = bg;
        self.bg_buf.retain_by_index(|i| i >= end);
        self.bg_base += end as u64;
        let consumed = self.cur.apply.min(self.cur.emit);
        let n = self.track.evictable(consumed);
        // Drop a prefix only once it is at least a quarter of what is held (or at the
        // end): the rest of the held events moves to the front, so evicting each call's
        // few moved the whole look-ahead every call (a third of a sample's merge time);
        // this way each event moves at most three times, and what is held stays within
        // 4/3 of what must be (the snow capacity to reserve: [`HELD_SLACK`]).
        if n > 0 && (4 * n >= self.track.len() || (self.snow_done && self.bg_done)) {
            if let Some(acc) = &mut self.coverage {
                acc.feed(&self.track, 0..n);
            }
            self.track.evict_before(consumed);
        }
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
        let limit = match self.window {
            Some((_, w1)) => limit.min(w1),
            None => limit,
        };
        self.px
            .emit_snow_before(&self.track, &mut self.cur, limit, out, &mut self.counts);
    }
}

impl Compositor {
    /// With an output window, before its first background event: apply the occluded
    /// intervals of the held snow up to `w0` whose ends are final (so that the held
    /// snow before the window can be evicted while the background before it is skipped)
    /// and, without a refractory filter, move the emit cursor past the snow before `w0`:
    /// nothing depends on those events' rules.
    fn skip_snow_before_window(&mut self) {
        let Some((w0, _)) = self.window else { return };
        // Ends are final for the events before `t_last - m` (an OFF looks back `m`). Once
        // a background event of the window has been decided, everything up to `w0` is
        // applied and this does nothing.
        let final_before = match self.snow_last_t {
            _ if self.snow_done => i64::MAX,
            None => i64::MIN,
            Some(t) => t.saturating_sub(self.look_ahead - self.px.w),
        };
        let reach = w0.min(final_before.saturating_sub(1));
        self.px.apply_before(&self.track, &mut self.cur, reach, w0);
        if self.px.refractory > 0 {
            return;
        }
        let base = self.track.base();
        let start = (self.cur.emit - base) as usize;
        let skip = self.track.t[start..].partition_point(|&t| t < w0);
        self.cur.emit += skip as u64;
    }
}

/// Equal column lengths, then [`check_range`] over all of `ev`.
fn check_batch(
    ev: &Events,
    prev_last: Option<i64>,
    index0: u64,
    size: SensorSize,
) -> Result<(), EventsError> {
    check_lengths(ev)?;
    check_range(ev, 0..ev.t.len(), prev_last, index0, size)
}

fn check_lengths(ev: &Events) -> Result<(), EventsError> {
    let n = ev.t.len();
    if ev.x.len() != n || ev.y.len() != n || ev.p.len() != n {
        return Err(EventsError::LengthMismatch {
            x: ev.x.len(),
            y: ev.y.len(),
            t: n,
            p: ev.p.len(),
        });
    }
    Ok(())
}

/// One pass over `ev[range]` (columns of equal length): polarity 0/1, inside the sensor,
/// sorted (also against `prev_last`, the time before `range.start`). `index0` is the
/// global index of `ev[0]`, for the errors.
fn check_range(
    ev: &Events,
    range: std::ops::Range<usize>,
    prev_last: Option<i64>,
    index0: u64,
    size: SensorSize,
) -> Result<(), EventsError> {
    let (x, y, t, p) = (
        &ev.x[range.clone()],
        &ev.y[range.clone()],
        &ev.t[range.clone()],
        &ev.p[range.clone()],
    );
    let first = prev_last.unwrap_or(i64::MIN);
    // Branch-free reductions (they vectorise); the slow path below names the problem.
    let mut bad = t.first().is_some_and(|&t0| t0 < first);
    bad |= t
        .iter()
        .zip(t.iter().skip(1))
        .fold(0u8, |b, (a, c)| b | (c < a) as u8)
        != 0;
    bad |= x.iter().fold(0u16, |m, &v| m.max(v)) >= size.width && !x.is_empty();
    bad |= y.iter().fold(0u16, |m, &v| m.max(v)) >= size.height && !y.is_empty();
    bad |= p.iter().fold(0u8, |m, &v| m.max(v)) > 1;
    if !bad {
        return Ok(());
    }
    // Slow path: find and describe the first problem.
    let mut prev = first;
    for i in 0..t.len() {
        let index = (index0 + (range.start + i) as u64) as usize;
        if t[i] < prev {
            return Err(EventsError::Unsorted {
                index,
                prev,
                t: t[i],
            });
        }
        if x[i] >= size.width || y[i] >= size.height {
            return Err(EventsError::OutOfSensor {
                index,
                x: x[i],
                y: y[i],
                width: size.width,
                height: size.height,
            });
        }
        if p[i] > 1 {
            return Err(EventsError::BadPolarity { index, p: p[i] });
        }
        prev = t[i];
    }
    Ok(())
}
