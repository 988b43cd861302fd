use super::*;

fn quiet() -> CameraParams {
    CameraParams {
        mismatch_sigma: 0.0,
        refractory: Micros(0),
        background_rate_hz: 0.0,
        hot_pixels: 0,
        ..CameraParams::default()
    }
}

fn frame(size: SensorSize, v: f32) -> Vec<f32> {
    vec![v; size.pixels()]
}

#[test]
fn a_step_up_gives_on_events_at_interpolated_times() {
    let size = SensorSize::new(4, 3);
    let mut cam = EventCamera::new(size, quiet(), 1).unwrap();
    let mut out = Events::new();
    let mut f = frame(size, 0.0);
    cam.step(Micros(1000), &f, &mut out).unwrap();
    assert!(out.is_empty());
    f[5] = 1.0; // +1.0 in log: 5 crossings of 0.2 (floating point may give 4 + remainder)
    cam.step(Micros(2000), &f, &mut out).unwrap();
    assert!(out.len() == 5 || out.len() == 4, "{}", out.len());
    assert!(out.p.iter().all(|&p| p == 1));
    assert!(out.x.iter().all(|&x| x == 1) && out.y.iter().all(|&y| y == 1));
    // Crossing k at level 0.2 k of a ramp 0 -> 1 over 1000 µs: t = 1000 + ceil(200 k).
    for (k, &t) in out.t.iter().enumerate() {
        let expect = 1000 + 200 * (k as i64 + 1);
        assert!((t - expect).abs() <= 1, "crossing {k}: {t} vs {expect}");
    }
    out.validate(size).unwrap();
}

#[test]
fn a_step_down_gives_off_events_and_no_change_gives_none() {
    let size = SensorSize::new(2, 2);
    let mut cam = EventCamera::new(size, quiet(), 1).unwrap();
    let mut out = Events::new();
    cam.step(Micros(0), &frame(size, 0.0), &mut out).unwrap();
    cam.step(Micros(100), &frame(size, -0.45), &mut out)
        .unwrap();
    assert_eq!(out.len(), 8); // 2 per pixel
    assert!(out.p.iter().all(|&p| p == 0));
    out.clear();
    cam.step(Micros(200), &frame(size, -0.45), &mut out)
        .unwrap();
    assert!(out.is_empty());
    // The reference moved by 2 thresholds: 0.05 more does not cross, 0.2 more does.
    cam.step(Micros(300), &frame(size, -0.5), &mut out).unwrap();
    assert!(out.is_empty());
    cam.step(Micros(400), &frame(size, -0.61), &mut out)
        .unwrap();
    assert_eq!(out.len(), 4);
}

#[test]
fn refractory_spaces_events_of_a_pixel() {
    let size = SensorSize::new(1, 1);
    let params = CameraParams {
        refractory: Micros(300),
        ..quiet()
    };
    let mut cam = EventCamera::new(size, params, 1).unwrap();
    let mut out = Events::new();
    cam.step(Micros(0), &[0.0], &mut out).unwrap();
    cam.step(Micros(1000), &[4.0], &mut out).unwrap(); // 20 crossings, 50 µs apart
    assert!(out.len() >= 3 && out.len() <= 4, "{}", out.len());
    for w in out.t.windows(2) {
        assert!(w[1] - w[0] >= 300);
    }
}

#[test]
fn mismatch_changes_thresholds_per_pixel_deterministically() {
    let size = SensorSize::new(64, 64);
    let params = CameraParams {
        mismatch_sigma: 0.03,
        ..quiet()
    };
    let run = |seed| {
        let mut cam = EventCamera::new(size, params, seed).unwrap();
        let mut out = Events::new();
        cam.step(Micros(0), &frame(size, 0.0), &mut out).unwrap();
        cam.step(Micros(500), &frame(size, 0.8), &mut out).unwrap();
        out
    };
    let a = run(5);
    assert_eq!(a, run(5));
    assert_ne!(a, run(6));
    // Mean threshold 0.2 -> about 4 events per pixel, but not the same everywhere.
    let per_px = a.len() as f64 / size.pixels() as f64;
    assert!((3.4..4.6).contains(&per_px), "{per_px}");
    let mut counts = vec![0u32; size.pixels()];
    for i in 0..a.len() {
        counts[size.index(a.x[i], a.y[i])] += 1;
    }
    assert!(counts.iter().min() != counts.iter().max());
}

#[test]
fn noise_and_hot_pixels_follow_their_rates() {
    let size = SensorSize::new(100, 100);
    let params = CameraParams {
        background_rate_hz: 5.0,
        hot_pixels: 3,
        hot_pixel_rate_hz: 1000.0,
        refractory: Micros(0),
        ..CameraParams::default()
    };
    let mut cam = EventCamera::new(size, params, 9).unwrap();
    let f = frame(size, 0.0);
    let mut out = Events::new();
    for k in 0..=1000 {
        cam.step(Micros(k * 1000), &f, &mut out).unwrap(); // 1 s
    }
    out.validate(size).unwrap();
    let hot: Vec<u32> = cam.hot_pixels().to_vec();
    assert_eq!(hot.len(), 3);
    let is_hot = |i: usize| hot.contains(&(size.index(out.x[i], out.y[i]) as u32));
    let n_hot = (0..out.len()).filter(|&i| is_hot(i)).count() as f64;
    let n_ba = out.len() as f64 - n_hot;
    assert!((n_hot - 3000.0).abs() < 300.0, "hot {n_hot}");
    assert!((n_ba - 50_000.0).abs() < 1500.0, "background {n_ba}");
    let on = out.p.iter().filter(|&&p| p == 1).count() as f64 / out.len() as f64;
    assert!((on - 0.5).abs() < 0.02);
}

#[test]
fn step_pixels_equals_step_when_only_listed_pixels_change() {
    let size = SensorSize::new(16, 8);
    let params = CameraParams::default();
    let mut a = EventCamera::new(size, params, 3).unwrap();
    let mut b = EventCamera::new(size, params, 3).unwrap();
    let (mut ea, mut eb) = (Events::new(), Events::new());
    let mut f = frame(size, -3.0);
    a.step(Micros(0), &f, &mut ea).unwrap();
    b.step(Micros(0), &f, &mut eb).unwrap();
    for k in 1..50i64 {
        let px = (k as usize * 7) % size.pixels();
        f[px] = if k % 2 == 0 { 0.0 } else { -3.0 };
        a.step(Micros(k * 250), &f, &mut ea).unwrap();
        b.step_pixels(Micros(k * 250), &f, &[px as u32], &mut eb)
            .unwrap();
    }
    assert!(!ea.is_empty());
    assert_eq!(ea, eb);
    ea.validate(size).unwrap();
}

#[test]
fn bad_inputs_are_errors() {
    let size = SensorSize::new(4, 4);
    let mut cam = EventCamera::new(size, quiet(), 0).unwrap();
    let mut out = Events::new();
    assert!(matches!(
        cam.step(Micros(0), &[0.0; 3], &mut out),
        Err(SimError::FrameSize { .. })
    ));
    cam.step(Micros(10), &frame(size, 0.0), &mut out).unwrap();
    assert!(matches!(
        cam.step(Micros(10), &frame(size, 0.0), &mut out),
        Err(SimError::TimeNotIncreasing { .. })
    ));
    assert!(matches!(
        cam.step_pixels(Micros(20), &frame(size, 0.0), &[99], &mut out),
        Err(SimError::PixelIndex { .. })
    ));
    let bad = CameraParams {
        contrast_on: -0.1,
        ..quiet()
    };
    let e = EventCamera::new(size, bad, 0).err().unwrap().to_string();
    assert!(e.contains("--contrast-on"), "{e}");
    let e = EventCamera::new(SensorSize::new(0, 5), quiet(), 0)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("--width"), "{e}");
}
