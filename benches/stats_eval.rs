//! Benchmarks: statistics over a dataset (samples/s), evaluation per sample (ms) under both
//! conventions at 640 x 480, and the model-based baseline per sample.
//!
//! `cargo bench --bench stats_eval -- --warm-up-time 1 --measurement-time 3`
//! Set `SNOWKEY_BENCH_DATASET=/path/to/dataset` to also time `stats::compute` on it.

#[path = "../tests/it/stats_fixture/mod.rs"]
mod stats_fixture;

#[path = "common/report.rs"]
mod report;
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use image::{Rgb, RgbImage};
use snowkey::eval::baseline::{desnow, BaselineParams, Motion};
use snowkey::eval::{psnr, ssim, Conventions};
use snowkey::{Events, Micros};

fn frame(seed: u32) -> RgbImage {
    RgbImage::from_fn(640, 480, |x, y| {
        let v = |k: u32| ((x * (3 + k + seed) + y * (5 + k) + (x * y) % 7) % 256) as u8;
        Rgb([v(0), v(1), v(2)])
    })
}

fn bench_stats(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let fx = stats_fixture::build_evsnow(dir.path(), 4);
    let mut g = c.benchmark_group("stats");
    g.sample_size(10);
    g.throughput(Throughput::Elements(fx.len() as u64));
    g.bench_function("compute_fixture_12_samples_64x96", |b| {
        b.iter(|| snowkey::stats::compute(dir.path()).unwrap())
    });
    if let Ok(ds) = std::env::var("SNOWKEY_BENCH_DATASET") {
        let p = std::path::PathBuf::from(ds);
        let n = snowkey::stats::scan(&p).unwrap().samples.len();
        g.throughput(Throughput::Elements(n as u64));
        g.bench_function("compute_dataset", |b| {
            b.iter(|| snowkey::stats::compute(&p).unwrap())
        });
    }
    g.finish();
}

fn bench_eval(c: &mut Criterion) {
    let (a, b) = (frame(0), frame(1));
    let mut g = c.benchmark_group("eval_640x480");
    g.sample_size(10);
    for conv in [Conventions::Evsnow, Conventions::Common] {
        g.bench_function(format!("psnr_ssim_{conv}"), |bch| {
            bch.iter(|| (psnr(&a, &b, conv).unwrap(), ssim(&a, &b, conv).unwrap()))
        });
    }
    g.finish();
}

fn bench_baseline(c: &mut Criterion) {
    let snowy = frame(2);
    // 200k events in a 5 ms window: streaks of 20 px plus uniform noise.
    let mut ev = Events::new();
    let mut s: u64 = 1;
    let mut next = || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 33) as u32
    };
    let mut raw: Vec<(i64, u16, u16, u8)> = Vec::new();
    for _ in 0..5000 {
        let (x0, y0, t0) = (next() % 600, next() % 440, (next() % 4000) as i64);
        for k in 0..20u32 {
            raw.push((t0 + k as i64 * 20, (x0 + k) as u16, (y0 + k / 2) as u16, 0));
            raw.push((
                t0 + k as i64 * 20 + 5,
                (x0 + k) as u16,
                (y0 + k / 2 + 1) as u16,
                0,
            ));
        }
    }
    while raw.len() < 200_000 {
        raw.push((
            (next() % 5000) as i64,
            (next() % 640) as u16,
            (next() % 480) as u16,
            (next() % 2) as u8,
        ));
    }
    raw.sort();
    for (t, x, y, p) in raw {
        ev.push(x, y, t, p);
    }
    let mut g = c.benchmark_group("baseline_640x480_200k_events");
    g.sample_size(10);
    for (name, motion) in [("static", Motion::Static), ("streak", Motion::Streak)] {
        let p = BaselineParams {
            motion,
            ..Default::default()
        };
        g.bench_function(name, |b| b.iter(|| desnow(&snowy, &ev, Micros(0), &p)));
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = report::criterion();
    targets = bench_stats, bench_eval, bench_baseline
}
criterion_main!(benches);
