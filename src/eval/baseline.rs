//! The paper's model-based de-snowing baseline (its Algorithm 1, spec/baseline.md).
//!
//! A flake brighter than the background leaves a pixel with OFF events; undoing the
//! log-intensity changes of the events recorded after the frame recovers the background:
//! `ln I_b = ln I_r + C * S(x)` per pixel, applied to the three channels alike.
//!
//! * `S(x)` is the lowest prefix sum of the signed polarities (`+1` ON, `-1` OFF) of the
//!   pixel's events in `[t_r, t_r + window)`, in time order (never above 0): the
//!   background is the darkest state the pixel reaches once the flake has left. This is
//!   the paper's `- C * sum p` with the bright-flake prior made robust to flakes that
//!   arrive after the frame (their ON-then-OFF pair sums to 0 and is ignored).
//! * [`Motion::Static`] accumulates every event at its pixel.
//! * [`Motion::Streak`] (default, for moving backgrounds) first runs the velocity-hypothesis
//!   search: for each event, its neighbours within `radius_px` and `neighbour_us` are
//!   projected on 8 line orientations uniformly spaced over `[0, pi)`; the orientation
//!   with the most neighbours within `line_px` of the line wins. Events whose winning line
//!   holds fewer than `min_support` neighbours are not on a flake streak (background
//!   texture, noise) and are not accumulated; the streak events are accumulated at their
//!   pixels (the constant-velocity warp is the identity over the short window).

use crate::events::{Events, Micros};
use image::{Rgb, RgbImage};

/// How events are selected for accumulation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Motion {
    /// Every event of the window, at its pixel.
    Static,
    /// Only events on a flake streak found by the 8-orientation search.
    Streak,
}

/// Parameters of the baseline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaselineParams {
    /// Contrast threshold `C` (log intensity per event).
    pub contrast: f64,
    /// Accumulation window after the frame.
    pub window: Micros,
    pub motion: Motion,
    /// Neighbourhood radius of the streak search (pixels).
    pub radius_px: i32,
    /// Neighbourhood half-width in time of the streak search.
    pub neighbour_us: i64,
    /// Largest distance from the hypothesised line for a neighbour to count (pixels).
    pub line_px: f64,
    /// Neighbours on the winning line needed for an event to count as snow.
    pub min_support: u32,
}

impl Default for BaselineParams {
    fn default() -> Self {
        BaselineParams {
            contrast: 0.2,
            window: Micros(5_000),
            motion: Motion::Streak,
            radius_px: 3,
            neighbour_us: 2_000,
            line_px: 0.75,
            min_support: 2,
        }
    }
}

/// Number of line orientations tried (uniform over `[0, pi)`).
pub const ORIENTATIONS: usize = 8;

/// Events bucketed per pixel (CSR), each bucket in time order.
struct PixelIndex {
    start: Vec<u32>,
    order: Vec<u32>,
}

fn index_pixels(ev: &Events, sel: &[u32], w: usize, h: usize) -> PixelIndex {
    let mut count = vec![0u32; w * h + 1];
    for &i in sel {
        count[ev.y[i as usize] as usize * w + ev.x[i as usize] as usize + 1] += 1;
    }
    for k in 1..count.len() {
        count[k] += count[k - 1];
    }
    let mut fill = count.clone();
    let mut order = vec![0u32; sel.len()];
    for &i in sel {
        let px = ev.y[i as usize] as usize * w + ev.x[i as usize] as usize;
        order[fill[px] as usize] = i;
        fill[px] += 1;
    }
    PixelIndex {
        start: count,
        order,
    }
}

/// For each selected event: the winning orientation index and its support.
pub fn streak_search(
    ev: &Events,
    sel: &[u32],
    w: usize,
    h: usize,
    p: &BaselineParams,
) -> Vec<(u8, u32)> {
    let idx = index_pixels(ev, sel, w, h);
    let dirs: Vec<(f64, f64)> = (0..ORIENTATIONS)
        .map(|k| {
            let a = k as f64 * std::f64::consts::PI / ORIENTATIONS as f64;
            (a.cos(), a.sin())
        })
        .collect();
    let r = p.radius_px;
    sel.iter()
        .map(|&i| {
            let i = i as usize;
            let (x0, y0, t0) = (ev.x[i] as i32, ev.y[i] as i32, ev.t[i]);
            let mut counts = [0u32; ORIENTATIONS];
            for dy in -r..=r {
                for dx in -r..=r {
                    let (x, y) = (x0 + dx, y0 + dy);
                    if x < 0 || y < 0 || x >= w as i32 || y >= h as i32 || (dx == 0 && dy == 0) {
                        continue;
                    }
                    let px = y as usize * w + x as usize;
                    let bucket = &idx.order[idx.start[px] as usize..idx.start[px + 1] as usize];
                    let near = bucket
                        .iter()
                        .filter(|&&j| (ev.t[j as usize] - t0).abs() <= p.neighbour_us)
                        .count() as u32;
                    if near == 0 {
                        continue;
                    }
                    for (k, &(c, s)) in dirs.iter().enumerate() {
                        if (dx as f64 * s - dy as f64 * c).abs() <= p.line_px {
                            counts[k] += near;
                        }
                    }
                }
            }
            let (k, &best) = counts
                .iter()
                .enumerate()
                .max_by_key(|&(k, &c)| (c, std::cmp::Reverse(k)))
                .unwrap_or((0, &0));
            (k as u8, best)
        })
        .collect()
}

/// Per-pixel lowest prefix sum of the signed polarities of `sel` (time order), <= 0.
pub fn min_prefix(ev: &Events, sel: &[u32], w: usize, h: usize) -> Vec<i32> {
    let idx = index_pixels(ev, sel, w, h);
    (0..w * h)
        .map(|px| {
            let mut s = 0i32;
            let mut m = 0i32;
            for &j in &idx.order[idx.start[px] as usize..idx.start[px + 1] as usize] {
                s += if ev.p[j as usize] == 1 { 1 } else { -1 };
                m = m.min(s);
            }
            m
        })
        .collect()
}

/// De-snow one image with the events after its frame time `t_r`. Events outside the image
/// or the window are ignored; `ev` must be time-sorted.
pub fn desnow(snowy: &RgbImage, ev: &Events, t_r: Micros, p: &BaselineParams) -> RgbImage {
    let (w, h) = (snowy.width() as usize, snowy.height() as usize);
    let r = ev.window_range(t_r, t_r + p.window);
    let mut sel: Vec<u32> = r
        .filter(|&i| (ev.x[i] as usize) < w && (ev.y[i] as usize) < h)
        .map(|i| i as u32)
        .collect();
    if p.motion == Motion::Streak {
        let s = streak_search(ev, &sel, w, h, p);
        sel = sel
            .iter()
            .zip(&s)
            .filter(|(_, &(_, n))| n >= p.min_support)
            .map(|(&i, _)| i)
            .collect();
    }
    let m = min_prefix(ev, &sel, w, h);
    RgbImage::from_fn(w as u32, h as u32, |x, y| {
        let k = m[y as usize * w + x as usize];
        let px = snowy.get_pixel(x, y).0;
        if k == 0 {
            return Rgb(px);
        }
        let g = (p.contrast * k as f64).exp();
        Rgb(px.map(|v| (v as f64 * g).round().clamp(0.0, 255.0) as u8))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line_events(n: u16, y: u16, t0: i64) -> Events {
        let mut e = Events::new();
        for x in 0..n {
            e.push(10 + x, y, t0 + x as i64 * 10, 0);
        }
        e
    }

    #[test]
    fn a_horizontal_streak_wins_orientation_zero() {
        let e = line_events(8, 20, 1000);
        let sel: Vec<u32> = (0..e.len() as u32).collect();
        let s = streak_search(&e, &sel, 64, 64, &BaselineParams::default());
        assert!(s.iter().all(|&(k, _)| k == 0), "{s:?}");
        assert!(s[4].1 >= 6);
    }

    #[test]
    fn a_vertical_streak_wins_orientation_four() {
        let mut e = Events::new();
        for y in 0..8 {
            e.push(30, 5 + y, 1000 + y as i64, 1);
        }
        let sel: Vec<u32> = (0..e.len() as u32).collect();
        let s = streak_search(&e, &sel, 64, 64, &BaselineParams::default());
        assert_eq!(s[4].0, 4);
    }

    #[test]
    fn static_undo_recovers_the_background() {
        let snowy = RgbImage::from_pixel(4, 4, Rgb([200, 100, 50]));
        let mut e = Events::new();
        e.push(1, 1, 100, 0);
        e.push(1, 1, 200, 0);
        e.push(2, 2, 150, 1); // a flake arriving after the frame and leaving: ignored
        e.push(2, 2, 300, 0);
        let p = BaselineParams {
            motion: Motion::Static,
            ..Default::default()
        };
        let out = desnow(&snowy, &e, Micros(0), &p);
        let g = (-0.4f64).exp();
        assert_eq!(
            out.get_pixel(1, 1).0,
            [
                (200.0 * g).round() as u8,
                (100.0 * g).round() as u8,
                (50.0 * g).round() as u8
            ]
        );
        assert_eq!(out.get_pixel(2, 2).0, [200, 100, 50]);
        assert_eq!(out.get_pixel(0, 0).0, [200, 100, 50]);
    }

    #[test]
    fn isolated_events_are_not_streaks() {
        let snowy = RgbImage::from_pixel(32, 32, Rgb([100, 100, 100]));
        let mut e = Events::new();
        e.push(3, 3, 100, 0);
        e.push(20, 25, 200, 0);
        let out = desnow(&snowy, &e, Micros(0), &BaselineParams::default());
        assert_eq!(out, snowy);
    }
}
