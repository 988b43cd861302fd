//! EVSnow's voxel grid (uzh-rpg/EVSnow `event_utils.py`, as spec/formats.md pins it down):
//! `B = 10` bins, shape (H, W, B) f32, the first 10 ms of a sample's events, each event
//! adding its polarity (-1/+1) **unweighted** to both bins `floor(t_norm)` and
//! `floor(t_norm) + 1` (the second only when `< B`); all zeros if the kept polarities
//! (0/1) sum to 0.

use crate::events::{Events, SensorSize};

/// Number of temporal bins.
pub const BINS: usize = 10;
/// Events kept after the first one, µs.
pub const SPAN_US: i64 = 10_000;

/// The grid as a row-major (H, W, B) array. `ev` must be time-sorted; events outside
/// `size` are ignored.
pub fn evsnow_voxel(ev: &Events, size: SensorSize) -> Vec<f32> {
    let (w, h) = (size.width as usize, size.height as usize);
    let mut grid = vec![0f32; w * h * BINS];
    let Some(&t_first) = ev.t.first() else {
        return grid;
    };
    let n = ev.t.partition_point(|&t| t <= t_first + SPAN_US);
    if ev.p[..n].iter().map(|&p| p as u64).sum::<u64>() == 0 {
        return grid;
    }
    let t0 = ev.t[0];
    let t1 = ev.t[n - 1];
    let dt = if t1 == t0 { 1.0 } else { (t1 - t0) as f64 };
    let scale = (BINS as f64 - 1.0) / dt;
    for i in 0..n {
        let (x, y) = (ev.x[i] as usize, ev.y[i] as usize);
        if x >= w || y >= h {
            continue;
        }
        let pol = if ev.p[i] > 0 { 1.0f32 } else { -1.0 };
        // `tn >= 0` (times are sorted from `t0`), so truncation is the floor: no libm
        // call per event.
        let tn = (ev.t[i] - t0) as f64 * scale;
        let b = tn as usize;
        let base = (y * w + x) * BINS;
        if b < BINS {
            grid[base + b] += pol;
        }
        if b + 1 < BINS {
            grid[base + b + 1] += pol;
        }
    }
    grid
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ev(v: &[(u16, u16, i64, u8)]) -> Events {
        let mut e = Events::new();
        for &(x, y, t, p) in v {
            e.push(x, y, t, p);
        }
        e
    }

    #[test]
    fn both_bins_unweighted_and_window() {
        let s = SensorSize::new(4, 3);
        // t_norm: 0 -> bins 0,1; 4500 of 9000 -> 4.5 -> bins 4,5; last -> bin 9 only.
        let e = ev(&[
            (1, 2, 1000, 1),
            (1, 2, 5500, 0),
            (0, 0, 10_000, 1),
            (3, 1, 11_001, 1),
        ]);
        let g = evsnow_voxel(&e, s);
        let at = |x: usize, y: usize, b: usize| g[(y * 4 + x) * BINS + b];
        assert_eq!((at(1, 2, 0), at(1, 2, 1)), (1.0, 1.0));
        assert_eq!((at(1, 2, 4), at(1, 2, 5)), (-1.0, -1.0));
        assert_eq!(at(0, 0, 9), 1.0);
        assert_eq!(g.iter().map(|v| v.abs()).sum::<f32>(), 5.0);
        // the event 10001 µs after the first is outside the 10 ms span
        assert_eq!(at(3, 1, 9), 0.0);
    }

    #[test]
    fn zero_polarity_sum_gives_zeros() {
        let s = SensorSize::new(2, 2);
        let g = evsnow_voxel(&ev(&[(0, 0, 5, 0), (1, 1, 9, 0)]), s);
        assert!(g.iter().all(|&v| v == 0.0));
        let g = evsnow_voxel(&ev(&[(0, 0, 5, 1)]), s);
        assert_eq!((g[0], g[1]), (1.0, 1.0));
    }
}
