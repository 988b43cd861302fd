//! Haze, brightness and the snowy image equal their formulas per pixel on random inputs.
#![allow(clippy::needless_range_loop)]

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use snowkey::render::{self, Blend, Grey, Rgb, SnowLight};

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
    // A single bright pixel in the middle: the local term is the kernel itself.
    let (w, h) = (141, 141);
    let mut l = Grey::filled(w, h, 0.0);
    l.data[70 * w + 70] = 1.0;
    let light = SnowLight {
        a_amb: 0.0,
        a_loc: 1.0,
        light_sigma_px: 15.0,
    };
    let b = render::brightness(&l, 0.5, &light).unwrap();
    let k = render::gaussian_kernel(15.0);
    assert_eq!(k.len(), 2 * 60 + 1);
    for (dy, dx) in [(0usize, 0usize), (10, 0), (0, 30), (20, 45)] {
        let got = b.data[(70 + dy) * w + 70 + dx];
        let want = k[60 + dy] * k[60 + dx];
        assert!((got - want).abs() < 1e-15, "({dx}, {dy}): {got} vs {want}");
    }
    let sum: f64 = b.data.iter().sum();
    assert!((sum - 1.0).abs() < 1e-12);
}
