//! Synthetic event streams for benchmarks, round-trip tests and fuzz seeds: rows of
//! nearby pixels firing together (so EVT 3.0 vectors form), isolated events, time steps of
//! a few µs and occasional long gaps. Deterministic for a seed.

use crate::events::{Events, SensorSize};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Parameters of [`synthetic_stream`].
#[derive(Debug, Clone, Copy)]
pub struct SynthOptions {
    pub size: SensorSize,
    /// Time of the first event (µs).
    pub t0: i64,
    /// Probability that a group is a run of neighbouring pixels (else a single event).
    pub run_fraction: f64,
    /// Probability of a gap of up to `long_gap_us` between groups.
    pub gap_probability: f64,
    pub long_gap_us: i64,
}

impl Default for SynthOptions {
    fn default() -> Self {
        Self {
            size: SensorSize::new(1280, 720),
            t0: 0,
            run_fraction: 0.6,
            gap_probability: 0.0,
            long_gap_us: 0,
        }
    }
}

/// `n` time-sorted events inside `opts.size`.
pub fn synthetic_stream(n: usize, seed: u64, opts: &SynthOptions) -> Events {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (w, h) = (
        opts.size.width.max(1) as u32,
        opts.size.height.max(1) as u32,
    );
    let mut e = Events::with_capacity(n);
    let mut t = opts.t0;
    while e.len() < n {
        t += rng.random_range(0..3);
        if opts.gap_probability > 0.0 && rng.random_bool(opts.gap_probability) {
            t += rng.random_range(0..=opts.long_gap_us);
        }
        let y = rng.random_range(0..h) as u16;
        let p = rng.random_range(0..2u8);
        let mut x = rng.random_range(0..w);
        if rng.random_bool(opts.run_fraction) {
            let len = rng.random_range(2..24);
            for _ in 0..len {
                if x >= w || e.len() >= n {
                    break;
                }
                e.push(x as u16, y, t, p);
                x += rng.random_range(1..3);
            }
        } else {
            e.push(x as u16, y, t, p);
        }
    }
    e
}
