//! The coverage matte from snow fed in pieces: the same figures as [`coverage_matte`]
//! (the per-pixel union of the presence intervals, measured within the exposure), with
//! memory bounded by the snow of one max-occlusion span `m` plus one piece instead of
//! every event within `max(w, m)` of the exposure (issue 20: the demo's ~2.3e6 events per
//! matte, ~90 MB, held twice with two workers).
//!
//! An event's interval `[t - w, end]` is final once the stream has been seen past `t + m`
//! (the ON..OFF pairing looks back at most `m`, [`SnowTrack`]); final events are merged
//! into the per-pixel running interval in stream order, as [`covered_us`] does over the
//! whole batch, and dropped.
//!
//! [`coverage_matte`]: super::coverage_matte
//! [`covered_us`]: crate::composite::covered_us

use super::snow::Matte;
use super::RenderError;
use crate::composite::presence::SnowTrack;
use crate::composite::PresenceParams;
use crate::events::{Events, Micros, SensorSize};

/// The coverage matte of exposure `[t0, t1]`, fed with time-sorted placed snow in pieces.
#[derive(Debug)]
pub struct MatteStream {
    size: SensorSize,
    t0: i64,
    t1: i64,
    m: i64,
    track: SnowTrack,
    /// Time of the last event pushed.
    last_t: Option<i64>,
    /// Global index of the next event to merge.
    next: u64,
    /// Per pixel the current merged interval (`(MAX, MIN)`: none yet).
    cur: Vec<(i64, i64)>,
    covered: Vec<u64>,
}

impl MatteStream {
    /// A matte of `[t0, t1]` (`t1 > t0`) for placed snow in a `size` frame; `capacity`:
    /// the events expected held at once (those of about `m`), reserved up front.
    pub fn new(
        size: SensorSize,
        t0: Micros,
        t1: Micros,
        params: PresenceParams,
        capacity: usize,
    ) -> Result<Self, RenderError> {
        if t1 <= t0 {
            return Err(RenderError::Exposure { t0: t0.0, t1: t1.0 });
        }
        let npx = size.pixels();
        Ok(Self {
            size,
            t0: t0.0,
            t1: t1.0,
            m: params.max_occlusion.0,
            track: SnowTrack::new(size, params, capacity),
            last_t: None,
            next: 0,
            cur: vec![(i64::MAX, i64::MIN); npx],
            covered: vec![0; npx],
        })
    }

    /// The next piece of the stream (time-sorted, after the pieces before; events outside
    /// the frame are ignored).
    pub fn push(&mut self, ev: &Events) {
        self.push_range(ev, 0..ev.len());
    }

    /// [`MatteStream::push`] of `ev[range]`.
    pub fn push_range(&mut self, ev: &Events, range: std::ops::Range<usize>) {
        let (w, h) = (self.size.width, self.size.height);
        for i in range.clone() {
            if ev.x[i] < w && ev.y[i] < h {
                self.track.push(ev.x[i], ev.y[i], ev.t[i], ev.p[i]);
            }
        }
        if let Some(&t) = ev.t[range].last() {
            self.last_t = Some(t);
        }
        // Events before last_t - m are final: no OFF still to come pairs with them.
        if let Some(last) = self.last_t {
            self.merge_until(last.saturating_sub(self.m));
        }
    }

    /// The matte, once every piece is in.
    pub fn finish(mut self) -> Matte {
        self.merge_until(i64::MAX);
        let (t0, t1) = (self.t0, self.t1);
        let measure = |(a, b): (i64, i64)| -> u64 { (b.min(t1) - a.max(t0)).max(0) as u64 };
        for (px, c) in self.cur.iter().enumerate() {
            if c.1 != i64::MIN {
                self.covered[px] += measure(*c);
            }
        }
        Matte {
            width: self.size.width as usize,
            height: self.size.height as usize,
            covered_us: self
                .covered
                .into_iter()
                .map(|c| c.min(u32::MAX as u64) as u32)
                .collect(),
            exposure_us: t1 - t0,
        }
    }

    /// Merge the held events with time `< limit` (all with `i64::MAX`) and drop them.
    fn merge_until(&mut self, limit: i64) {
        let (t0, t1) = (self.t0, self.t1);
        let measure = |(a, b): (i64, i64)| -> u64 { (b.min(t1) - a.max(t0)).max(0) as u64 };
        let base = self.track.base();
        let mut i = (self.next - base) as usize;
        while i < self.track.len() && (limit == i64::MAX || self.track.t[i] < limit) {
            let px = self.size.index(self.track.x[i], self.track.y[i]);
            let (a, b) = self.track.interval_at(i);
            let c = &mut self.cur[px];
            if c.1 == i64::MIN {
                *c = (a, b);
            } else if a <= c.1 {
                c.1 = c.1.max(b);
            } else {
                self.covered[px] += measure(*c);
                *c = (a, b);
            }
            i += 1;
        }
        self.next = base + i as u64;
        self.track.evict_before(self.next);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::composite::covered_us;
    use rand::{Rng, SeedableRng};

    #[test]
    fn pieces_give_the_whole_batch_figures() {
        let size = SensorSize::new(12, 9);
        let params = PresenceParams {
            overlap_window: Micros(300),
            max_occlusion: Micros(4_000),
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut ev = Events::new();
        let mut t = 0i64;
        for _ in 0..20_000 {
            t += rng.random_range(0..4);
            // Runs of ON then OFF at few pixels, so that pairs and chains form.
            ev.push(
                rng.random_range(0..12),
                rng.random_range(0..9),
                t,
                rng.random_range(0..2),
            );
        }
        let (t0, t1) = (Micros(10_000), Micros(25_000));
        let whole = covered_us(&ev, size, t0, t1, params);
        assert!(whole.iter().any(|&c| c > 0) && whole.iter().any(|&c| c < 15_000));
        for piece in [1usize, 37, 1_000, 50_000] {
            let mut s = MatteStream::new(size, t0, t1, params, piece.min(5_000)).unwrap();
            for k in (0..ev.len()).step_by(piece) {
                s.push(&ev.slice(k..(k + piece).min(ev.len())));
            }
            let m = s.finish();
            assert_eq!(m.covered_us, whole, "piece {piece}");
            assert_eq!(m.exposure_us, 15_000);
        }
        assert!(MatteStream::new(size, t1, t0, params, 0).is_err());
    }
}
