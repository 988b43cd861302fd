//! Shared by the composite tests: a slow, obviously correct reference of spec §4–§6
//! (per pixel, event by event, interval lists) and random inputs.
#![allow(dead_code)]

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use snowkey::composite::{Blend, CompositeParams, Counts, Frame, Polarity};
use snowkey::{Events, SensorSize};

/// Occluded intervals of one pixel from its snow events `(t, p)` in stream order.
pub fn pixel_intervals(ev: &[(i64, u8)], w: i64, m: i64) -> Vec<(i64, i64)> {
    let mut out = Vec::new();
    for &(t, _) in ev {
        out.push((t - w, t + w));
    }
    let mut prev_off: isize = -1;
    for j in 0..ev.len() {
        if ev[j].1 != 0 {
            continue;
        }
        let t_off = ev[j].0;
        let start = ((prev_off + 1) as usize..j).find(|&k| ev[k].1 == 1 && t_off - ev[k].0 <= m);
        if let Some(k) = start {
            out.push((ev[k].0, t_off));
        }
        prev_off = j as isize;
    }
    out
}

/// All occluded intervals, per pixel (row-major).
pub fn all_intervals(snow: &Events, size: SensorSize, w: i64, m: i64) -> Vec<Vec<(i64, i64)>> {
    let mut per: Vec<Vec<(i64, u8)>> = vec![Vec::new(); size.pixels()];
    for i in 0..snow.len() {
        per[size.index(snow.x[i], snow.y[i])].push((snow.t[i], snow.p[i]));
    }
    per.iter().map(|e| pixel_intervals(e, w, m)).collect()
}

pub fn inside(iv: &[(i64, i64)], t: i64) -> bool {
    iv.iter().any(|&(a, b)| a <= t && t <= b)
}

/// Measure of the union of `iv` intersected with `[t0, t1]`, by brute force over µs
/// (the union of closed integer intervals: count unit segments `[u, u+1]` inside one).
pub fn covered_brute(iv: &[(i64, i64)], t0: i64, t1: i64) -> u32 {
    let mut n = 0;
    for u in t0..t1 {
        if iv.iter().any(|&(a, b)| a <= u && u < b) {
            n += 1;
        }
    }
    n
}

pub fn ref_keep_snow(l: f64, b: f64, p: &CompositeParams) -> (bool, bool) {
    let l_occ = match p.blend {
        Blend::Over => (1.0 - p.alpha) * l + p.alpha * b,
        Blend::Additive => (l + p.alpha * b).min(1.0),
    };
    let d = ((l_occ + 1e-3).ln() - (l + 1e-3).ln()).abs();
    let keep = d > p.contrast;
    (keep, keep && p.polarity == Polarity::Physical && l_occ < l)
}

/// The reference compositor. Returns (events, labels, counts).
pub fn reference(
    bg: &Events,
    snow: &Events,
    frame: &Frame,
    p: &CompositeParams,
) -> (Events, Vec<u8>, Counts) {
    let size = frame.size;
    let iv = all_intervals(snow, size, p.overlap_window_us, p.max_occlusion_us);
    let mut c = Counts::default();
    // (t, source, index, x, y, p)
    let mut out: Vec<(i64, u8, usize, u16, u16, u8)> = Vec::new();
    let stream = p.thinning.as_ref().map(|k| k.stream());
    for i in 0..bg.len() {
        let px = size.index(bg.x[i], bg.y[i]);
        if inside(&iv[px], bg.t[i]) {
            c.background_dropped += 1;
            continue;
        }
        if let Some(s) = &stream {
            let k = frame.keep_probability.as_ref().unwrap()[px];
            let keep = s.uniform(i as u64) < k;
            if !keep {
                c.background_dropped += 1;
                c.background_thinned += 1;
                continue;
            }
        }
        c.background_kept += 1;
        out.push((bg.t[i], 0, i, bg.x[i], bg.y[i], bg.p[i]));
    }
    let mut last: std::collections::HashMap<(usize, u8), i64> = Default::default();
    for i in 0..snow.len() {
        let px = size.index(snow.x[i], snow.y[i]);
        let (t, pol) = (snow.t[i], snow.p[i]);
        if p.refractory_us > 0 {
            if let Some(&l) = last.get(&(px, pol)) {
                if t - l < p.refractory_us {
                    c.snow_refractory += 1;
                    c.snow_dropped += 1;
                    continue;
                }
            }
            last.insert((px, pol), t);
        }
        let (keep, inv) = ref_keep_snow(frame.luminance[px], frame.brightness[px], p);
        if !keep {
            c.snow_dropped += 1;
            continue;
        }
        c.snow_kept += 1;
        out.push((
            t,
            1,
            i,
            snow.x[i],
            snow.y[i],
            if inv { 1 - pol } else { pol },
        ));
    }
    out.sort_by_key(|e| (e.0, e.1, e.2));
    let mut ev = Events::new();
    let mut labels = Vec::new();
    for e in out {
        ev.push(e.3, e.4, e.0, e.5);
        labels.push(e.1);
    }
    (ev, labels, c)
}

/// Random sorted stream on a small sensor: many equal timestamps, OFF-only pixels (pixel 0
/// gets only OFF), events before `t_start` so flakes are present at the window start.
pub fn random_stream(rng: &mut ChaCha8Rng, size: SensorSize, n: usize, span: i64) -> Events {
    let mut t: Vec<i64> = (0..n).map(|_| rng.random_range(-span / 4..span)).collect();
    if rng.random_bool(0.3) {
        // Coarse times: lots of ties.
        for v in &mut t {
            *v = (*v / 300) * 300;
        }
    }
    t.sort();
    let mut ev = Events::with_capacity(n);
    for &ti in &t {
        let x = rng.random_range(0..size.width);
        let y = rng.random_range(0..size.height);
        let p = if x == 0 && y == 0 {
            0
        } else {
            rng.random_range(0..2u8)
        };
        ev.push(x, y, ti, p);
    }
    ev
}

pub fn random_frame(rng: &mut ChaCha8Rng, size: SensorSize, thinning: bool) -> Frame {
    let n = size.pixels();
    let lum = (0..n)
        .map(|_| {
            if rng.random_bool(0.2) {
                1.0
            } else {
                rng.random::<f64>()
            }
        })
        .collect();
    let bri = (0..n).map(|_| rng.random::<f64>()).collect();
    Frame {
        size,
        luminance: lum,
        brightness: bri,
        keep_probability: thinning.then(|| (0..n).map(|_| rng.random::<f64>()).collect()),
    }
}

pub fn random_params(rng: &mut ChaCha8Rng, thinning: bool) -> CompositeParams {
    CompositeParams {
        contrast: rng.random_range(0.0..0.6),
        overlap_window_us: rng.random_range(1..800),
        max_occlusion_us: rng.random_range(1..12_000),
        alpha: rng.random_range(0.0..=1.0),
        blend: if rng.random_bool(0.5) {
            Blend::Over
        } else {
            Blend::Additive
        },
        polarity: if rng.random_bool(0.5) {
            Polarity::Recorded
        } else {
            Polarity::Physical
        },
        refractory_us: if rng.random_bool(0.5) {
            0
        } else {
            rng.random_range(1..3000)
        },
        thinning: thinning.then(|| {
            snowkey::composite::ThinningKey::new(
                rng.random(),
                "seq",
                format!("{}", rng.random::<u8>()),
            )
        }),
    }
}

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}
