//! Haze, brightness and the snowy image equal their formulas per pixel on random inputs.
#![allow(clippy::needless_range_loop)]

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use snowkey::render::{self, Blend, Grey, Rgb, SnowLight};

use crate::render_common::direct_gaussian;

fn random_rgb(rng: &mut ChaCha8Rng, w: usize, h: usize) -> Rgb {
    let mut p = || (0..w * h).map(|_| rng.random::<f64>()).collect::<Vec<_>>();
    let planes = [p(), p(), p()];
    Rgb::from_planes(w, h, planes).unwrap()
}

#[test]
fn haze_equals_formula_per_pixel() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for _ in 0..20 {
        let (w, h) = (rng.random_range(1..40), rng.random_range(1..30));
        let j = random_rgb(&mut rng, w, h);
        let d: Vec<f32> = (0..w * h).map(|_| rng.random::<f32>()).collect();
        let a = rng.random_range(0.7..1.0);
        let beta = rng.random_range(0.6..1.8);
        let out = render::haze(&j, &d, a, beta).unwrap();
        for c in 0..3 {
            for i in 0..w * h {
                let t = (-beta * d[i] as f64).exp();
                let want = j.planes[c][i] * t + a * (1.0 - t);
                assert!(
                    (out.planes[c][i] - want).abs() <= 1e-15,
                    "pixel {i} channel {c}"
                );
            }
        }
    }
}

#[test]
fn snowy_equals_formula_per_pixel() {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let (w, h) = (31, 17);
    let i = random_rgb(&mut rng, w, h);
    let b = Grey {
        width: w,
        height: h,
        data: (0..w * h).map(|_| rng.random::<f64>()).collect(),
    };
    let c: Vec<f64> = (0..w * h).map(|_| rng.random::<f64>()).collect();
    let alpha = 0.9;
    let over = render::snowy(&i, &c, &b, alpha, Blend::Over).unwrap();
    let add = render::snowy(&i, &c, &b, alpha, Blend::Additive).unwrap();
    for ch in 0..3 {
        for p in 0..w * h {
            let x = i.planes[ch][p];
            let k = alpha * c[p];
            assert!((over.planes[ch][p] - ((1.0 - k) * x + k * b.data[p])).abs() < 1e-15);
            assert!((add.planes[ch][p] - (x + k * b.data[p]).min(1.0)).abs() < 1e-15);
        }
    }
}

#[test]
fn brightness_uses_a_normalised_reflected_gaussian() {
    // A single bright pixel in the middle: the local term is the normalised kernel itself,
    // exp(-(dx^2 + dy^2) / 2 sigma^2) / Z over the square of radius ceil(4 sigma) = 60.
    let (w, h) = (141, 141);
    let mut l = Grey::filled(w, h, 0.0);
    l.data[70 * w + 70] = 1.0;
    let light = SnowLight {
        a_amb: 0.0,
        a_loc: 1.0,
        light_sigma_px: 15.0,
    };
    let b = render::brightness(&l, 0.5, &light).unwrap();
    let g = |dx: i64, dy: i64| (-((dx * dx + dy * dy) as f64) / (2.0 * 15.0 * 15.0)).exp();
    let z: f64 = (-60..=60)
        .flat_map(|dy| (-60..=60).map(move |dx| (dx, dy)))
        .map(|(dx, dy)| g(dx, dy))
        .sum();
    for (dy, dx) in [(0usize, 0usize), (10, 0), (0, 30), (20, 45), (60, 60)] {
        let got = b.data[(70 + dy) * w + 70 + dx];
        let want = g(dx as i64, dy as i64) / z;
        assert!((got - want).abs() < 1e-15, "({dx}, {dy}): {got} vs {want}");
    }
    // Nothing beyond the radius: a truncation at round(4 sigma) or 3 sigma would differ.
    assert_eq!(b.data[70 * w + 70 + 61], 0.0);
    assert_eq!(b.data[70 * w + 9], 0.0);
    assert!(b.data[70 * w + 10] > 0.0);
    let sum: f64 = b.data.iter().sum();
    assert!((sum - 1.0).abs() < 1e-12);
}

/// Brightness on random images smaller than the kernel (borders reflected more than once)
/// and larger ones, against the direct sum of the spec: `min(1, a_amb A + a_loc G(L))`.
#[test]
fn brightness_equals_the_direct_gaussian_sum_with_reflected_borders() {
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    for (w, h, sigma) in [
        (5, 3, 2.0),
        (9, 14, 1.3),
        (23, 17, 0.7),
        (30, 20, 4.2),
        (12, 12, 0.0),
    ] {
        let data: Vec<f64> = (0..w * h).map(|_| rng.random::<f64>()).collect();
        let l = Grey {
            width: w,
            height: h,
            data: data.clone(),
        };
        let light = SnowLight {
            a_amb: 0.9,
            a_loc: 0.6,
            light_sigma_px: sigma,
        };
        let a = 0.3;
        let b = render::brightness(&l, a, &light).unwrap();
        let g = direct_gaussian(&data, w, h, sigma);
        for i in 0..w * h {
            let want = (0.9 * a + 0.6 * g[i]).min(1.0);
            assert!(
                (b.data[i] - want).abs() < 1e-12,
                "{w} x {h}, sigma {sigma}, pixel {i}: {} vs {want}",
                b.data[i]
            );
        }
    }
}
