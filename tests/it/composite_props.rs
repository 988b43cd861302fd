//! Property tests of the compositor (spec/compositing.md §4–§6).

use crate::composite_common::*;
use proptest::prelude::*;
use snowkey::composite::{
    composite, Blend, CompositeParams, Composited, Compositor, Frame, Polarity,
};
use snowkey::{Events, SensorSize};

const W: u16 = 5;
const H: u16 = 4;

/// Sorted stream from (dt, x, y, p) steps; dt = 0 gives equal timestamps.
fn stream() -> impl Strategy<Value = Events> {
    prop::collection::vec((0i64..400, 0..W, 0..H, 0u8..2), 0..150).prop_map(|v| {
        let mut t = -2000;
        let mut ev = Events::new();
        for (dt, x, y, p) in v {
            t += dt;
            ev.push(x, y, t, p);
        }
        ev
    })
}

fn params() -> impl Strategy<Value = CompositeParams> {
    (
        0.0..0.5f64,
        1i64..700,
        1i64..9000,
        0.0..=1.0f64,
        any::<bool>(),
        any::<bool>(),
        0i64..1500,
    )
        .prop_map(|(c, w, m, a, add, phys, r)| CompositeParams {
            contrast: c,
            overlap_window_us: w,
            max_occlusion_us: m,
            alpha: a,
            blend: if add { Blend::Additive } else { Blend::Over },
            polarity: if phys {
                Polarity::Physical
            } else {
                Polarity::Recorded
            },
            refractory_us: r,
            thinning: None,
        })
}

fn frame() -> impl Strategy<Value = Frame> {
    let n = (W as usize) * (H as usize);
    (
        prop::collection::vec(0.0..=1.0f64, n),
        prop::collection::vec(0.0..=1.0f64, n),
    )
        .prop_map(|(l, b)| Frame {
            size: SensorSize::new(W, H),
            luminance: l,
            brightness: b,
            keep_probability: None,
        })
}

/// Split `out` back into its sources (labels), checking the §6 order on the way.
fn check_order(out: &Composited) -> Result<(), TestCaseError> {
    for i in 1..out.len() {
        let (t0, t1) = (out.events.t[i - 1], out.events.t[i]);
        prop_assert!(t0 <= t1, "not sorted at {}", i);
        if t0 == t1 {
            prop_assert!(
                out.labels[i - 1] <= out.labels[i],
                "snow before background at {}",
                i
            );
        }
    }
    Ok(())
}

/// The kept events of one source, in output order.
fn of_label(out: &Composited, l: u8) -> Events {
    let mut e = Events::new();
    for i in 0..out.len() {
        if out.labels[i] == l {
            e.push(
                out.events.x[i],
                out.events.y[i],
                out.events.t[i],
                out.events.p[i],
            );
        }
    }
    e
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn overlap_rule_and_order(bg in stream(), snow in stream(), f in frame(), p in params()) {
        let out = composite(&bg, &snow, &f, &p).unwrap();
        check_order(&out)?;
        let size = f.size;
        let iv = all_intervals(&snow, size, p.overlap_window_us, p.max_occlusion_us);
        // Kept background = input minus exactly the events inside P(x, y), in input order.
        let mut expect = Events::new();
        for i in 0..bg.len() {
            let occluded = inside(&iv[size.index(bg.x[i], bg.y[i])], bg.t[i]);
            if !occluded {
                expect.push(bg.x[i], bg.y[i], bg.t[i], bg.p[i]);
            }
        }
        prop_assert_eq!(of_label(&out, 0), expect.clone());
        prop_assert_eq!(out.counts.background_kept as usize, expect.len());
        prop_assert_eq!(out.counts.background_dropped as usize, bg.len() - expect.len());
        // Kept snow passes the contrast rule (polarity as the option says).
        let ks = of_label(&out, 1);
        for i in 0..ks.len() {
            let px = size.index(ks.x[i], ks.y[i]);
            let (keep, _) = ref_keep_snow(f.luminance[px], f.brightness[px], &p);
            prop_assert!(keep, "kept snow at pixel {} fails the contrast rule", px);
        }
        prop_assert_eq!(
            (out.counts.snow_kept + out.counts.snow_dropped) as usize,
            snow.len()
        );
    }

    #[test]
    fn streaming_with_random_batches_equals_in_memory(
        bg in stream(), snow in stream(), f in frame(), p in params(),
        cuts in prop::collection::vec((1usize..40, 1usize..40, any::<bool>()), 1..60),
    ) {
        let want = composite(&bg, &snow, &f, &p).unwrap();
        let mut c = Compositor::new(&f, &p, 0).unwrap();
        let mut out = Composited::default();
        let (mut ib, mut is) = (0, 0);
        for (nb, ns, process) in cuts.iter().cycle().take(400) {
            if ib >= bg.len() && is >= snow.len() {
                break;
            }
            let nb = (*nb).min(bg.len() - ib);
            let ns = (*ns).min(snow.len() - is);
            c.push_snow(&snow.slice(is..is + ns)).unwrap();
            c.push_background(&bg.slice(ib..ib + nb)).unwrap();
            ib += nb;
            is += ns;
            if *process {
                c.process(&mut out);
            }
        }
        if ib < bg.len() {
            c.push_background(&bg.slice(ib..bg.len())).unwrap();
        }
        if is < snow.len() {
            c.push_snow(&snow.slice(is..snow.len())).unwrap();
        }
        c.finish(&mut out);
        prop_assert_eq!(out, want);
    }
}

#[test]
fn unsorted_batches_are_rejected() {
    let size = SensorSize::new(W, H);
    let f = Frame::uniform_brightness(size, vec![0.2; size.pixels()], 0.9);
    let mut c = Compositor::new(&f, &CompositeParams::default(), 0).unwrap();
    let a = Events::from_arrays(vec![0, 1], vec![0, 0], vec![10, 20], vec![1, 0]).unwrap();
    let b = Events::from_arrays(vec![0], vec![0], vec![15], vec![1]).unwrap();
    c.push_snow(&a).unwrap();
    let e = c.push_snow(&b).unwrap_err().to_string();
    assert!(
        e.starts_with("snow stream: event 2 goes back in time (15 µs after 20 µs)"),
        "{e}"
    );
    let out = Events::from_arrays(vec![9], vec![0], vec![0], vec![1]).unwrap();
    let e = c.push_background(&out).unwrap_err().to_string();
    assert!(e.contains("background") && e.contains("outside"), "{e}");
}

/// Snow batches are checked piece by piece (4096 events) as they are appended: a time that
/// goes back, or an event outside the sensor, at or around a piece boundary is reported
/// with its index in the whole snow stream, as a check of the whole batch would.
#[test]
fn snow_errors_name_the_global_index_at_piece_boundaries() {
    let size = SensorSize::new(W, H);
    let f = Frame::uniform_brightness(size, vec![0.2; size.pixels()], 0.9);
    let n = 3 * 4096 + 17;
    for bad in [4095usize, 4096, 4097, 8192, n - 1] {
        for what in ["time", "sensor"] {
            let mut c = Compositor::new(&f, &CompositeParams::default(), 0).unwrap();
            let mut x: Vec<u16> = (0..n).map(|i| (i % W as usize) as u16).collect();
            let mut t: Vec<i64> = (0..n as i64).map(|i| 100 + i).collect();
            if what == "time" {
                t[bad] = t[bad - 1] - 1;
            } else {
                x[bad] = W;
            }
            let ev = Events {
                x,
                y: vec![0; n],
                t,
                p: vec![1; n],
            };
            // A first batch of 5 events: the indices are global across batches.
            let first =
                Events::from_arrays(vec![0; 5], vec![0; 5], vec![0; 5], vec![1; 5]).unwrap();
            c.push_snow(&first).unwrap();
            let e = c.push_snow(&ev).unwrap_err().to_string();
            let want = format!("event {}", bad + 5);
            assert!(
                e.contains("snow") && e.contains(&want),
                "{what} at {bad}: {e}"
            );
        }
    }
}

/// `k = J t / (J t + A (1 - t))` (spec §6), written out here, and its derivation
/// `d ln(J t + A (1 - t)) / d ln J` by a central difference; `k = 1` where the denominator is 0.
#[test]
fn thinning_keep_probability_is_the_spec_formula() {
    use snowkey::composite::rules::thinning_keep_probability as k;
    let grid = [0.0, 1e-6, 0.03, 0.25, 0.5, 0.77, 0.999, 1.0];
    for &j in &grid {
        for &t in &grid {
            for &a in &grid {
                let den = j * t + a * (1.0 - t);
                let want = if den == 0.0 { 1.0 } else { j * t / den };
                let got = k(j, t, a);
                assert!(
                    (got - want).abs() <= 1e-15,
                    "k({j}, {t}, {a}) = {got}, spec {want}"
                );
                assert!((0.0..=1.0).contains(&got));
                if j > 1e-3 && den > 1e-3 {
                    let h = 1e-6;
                    let f = |lj: f64| (lj.exp() * t + a * (1.0 - t)).ln();
                    let d = (f(j.ln() + h) - f(j.ln() - h)) / (2.0 * h);
                    assert!(
                        (got - d).abs() < 1e-6,
                        "k({j}, {t}, {a}) = {got}, d ln I / d ln J = {d}"
                    );
                }
            }
        }
    }
    // Limits named by the spec: no haze keeps everything, full haze keeps nothing.
    assert_eq!(k(0.4, 1.0, 0.9), 1.0);
    assert_eq!(k(0.4, 0.0, 0.9), 0.0);
    assert_eq!(k(0.0, 1.0, 0.0), 1.0);
}

/// One pixel per keep probability, `n` background events on each, no snow.
fn thinning_run(key: &snowkey::composite::ThinningKey, ks: &[f64], n: usize) -> Composited {
    let size = SensorSize::new(ks.len() as u16, 1);
    let mut bg = Events::with_capacity(n * ks.len());
    for i in 0..n {
        for x in 0..ks.len() {
            bg.push(x as u16, 0, i as i64, (i % 2) as u8);
        }
    }
    let frame = Frame {
        size,
        luminance: vec![0.5; ks.len()],
        brightness: vec![0.5; ks.len()],
        keep_probability: Some(ks.to_vec()),
    };
    let p = CompositeParams {
        thinning: Some(key.clone()),
        ..CompositeParams::default()
    };
    composite(&bg, &Events::new(), &frame, &p).unwrap()
}

/// Per pixel, which of its `n` background events were kept (events are `(t = i, x)`).
fn kept_sets(out: &Composited, pixels: usize, n: usize) -> Vec<Vec<bool>> {
    let mut k = vec![vec![false; n]; pixels];
    for i in 0..out.len() {
        k[out.events.x[i] as usize][out.events.t[i] as usize] = true;
    }
    k
}

/// Haze thinning keeps a background event with probability `k` (spec §6): over many events
/// the kept fraction per pixel lies within 5 binomial standard deviations of `k`, `k = 0`
/// and `k = 1` are exact, the same key draws the same events, and another seed, sequence or
/// sample draws independent ones (agreement `k^2 + (1 - k)^2`, within its own bound).
#[test]
fn thinning_keeps_a_binomial_fraction_and_the_key_selects_the_draws() {
    use snowkey::composite::ThinningKey;
    let ks = [0.0, 0.05, 0.3, 0.5, 0.8, 0.97, 1.0];
    let n = 20_000;
    let key = ThinningKey::new(42, "zurich_city_00_a", "000003");
    let out = thinning_run(&key, &ks, n);
    let sets = kept_sets(&out, ks.len(), n);
    for (x, &k) in ks.iter().enumerate() {
        let kept = sets[x].iter().filter(|&&b| b).count() as f64;
        let sd = (n as f64 * k * (1.0 - k)).sqrt();
        assert!(
            (kept - n as f64 * k).abs() <= 5.0 * sd,
            "k = {k}: kept {kept} of {n} (sd {sd:.1})"
        );
    }
    assert_eq!(
        out.counts.background_thinned,
        (ks.len() * n) as u64 - out.len() as u64
    );
    assert_eq!(out.counts.background_kept, out.len() as u64);
    assert_eq!(thinning_run(&key, &ks, n), out, "same key, same draws");
    let others = [
        ThinningKey::new(43, "zurich_city_00_a", "000003"),
        ThinningKey::new(42, "zurich_city_00_b", "000003"),
        ThinningKey::new(42, "zurich_city_00_a", "000004"),
        // The length prefixes keep ("ab", "c") and ("a", "bc") apart.
        ThinningKey::new(42, "zurich_city_00_a0", "00003"),
    ];
    for other in &others {
        let o = kept_sets(&thinning_run(other, &ks, n), ks.len(), n);
        for (x, &k) in ks.iter().enumerate().filter(|(_, &k)| k > 0.0 && k < 1.0) {
            let same = sets[x].iter().zip(&o[x]).filter(|(a, b)| a == b).count() as f64;
            let q = k * k + (1.0 - k) * (1.0 - k);
            let sd = (n as f64 * q * (1.0 - q)).sqrt();
            assert!(
                (same - n as f64 * q).abs() <= 5.0 * sd,
                "{other:?} at k = {k}: {same} of {n} decisions agree, independence gives {:.0}",
                n as f64 * q
            );
        }
    }
}

/// The uniforms themselves: in [0, 1), mean 1/2 and variance 1/12 within their bounds,
/// uncorrelated between neighbouring indices, a pure function of (key, index).
#[test]
fn thinning_uniforms_are_uniform_and_indexed() {
    use snowkey::composite::{thinning_uniform, ThinningKey};
    let key = ThinningKey::new(7, "s", "000001");
    let n = 100_000u64;
    let u: Vec<f64> = (0..n).map(|i| thinning_uniform(&key, i)).collect();
    assert!(u.iter().all(|v| (0.0..1.0).contains(v)));
    let nf = n as f64;
    let mean = u.iter().sum::<f64>() / nf;
    let var = u.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / nf;
    assert!(
        (mean - 0.5).abs() < 5.0 * (1.0 / 12.0 / nf).sqrt(),
        "mean {mean}"
    );
    assert!((var - 1.0 / 12.0).abs() < 0.002, "variance {var}");
    let cov = u
        .windows(2)
        .map(|w| (w[0] - 0.5) * (w[1] - 0.5))
        .sum::<f64>()
        / nf;
    assert!(
        (cov * 12.0).abs() < 5.0 / nf.sqrt(),
        "lag-1 correlation {}",
        cov * 12.0
    );
    // Ten equal bins, each within 5 sd of n / 10.
    let mut bins = [0u64; 10];
    for v in &u {
        bins[(v * 10.0) as usize] += 1;
    }
    let sd = (nf * 0.1 * 0.9).sqrt();
    for b in bins {
        assert!((b as f64 - nf / 10.0).abs() < 5.0 * sd, "{bins:?}");
    }
    assert_eq!(thinning_uniform(&key, 12_345), u[12_345]);
    assert_ne!(thinning_uniform(&key, 0), thinning_uniform(&key, 1));
}
