//! Counts and sums of a whole stream, built batch by batch, event by event (a decoder that
//! tallies without storing events) or block by block and merged in stream order.

use super::Events;

/// Counts and sums from a full pass over a stream (`snowkey inspect`; the DSEC reader's
/// `scan`, where it is also known as `DsecSummary`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct EventSummary {
    pub events: u64,
    pub on: u64,
    pub off: u64,
    pub max_x: Option<u16>,
    pub max_y: Option<u16>,
    pub sum_x: u64,
    pub sum_y: u64,
    /// Sum of absolute times (µs).
    pub sum_t: i128,
    pub t_first: Option<i64>,
    pub t_last: Option<i64>,
}

impl EventSummary {
    /// Add a batch.
    pub fn add(&mut self, ev: &Events) {
        if self.t_first.is_none() {
            self.t_first = ev.t.first().copied();
        }
        if let Some(&l) = ev.t.last() {
            self.t_last = Some(l);
        }
        self.events += ev.len() as u64;
        let on = ev.p.iter().map(|&v| v as u64).sum::<u64>();
        self.on += on;
        self.off += ev.len() as u64 - on;
        self.max_x = self.max_x.max(ev.x.iter().copied().max());
        self.max_y = self.max_y.max(ev.y.iter().copied().max());
        self.sum_x += ev.x.iter().map(|&v| v as u64).sum::<u64>();
        self.sum_y += ev.y.iter().map(|&v| v as u64).sum::<u64>();
        self.sum_t += ev.t.iter().map(|&v| v as i128).sum::<i128>();
    }

    /// Append the summary of the events that follow this summary's in the stream.
    pub fn append(&mut self, next: &EventSummary) {
        if next.events == 0 {
            return;
        }
        if self.t_first.is_none() {
            self.t_first = next.t_first;
        }
        self.t_last = next.t_last;
        self.events += next.events;
        self.on += next.on;
        self.off += next.off;
        self.max_x = self.max_x.max(next.max_x);
        self.max_y = self.max_y.max(next.max_y);
        self.sum_x += next.sum_x;
        self.sum_y += next.sum_y;
        self.sum_t += next.sum_t;
    }

    /// The summary of the same events with every time moved by `dt` µs.
    pub fn shifted(mut self, dt: i64) -> Self {
        if dt != 0 {
            self.t_first = self.t_first.map(|t| t + dt);
            self.t_last = self.t_last.map(|t| t + dt);
            self.sum_t += dt as i128 * self.events as i128;
        }
        self
    }
}

/// Counts and sums of consecutive events at one time, gathered by a decoder in registers
/// and added to a [`Tally`] at the next time change ([`Tally::put_run`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Run {
    pub n: u64,
    pub on: u64,
    pub sum_x: u64,
    pub sum_y: u64,
    pub max_x: u16,
    pub max_y: u16,
}

impl Run {
    /// One event.
    #[inline(always)]
    pub fn put(&mut self, x: u16, y: u16, p: u8) {
        self.n += 1;
        self.on += p as u64;
        self.sum_x += x as u64;
        self.sum_y += y as u64;
        self.max_x = self.max_x.max(x);
        self.max_y = self.max_y.max(y);
    }

    /// Add the run to `out` at time `t` (when it holds events) and empty it.
    #[inline(always)]
    pub fn flush(&mut self, t: i64, out: &mut Tally) {
        if self.n > 0 {
            out.put_run(t, self);
            *self = Run::default();
        }
    }
}

/// Tallies events one at a time (or `n` at one time and row, as EVT 3.0 vectors carry
/// them) into an [`EventSummary`], counting backward time steps on the way: what a
/// decoder writes to instead of event arrays when only the summary is wanted. Plain
/// fields (no `Option`s) keep the per-event work to a few adds and compares.
#[derive(Debug, Clone, Copy)]
pub struct Tally {
    events: u64,
    on: u64,
    max_x: u16,
    max_y: u16,
    sum_x: u64,
    sum_y: u64,
    /// Sum of the times of the finished runs of equal times.
    sum_t: i128,
    /// Whether `t_first` holds the first event's time (it does once a run was started).
    started: bool,
    t_first: i64,
    /// The time of the current run (`i64::MIN` before the first event).
    t_last: i64,
    /// Events of the current run of equal times, not yet in `sum_t`.
    run: u64,
    /// Time steps that go back (`t` below the previous event's).
    backwards: u64,
}

impl Default for Tally {
    fn default() -> Self {
        Self {
            events: 0,
            on: 0,
            max_x: 0,
            max_y: 0,
            sum_x: 0,
            sum_y: 0,
            sum_t: 0,
            started: false,
            t_first: i64::MIN,
            t_last: i64::MIN,
            run: 0,
            backwards: 0,
        }
    }
}

impl Tally {
    pub fn new() -> Self {
        Self::default()
    }

    /// One event.
    #[inline(always)]
    pub fn put(&mut self, x: u16, y: u16, t: i64, p: u8) {
        self.time(t, 1);
        self.on += p as u64;
        self.max_x = self.max_x.max(x);
        self.max_y = self.max_y.max(y);
        self.sum_x += x as u64;
        self.sum_y += y as u64;
    }

    /// `mask.count_ones()` events at `x = base + i` for every set bit `i` of `mask`, all in
    /// row `y` at time `t` with polarity `p` (`mask != 0`; every `x` fits in `u16`).
    #[inline(always)]
    pub fn put_mask(&mut self, base: u32, mask: u32, y: u16, t: i64, p: u8) {
        let n = mask.count_ones() as u64;
        self.time(t, n);
        // Sum of the set bits' indices: bit k of an index is set for the bits of
        // `mask & K[k]`.
        let idx = (mask & 0xAAAA_AAAA).count_ones()
            + 2 * (mask & 0xCCCC_CCCC).count_ones()
            + 4 * (mask & 0xF0F0_F0F0).count_ones()
            + 8 * (mask & 0xFF00_FF00).count_ones()
            + 16 * (mask & 0xFFFF_0000).count_ones();
        self.on += p as u64 * n;
        let top = (base + 31 - mask.leading_zeros()) as u16;
        self.max_x = self.max_x.max(top);
        self.max_y = self.max_y.max(y);
        self.sum_x += base as u64 * n + idx as u64;
        self.sum_y += y as u64 * n;
    }

    /// A run of events at one time `t`, folded by the caller ([`Run`]; `run.n > 0`): the
    /// same as [`Tally::put`] for each of them, with one time comparison for all.
    #[inline(always)]
    pub fn put_run(&mut self, t: i64, run: &Run) {
        self.time(t, run.n);
        self.on += run.on;
        self.max_x = self.max_x.max(run.max_x);
        self.max_y = self.max_y.max(run.max_y);
        self.sum_x += run.sum_x;
        self.sum_y += run.sum_y;
    }

    #[inline(always)]
    fn time(&mut self, t: i64, n: u64) {
        if t != self.t_last {
            self.new_run(t);
        }
        self.run += n;
        self.events += n;
    }

    #[inline(never)]
    fn new_run(&mut self, t: i64) {
        if self.started {
            self.backwards += (t < self.t_last) as u64;
            self.sum_t += self.t_last as i128 * self.run as i128;
        } else {
            self.started = true;
            self.t_first = t;
        }
        self.t_last = t;
        self.run = 0;
    }

    /// The summary so far and the backward time steps among its events.
    pub fn finish(&self) -> (EventSummary, u64) {
        let any = self.events > 0;
        // Only events at `i64::MIN` leave `started` unset (their times equal the initial
        // `t_last`).
        let t_first = if self.started { self.t_first } else { i64::MIN };
        let s = EventSummary {
            events: self.events,
            on: self.on,
            off: self.events - self.on,
            max_x: any.then_some(self.max_x),
            max_y: any.then_some(self.max_y),
            sum_x: self.sum_x,
            sum_y: self.sum_y,
            sum_t: self.sum_t + self.t_last as i128 * self.run as i128,
            t_first: any.then_some(t_first),
            t_last: any.then_some(self.t_last),
        };
        (s, self.backwards)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tally_equals_batch_summary() {
        let mut e = Events::new();
        let mut t = Tally::new();
        for (i, &(x, y, ts, p)) in [(3u16, 1u16, 10i64, 1u8), (5, 2, 10, 0), (1, 0, 7, 1)]
            .iter()
            .enumerate()
        {
            e.push(x, y, ts, p);
            t.put(x, y, ts, p);
            assert_eq!(t.finish().0.events, i as u64 + 1);
        }
        // Vector: base 100, bits 0, 3, 31 at t 9.
        t.put_mask(100, 1 | 8 | (1 << 31), 4, 9, 1);
        for x in [100, 103, 131] {
            e.push(x, 4, 9, 1);
        }
        let mut s = EventSummary::default();
        s.add(&e);
        assert_eq!(t.finish(), (s, 1));
    }

    #[test]
    fn runs_equal_events_one_by_one() {
        let evs = [
            (3u16, 1u16, 10i64, 1u8),
            (5, 2, 10, 0),
            (9, 7, 10, 1),
            (1, 0, 7, 1),
        ];
        let (mut one, mut runs) = (Tally::new(), Tally::new());
        let mut r = Run::default();
        for (i, &(x, y, t, p)) in evs.iter().enumerate() {
            one.put(x, y, t, p);
            r.put(x, y, p);
            if evs.get(i + 1).is_none_or(|e| e.2 != t) {
                r.flush(t, &mut runs);
            }
        }
        assert_eq!(r, Run::default());
        assert_eq!(runs.finish(), one.finish());
        assert_eq!(runs.finish().1, 1);
    }

    #[test]
    fn tally_of_events_at_the_lowest_time() {
        let mut t = Tally::new();
        t.put(1, 2, i64::MIN, 0);
        t.put(3, 4, i64::MIN, 1);
        let (s, back) = t.finish();
        assert_eq!(
            (s.events, s.t_first, s.t_last, back),
            (2, Some(i64::MIN), Some(i64::MIN), 0)
        );
        assert_eq!(s.sum_t, 2 * i64::MIN as i128);
        assert_eq!(Tally::new().finish().0, EventSummary::default());
    }
}
