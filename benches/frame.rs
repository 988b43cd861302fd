//! The frame side for one 640 x 480 frame on one core (warp from 1440 x 1080, haze,
//! brightness, matte, blend, PNG encode), its parts, and depth inference per preset size
//! with a model of DPT-like cost (py/make_tiny_dpt.py --kind vit; generated on first use
//! into models/vit_dpt_like.onnx). Set SNOWKEY_BENCH_DEPTH=0 to skip the inference group.
//! A smoke run (`SNOWKEY_BENCH_SCALE` < 1) scales the snow events and runs the inference
//! on a one-block model of the same graph (models/vit_dpt_smoke.onnx, `--blocks 1`).

#[path = "common/cputime.rs"]
mod cputime;
#[path = "common/fixtures.rs"]
mod fixtures;
#[path = "common/report.rs"]
mod report;
use criterion::{criterion_group, criterion_main, Criterion};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use snowkey::calib::{self, CamToCam};
use snowkey::composite::presence::PresenceParams;
use snowkey::depth::{OnnxDepth, OnnxOptions, Preset};
use snowkey::events::{Events, Micros, SensorSize};
use snowkey::io::images::{self, Rgb};
use snowkey::render::{self, Blend, FrameParams, SnowLight};
use std::hint::black_box;
use std::path::{Path, PathBuf};

fn frame_1440() -> Rgb {
    let (w, h) = (1440, 1080);
    let mut img = Rgb::filled(w, h, [0.0; 3]);
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            img.planes[0][i] = ((x / 37 + y / 23) % 7) as f64 / 6.0;
            img.planes[1][i] = (x as f64 / w as f64 * 0.8 + 0.1) * (y % 50 > 3) as u8 as f64;
            img.planes[2][i] = 0.5 + 0.5 * ((x as f64 * 0.01).sin() * (y as f64 * 0.013).cos());
        }
    }
    img
}

/// About 1.3 M snow events over 100 ms, as the snowfall simulator gives at 640 x 480
/// (scaled in smoke runs).
fn snow() -> Events {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let n = report::scaled(1_300_000, 10_000);
    let mut e = Events::with_capacity(n);
    let mut t = 0i64;
    for _ in 0..n {
        t += rng.random_range(0..2) as i64 * (rng.random_range(0..10) == 0) as i64;
        let x = rng.random_range(0..640u16);
        let y = rng.random_range(0..480u16);
        e.push(x, y, t, rng.random_range(0..2));
    }
    e
}

/// The DSEC fixture's calibration.
fn calibration() -> CamToCam {
    let p = fixtures::fixtures()
        .expect("fixtures not found: set SNOWKEY_FIXTURES to the shared fixtures folder")
        .join("dsec/zurich_synth_00_a/calibration/cam_to_cam.yaml");
    CamToCam::from_file(&p).unwrap_or_else(|e| panic!("fixture calibration: {e}"))
}

fn frame_side(c: &mut Criterion) {
    let cam = calibration();
    let h = calib::event_view_homography(&cam).unwrap();
    let big = frame_1440();
    let d: Vec<f32> = (0..640 * 480).map(|i| (i % 640) as f32 / 639.0).collect();
    let snow = snow();
    let size = SensorSize::new(640, 480);
    let (t0, t1) = (Micros(20_000), Micros(60_000));
    let params = FrameParams {
        a: 0.8,
        beta: 1.2,
        light: SnowLight::default(),
        alpha: 0.9,
        blend: Blend::Over,
    };
    let mut g = c.benchmark_group("frame_side_640x480");
    report::full_run(&mut g, 20, 5);
    g.bench_function("whole frame side", |b| {
        b.iter(|| {
            let j = calib::warp_to_event_view(&big, &h, (640, 480));
            let m = render::coverage_matte(&snow, size, t0, t1, PresenceParams::default()).unwrap();
            let out = render::render_frame(&j, &d, &params, Some(&m)).unwrap();
            let png = images::encode_rgb8(out.snowy.as_ref().unwrap()).unwrap();
            black_box(png.len())
        })
    });
    let j = calib::warp_to_event_view(&big, &h, (640, 480));
    g.bench_function("warp 1440x1080 -> 640x480", |b| {
        b.iter(|| black_box(calib::warp_to_event_view(&big, &h, (640, 480))))
    });
    g.bench_function("haze", |b| {
        b.iter(|| black_box(render::haze(&j, &d, 0.8, 1.2).unwrap()))
    });
    let hz = render::haze(&j, &d, 0.8, 1.2).unwrap();
    let lum = hz.luminance();
    g.bench_function("brightness (blur sigma 15)", |b| {
        b.iter(|| black_box(render::brightness(&lum, 0.8, &SnowLight::default()).unwrap()))
    });
    g.bench_function("matte (1.3 M snow events)", |b| {
        b.iter(|| {
            black_box(render::coverage_matte(
                &snow,
                size,
                t0,
                t1,
                PresenceParams::default(),
            ))
        })
    });
    let m = render::coverage_matte(&snow, size, t0, t1, PresenceParams::default()).unwrap();
    let bright = render::brightness(&lum, 0.8, &SnowLight::default()).unwrap();
    g.bench_function("blend (over)", |b| {
        b.iter(|| black_box(render::snowy(&hz, &m.coverage(), &bright, 0.9, Blend::Over)))
    });
    g.bench_function("png encode (8-bit RGB)", |b| {
        b.iter(|| black_box(images::encode_rgb8(&hz).unwrap().len()))
    });
    g.finish();
    cpu_time_per_frame(&big, &h, &d, &snow, &params);
}

/// CPU time of this thread in ns.
fn thread_cpu_ns() -> Option<u64> {
    Some(cputime::thread_cpu().as_nanos() as u64)
}

fn cpu_time_per_frame(
    big: &Rgb,
    h: &nalgebra::Matrix3<f64>,
    d: &[f32],
    snow: &Events,
    p: &FrameParams,
) {
    let size = SensorSize::new(640, 480);
    let n = if report::smoke() { 1 } else { 10 };
    let Some(start) = thread_cpu_ns() else { return };
    let mut parts = [0u64; 5];
    for _ in 0..n {
        let c0 = thread_cpu_ns().unwrap_or(0);
        let j = calib::warp_to_event_view(big, h, (640, 480));
        let c1 = thread_cpu_ns().unwrap_or(0);
        let m = render::coverage_matte(
            snow,
            size,
            Micros(20_000),
            Micros(60_000),
            PresenceParams::default(),
        )
        .unwrap();
        let c2 = thread_cpu_ns().unwrap_or(0);
        let out = render::render_frame(&j, d, p, Some(&m)).unwrap();
        let c3 = thread_cpu_ns().unwrap_or(0);
        black_box(
            images::encode_rgb8(out.snowy.as_ref().unwrap())
                .unwrap()
                .len(),
        );
        let c4 = thread_cpu_ns().unwrap_or(0);
        for (k, (a, b)) in [(c0, c1), (c1, c2), (c2, c3), (c3, c4), (c0, c4)]
            .iter()
            .enumerate()
        {
            parts[k] += b - a;
        }
    }
    let total = thread_cpu_ns().unwrap_or(start) - start;
    let ms = |v: u64| v as f64 / n as f64 / 1e6;
    eprintln!(
        "frame side CPU time per 640x480 frame (mean of {n}): total {:.1} ms = warp {:.1} + matte {:.1} + haze/brightness/blend {:.1} + png {:.1}",
        ms(total), ms(parts[0]), ms(parts[1]), ms(parts[2]), ms(parts[3])
    );
}

fn python() -> String {
    std::env::var("SNOWKEY_PYTHON").unwrap_or_else(|_| {
        let v = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/..")).join(".venv/bin/python");
        if v.is_file() {
            v.display().to_string()
        } else {
            "python3".into()
        }
    })
}

fn dpt_like_model() -> PathBuf {
    let root = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
    let (file, blocks) = if report::smoke() {
        ("models/vit_dpt_smoke.onnx", "1")
    } else {
        ("models/vit_dpt_like.onnx", "12")
    };
    let model = root.join(file);
    if !model.is_file() {
        let st = std::process::Command::new(python())
            .arg(root.join("py/make_tiny_dpt.py"))
            .args(["--kind", "vit", "--blocks", blocks, "--out"])
            .arg(&model)
            .status()
            .expect("run py/make_tiny_dpt.py (set SNOWKEY_PYTHON or `make venv`)");
        assert!(st.success(), "make_tiny_dpt.py --kind vit failed");
    }
    model
}

fn depth_inference(c: &mut Criterion) {
    if std::env::var("SNOWKEY_BENCH_DEPTH").is_ok_and(|v| v == "0") {
        return;
    }
    let model = dpt_like_model();
    let mut g = c.benchmark_group("depth_inference_vit_b16_1thread");
    report::full_run(&mut g, 10, 10);
    for preset in [
        Preset::midas_small(),
        Preset::dpt(),
        Preset::depth_anything_v2(),
    ] {
        let size = preset.input_size((640, 480));
        let name = format!("{:?} {}x{}", preset.name, size.0, size.1);
        let net = OnnxDepth::load(&model, preset, OnnxOptions::default()).unwrap();
        let x: Vec<f32> = (0..3 * size.0 * size.1)
            .map(|i| (i as f32 * 1e-3).sin())
            .collect();
        g.bench_function(name, |b| {
            b.iter(|| black_box(net.infer(x.clone(), size).unwrap().0.len()))
        });
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = report::criterion();
    targets = frame_side, depth_inference
}
criterion_main!(benches);
