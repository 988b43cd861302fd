//! The compositor against the slow reference in `composite_common` on randomized inputs.

use crate::composite_common::*;
use rand::Rng;
use snowkey::composite::{
    composite, composite_with_coverage, coverage_to_u16, covered_us, CompositeParams, Composited,
    Compositor, Frame,
};
use snowkey::{Events, Micros, SensorSize};

fn check_case(seed: u64) {
    let mut r = rng(seed);
    let size = SensorSize::new(r.random_range(1..6), r.random_range(1..5));
    let thinning = r.random_bool(0.3);
    let frame = random_frame(&mut r, size, thinning);
    let params = random_params(&mut r, thinning);
    let span = r.random_range(1..40_000);
    let n_bg = if r.random_bool(0.1) {
        0
    } else {
        r.random_range(0..400)
    };
    let n_snow = if r.random_bool(0.1) {
        0
    } else {
        r.random_range(0..300)
    };
    let bg = random_stream(&mut r, size, n_bg, span);
    let snow = random_stream(&mut r, size, n_snow, span);
    let got = composite(&bg, &snow, &frame, &params).unwrap();
    let (ev, labels, counts) = reference(&bg, &snow, &frame, &params);
    assert_eq!(got.events, ev, "seed {seed}: events");
    assert_eq!(got.labels, labels, "seed {seed}: labels");
    assert_eq!(got.counts, counts, "seed {seed}: counts");
    let streamed = run_streaming(&bg, &snow, &frame, &params, &mut r);
    assert_eq!(
        streamed, got,
        "seed {seed}: streaming differs from in-memory"
    );
}

/// Feed both streams in random batch sizes, interleaved at random, processing in between.
pub fn run_streaming(
    bg: &Events,
    snow: &Events,
    frame: &Frame,
    params: &CompositeParams,
    r: &mut rand_chacha::ChaCha8Rng,
) -> Composited {
    let mut c = Compositor::new(frame, params, 0).unwrap();
    let mut out = Composited::default();
    let (mut ib, mut is) = (0, 0);
    while ib < bg.len() || is < snow.len() {
        if r.random_bool(0.5) && ib < bg.len() {
            let k = r.random_range(1..=(bg.len() - ib).min(50));
            c.push_background(&bg.slice(ib..ib + k)).unwrap();
            ib += k;
            if ib == bg.len() && r.random_bool(0.5) {
                c.finish_background();
            }
        } else if is < snow.len() {
            let k = r.random_range(1..=(snow.len() - is).min(50));
            c.push_snow(&snow.slice(is..is + k)).unwrap();
            is += k;
            if is == snow.len() && r.random_bool(0.5) {
                c.finish_snow();
            }
        }
        if r.random_bool(0.5) {
            c.process(&mut out);
        }
    }
    c.finish(&mut out);
    out
}

#[test]
fn matches_reference_on_random_inputs() {
    for seed in 0..400 {
        check_case(seed);
    }
}

#[test]
fn empty_streams() {
    let size = SensorSize::new(3, 2);
    let frame = Frame::uniform_brightness(size, vec![0.1; 6], 0.9);
    let p = CompositeParams::default();
    let e = Events::new();
    let got = composite(&e, &e, &frame, &p).unwrap();
    assert!(got.is_empty());
    assert_eq!(got.counts, Default::default());
}

#[test]
fn covered_us_matches_brute_force() {
    for seed in 0..200 {
        let mut r = rng(1000 + seed);
        let size = SensorSize::new(r.random_range(1..4), r.random_range(1..4));
        let p = random_params(&mut r, false);
        let n = r.random_range(0..60);
        let snow = random_stream(&mut r, size, n, 4000);
        let t0 = r.random_range(-1500..2000);
        let t1 = t0 + r.random_range(1..3000);
        let iv = all_intervals(&snow, size, p.overlap_window_us, p.max_occlusion_us);
        let got = covered_us(&snow, size, Micros(t0), Micros(t1), p.presence());
        for px in 0..size.pixels() {
            assert_eq!(
                got[px],
                covered_brute(&iv[px], t0, t1),
                "seed {seed} px {px}"
            );
        }
    }
}

/// The matte from the compositor's own presence pass (what a pipeline sample uses) equals
/// the brute-force coverage of the whole stream when the snow given holds `max(w, m)`
/// before and after the exposure (or more), and the events equal `composite`'s.
#[test]
fn coverage_from_the_compositor_matches_brute_force_on_a_range() {
    for seed in 0..300 {
        let mut r = rng(5000 + seed);
        let size = SensorSize::new(r.random_range(1..4), r.random_range(1..4));
        let thinning = r.random_bool(0.2);
        let frame = random_frame(&mut r, size, thinning);
        let params = random_params(&mut r, thinning);
        let span = r.random_range(1..30_000);
        let n = r.random_range(0..200);
        let snow = random_stream(&mut r, size, n, span);
        let n_bg = r.random_range(0..100);
        let bg = random_stream(&mut r, size, n_bg, span);
        let t0 = r.random_range(-2000..span.max(1));
        let t1 = t0 + r.random_range(1..5000);
        let l = params.overlap_window_us.max(params.max_occlusion_us);
        let ea = if r.random_bool(0.5) { 0 } else { 1_000 };
        let eb = if r.random_bool(0.5) { 0 } else { 1_000 };
        let range = snow.window_range(Micros(t0 - l - ea), Micros(t1 + l + 1 + eb));
        let part = snow.slice(range);
        let (got, covered) =
            composite_with_coverage(&bg, &part, &frame, &params, (Micros(t0), Micros(t1))).unwrap();
        let iv = all_intervals(
            &snow,
            size,
            params.overlap_window_us,
            params.max_occlusion_us,
        );
        for px in 0..size.pixels() {
            assert_eq!(
                covered[px],
                covered_brute(&iv[px], t0, t1),
                "seed {seed} px {px}"
            );
        }
        assert_eq!(
            got,
            composite(&bg, &part, &frame, &params).unwrap(),
            "seed {seed}"
        );
    }
}

#[test]
fn matte_value_is_exact_rounding() {
    assert_eq!(coverage_to_u16(0, 1000), 0);
    assert_eq!(coverage_to_u16(1000, 1000), 65535);
    assert_eq!(coverage_to_u16(500, 1000), 32768); // 32767.5 rounds up
    assert_eq!(coverage_to_u16(1, 3), 21845); // 21845.0
    assert_eq!(coverage_to_u16(2, 3), 43690);
    for t in [1i64, 7, 999, 33_333] {
        for c in 0..=t.min(500) as u32 {
            let v = (c as f64 / t as f64 * 65535.0 + 0.5).floor() as u16;
            assert_eq!(coverage_to_u16(c, t), v, "c {c} t {t}");
        }
    }
}

#[test]
fn flake_at_window_start_and_off_only_pixel() {
    // ON at -100 (before the exposure), OFF at 2000: [-100, 2000] plus windows.
    let size = SensorSize::new(2, 1);
    let snow = Events::from_arrays(
        vec![0, 0, 1],
        vec![0, 0, 0],
        vec![-100, 2000, 50],
        vec![1, 0, 0],
    )
    .unwrap();
    let p = CompositeParams {
        overlap_window_us: 10,
        ..Default::default()
    };
    let c = covered_us(&snow, size, Micros(0), Micros(3000), p.presence());
    assert_eq!(c, vec![2010, 60 - 40]);
}
