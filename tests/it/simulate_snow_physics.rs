//! The simulated snow looks like snow: streaks in x-y-t, ON on the leading edge and OFF on
//! the trailing edge, ON before OFF at a pixel, occlusion growing with density.

use snowkey::composite::presence::{covered_us, PresenceParams};
use snowkey::simulate::{simulate_snow_to_events, CameraParams, SnowParams};
use snowkey::{Events, Micros, SensorSize};

fn noiseless(p: SnowParams) -> SnowParams {
    SnowParams {
        camera: CameraParams {
            background_rate_hz: 0.0,
            hot_pixels: 0,
            ..p.camera
        },
        ..p
    }
}

/// One big flake falling with a sideways wind, no gusts or flutter.
fn one_flake(seed: u64, wind: f64) -> SnowParams {
    noiseless(SnowParams {
        size: SensorSize::new(400, 400),
        duration: Micros(60_000),
        seed,
        density: 1.0,
        flake_size: (6.0, 6.0),
        depth: (1.0, 1.0),
        speed: 900.0,
        speed_jitter: 0.0,
        wind,
        gust: 0.0,
        flutter: 0.0,
        ..SnowParams::default()
    })
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// Least-squares line `y = a + b t`; returns (b, r^2).
fn fit(t: &[f64], y: &[f64]) -> (f64, f64) {
    let (mt, my) = (mean(t), mean(y));
    let stt: f64 = t.iter().map(|v| (v - mt).powi(2)).sum();
    let sty: f64 = t.iter().zip(y).map(|(a, b)| (a - mt) * (b - my)).sum();
    let syy: f64 = y.iter().map(|v| (v - my).powi(2)).sum();
    let b = sty / stt;
    (b, sty * sty / (stt * syy))
}

/// Centroid of the ON and OFF events of each 2 ms bin: (t, x_on, y_on, x_off, y_off).
fn centroids(e: &Events) -> Vec<(f64, f64, f64, f64, f64)> {
    let mut out = Vec::new();
    let mut t0 = 2_000;
    while t0 + 2_000 <= *e.t.last().unwrap() {
        let r = e.window_range(Micros(t0), Micros(t0 + 2_000));
        let (mut on, mut off) = (vec![], vec![]);
        for i in r {
            let v = (e.x[i] as f64, e.y[i] as f64);
            if e.p[i] == 1 {
                on.push(v)
            } else {
                off.push(v)
            }
        }
        let inner = |i: usize| (20..380).contains(&e.x[i]) && (20..380).contains(&e.y[i]);
        let r = e.window_range(Micros(t0), Micros(t0 + 2_000));
        if on.len() > 5 && off.len() > 5 && r.clone().all(inner) {
            let c = |v: &[(f64, f64)]| {
                let n = v.len() as f64;
                (
                    v.iter().map(|a| a.0).sum::<f64>() / n,
                    v.iter().map(|a| a.1).sum::<f64>() / n,
                )
            };
            let (a, b) = (c(&on), c(&off));
            out.push((t0 as f64 + 1_000.0, a.0, a.1, b.0, b.1));
        }
        t0 += 2_000;
    }
    out
}

#[test]
fn one_flake_draws_a_straight_streak_in_xyt_with_its_fall_velocity() {
    let mut fitted = 0;
    for seed in 0..6 {
        let p = one_flake(seed, 300.0);
        let e = simulate_snow_to_events(&p).unwrap();
        let c = centroids(&e);
        if c.len() < 8 {
            continue; // the flake was near an edge and left early
        }
        fitted += 1;
        let t: Vec<f64> = c.iter().map(|v| v.0 * 1e-6).collect();
        let y: Vec<f64> = c.iter().map(|v| v.2).collect();
        let x: Vec<f64> = c.iter().map(|v| v.1).collect();
        let (vy, r2y) = fit(&t, &y);
        let (vx, r2x) = fit(&t, &x);
        assert!(r2y > 0.99 && r2x > 0.98, "seed {seed}: r2 {r2y} {r2x}");
        assert!((vy - 900.0).abs() < 45.0, "seed {seed}: vy {vy}");
        assert!((vx - 300.0).abs() < 30.0, "seed {seed}: vx {vx}");
    }
    assert!(fitted >= 3, "only {fitted} seeds gave a full streak");
}

#[test]
fn on_events_lead_and_off_events_trail_in_the_fall_direction() {
    for (wind, sign_x) in [(400.0, 1.0), (-400.0, -1.0)] {
        let mut n = 0;
        for seed in 0..6 {
            let c = centroids(&simulate_snow_to_events(&one_flake(seed, wind)).unwrap());
            for &(_, xon, yon, xoff, yoff) in &c {
                // Falling down (+y): ON below OFF; drifting with the wind: ON downwind.
                assert!(yon > yoff + 1.0, "seed {seed}: ON y {yon} OFF y {yoff}");
                assert!(
                    sign_x * (xon - xoff) > 0.0,
                    "seed {seed}: ON x {xon} OFF x {xoff}"
                );
                n += 1;
            }
        }
        assert!(n > 20);
    }
}

/// Per pixel, bursts of events separated by quiet gaps of at least `gap` µs.
fn visits(e: &Events, size: SensorSize, gap: i64) -> Vec<(u8, u8, i64)> {
    let mut per_px: Vec<Vec<usize>> = vec![Vec::new(); size.pixels()];
    for i in 0..e.len() {
        per_px[size.index(e.x[i], e.y[i])].push(i);
    }
    let mut out = Vec::new(); // (first polarity, last polarity, start time)
    for idx in per_px.iter().filter(|v| !v.is_empty()) {
        let mut start = 0;
        for k in 1..=idx.len() {
            if k == idx.len() || e.t[idx[k]] - e.t[idx[k - 1]] > gap {
                out.push((e.p[idx[start]], e.p[idx[k - 1]], e.t[idx[start]]));
                start = k;
            }
        }
    }
    out
}

#[test]
fn at_a_pixel_a_flake_gives_on_events_first_and_off_events_last() {
    let p = noiseless(SnowParams {
        size: SensorSize::new(320, 240),
        duration: Micros(150_000),
        density: 15.0,
        seed: 11,
        ..SnowParams::default()
    });
    let e = simulate_snow_to_events(&p).unwrap();
    let end = (p.start + p.duration).0;
    let v: Vec<_> = visits(&e, p.size, 20_000)
        .into_iter()
        .filter(|v| v.2 > 30_000 && v.2 < end - 30_000)
        .collect();
    assert!(v.len() > 500, "{}", v.len());
    let first_on = v.iter().filter(|v| v.0 == 1).count() as f64 / v.len() as f64;
    let last_off = v.iter().filter(|v| v.1 == 0).count() as f64 / v.len() as f64;
    eprintln!("visits {} first_on {first_on} last_off {last_off}", v.len());
    assert!(first_on > 0.9, "first event ON in {first_on}");
    assert!(last_off > 0.9, "last event OFF in {last_off}");
}

/// Fraction of pixels occluded during `[t0, t1]` by the presence rule of
/// spec/compositing.md §4 (w = 500 µs, m = 10 ms), computed here independently of
/// `snowkey::composite::presence`.
fn occluded_fraction(e: &Events, size: SensorSize, t0: i64, t1: i64) -> f64 {
    let (w, m) = (500, 10_000);
    let mut occ = vec![false; size.pixels()];
    let mut ons: Vec<Vec<i64>> = vec![Vec::new(); size.pixels()]; // ONs since the last OFF
    let overlaps = |a: i64, b: i64| a.max(t0) < b.min(t1); // positive measure
    for i in 0..e.len() {
        let (px, t) = (size.index(e.x[i], e.y[i]), e.t[i]);
        if overlaps(t - w, t + w) {
            occ[px] = true;
        }
        if e.p[i] == 1 {
            ons[px].push(t);
        } else {
            if let Some(&on) = ons[px].iter().find(|&&on| t - on <= m) {
                if overlaps(on, t) {
                    occ[px] = true;
                }
            }
            ons[px].clear();
        }
    }
    occ.iter().filter(|&&o| o).count() as f64 / occ.len() as f64
}

/// The same with the compositor's `covered_us` (mask: coverage > 0).
fn occluded_fraction_presence(e: &Events, size: SensorSize, t0: i64, t1: i64) -> f64 {
    let c = covered_us(e, size, Micros(t0), Micros(t1), PresenceParams::default());
    c.iter().filter(|&&v| v > 0).count() as f64 / c.len() as f64
}

#[test]
fn occluded_pixel_fraction_grows_with_density() {
    let mut prev = 0.0;
    let mut fractions = Vec::new();
    for density in [10.0, 40.0, 160.0, 640.0] {
        let p = noiseless(SnowParams {
            size: SensorSize::new(320, 240),
            duration: Micros(60_000),
            density,
            seed: 21,
            ..SnowParams::default()
        });
        let e = simulate_snow_to_events(&p).unwrap();
        let f = occluded_fraction(&e, p.size, 40_000, 50_000);
        let g = occluded_fraction_presence(&e, p.size, 40_000, 50_000);
        assert!(
            (f - g).abs() <= 1e-3 * f.max(1e-3),
            "density {density}: {f} vs {g}"
        );
        eprintln!("density {density}: occluded {f}");
        fractions.push(f);
        assert!(
            f > prev,
            "density {density}: {f} after {prev} ({fractions:?})"
        );
        prev = f;
    }
    // Roughly proportional while flakes rarely overlap.
    assert!(fractions[1] / fractions[0] > 2.5, "{fractions:?}");
    assert!(fractions[3] < 0.9 && fractions[0] > 0.001, "{fractions:?}");
}
