//! Simulator throughput (one core: the simulators are single-threaded).
//! `cargo bench --bench simulate -- --warm-up-time 1 --measurement-time 3`
//! A smoke run (`SNOWKEY_BENCH_SCALE` < 1, `benches/common/report.rs`) simulates a
//! scaled snowfall duration and runs the CPU-time summaries briefly.

#[path = "common/report.rs"]
mod report;
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use snowkey::simulate::{simulate_snow, CameraParams, EventCamera, SnowParams};
use snowkey::{Events, Micros, SensorSize};
use std::hint::black_box;

fn snow_events(p: &SnowParams) -> u64 {
    let mut n = 0u64;
    simulate_snow(p, &mut |b| {
        n += b.len() as u64;
        Ok(())
    })
    .expect("simulate");
    n
}

/// The simulated snowfall's duration: 100 ms (scaled in smoke runs).
fn duration() -> Micros {
    Micros(report::scaled(100_000, 5_000) as i64)
}

/// CPU seconds each summary of `cpu_throughput` runs for (`full` in a full run).
fn summary_cpu_s(full: f64) -> f64 {
    if report::smoke() {
        0.2
    } else {
        full
    }
}

fn bench_snow(c: &mut Criterion) {
    let mut g = c.benchmark_group("simulate_snow");
    g.sample_size(10);
    for (name, density) in [
        ("1280x720_100ms_density150", 150.0),
        ("1280x720_100ms_density600", 600.0),
    ] {
        let p = SnowParams {
            duration: duration(),
            density,
            ..SnowParams::default()
        };
        let n = snow_events(&p);
        g.throughput(Throughput::Elements(n));
        g.bench_function(name, |b| b.iter(|| black_box(snow_events(black_box(&p)))));
    }
    g.finish();
}

/// Full-frame steps of a 640 x 480 camera watching a moving gradient (the driving-scene
/// generator's use). Throughput in pixels.
fn gradient_frames(size: SensorSize) -> Vec<Vec<f32>> {
    (0..20)
        .map(|k| {
            (0..size.pixels())
                .map(|i| {
                    let (x, y) = ((i % 640) as f32, (i / 640) as f32);
                    ((x + 3.0 * k as f32) * 0.05).sin() * 0.8 + (y * 0.01).cos() * 0.3 - 1.0
                })
                .collect()
        })
        .collect()
}

/// Feed all frames to a fresh camera; returns the number of events.
fn run_camera(size: SensorSize, frames: &[Vec<f32>]) -> usize {
    let mut cam = EventCamera::new(size, CameraParams::default(), 1).expect("camera");
    let mut out = Events::new();
    for (k, f) in frames.iter().enumerate() {
        cam.step(Micros(k as i64 * 1000), f, &mut out)
            .expect("step");
    }
    out.len()
}

fn bench_camera(c: &mut Criterion) {
    let size = SensorSize::new(640, 480);
    let frames = gradient_frames(size);
    let mut g = c.benchmark_group("event_camera");
    g.throughput(Throughput::Elements(
        (size.pixels() * (frames.len() - 1)) as u64,
    ));
    g.bench_function("step_640x480_full_frame", |b| {
        b.iter(|| {
            let mut cam = EventCamera::new(size, CameraParams::default(), 1).expect("camera");
            let mut out = Events::new();
            for (k, f) in frames.iter().enumerate() {
                cam.step(Micros(k as i64 * 1000), f, &mut out)
                    .expect("step");
            }
            black_box(out.len())
        })
    });
    g.finish();
}

/// CPU time of this thread in seconds (utime + stime from /proc), or None off Linux.
fn thread_cpu_s() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/stat").ok()?;
    let rest = &s[s.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0) // USER_HZ
}

/// On a loaded machine wall time overstates the cost: also report events per CPU second.
fn cpu_throughput(_c: &mut Criterion) {
    for density in [150.0, 600.0] {
        let p = SnowParams {
            duration: duration(),
            density,
            ..SnowParams::default()
        };
        let (Some(c0), w0) = (thread_cpu_s(), std::time::Instant::now()) else {
            return;
        };
        let (mut n, mut runs) = (0u64, 0);
        while thread_cpu_s().unwrap_or(f64::MAX) - c0 < summary_cpu_s(4.0) {
            n += snow_events(&p);
            runs += 1;
        }
        let cpu = thread_cpu_s().unwrap_or(c0) - c0;
        println!(
            "simulate_snow density {density}: {runs} runs, {:.2} M events per CPU second \
             ({:.2} M events/s wall)",
            n as f64 / cpu / 1e6,
            n as f64 / w0.elapsed().as_secs_f64() / 1e6
        );
    }
    let size = SensorSize::new(640, 480);
    let frames = gradient_frames(size);
    let Some(c0) = thread_cpu_s() else { return };
    let (mut runs, mut events) = (0u64, 0usize);
    while thread_cpu_s().unwrap_or(f64::MAX) - c0 < summary_cpu_s(3.0) {
        events = run_camera(size, &frames);
        runs += 1;
    }
    let cpu = thread_cpu_s().unwrap_or(c0) - c0;
    let px = (size.pixels() * (frames.len() - 1)) as f64 * runs as f64;
    println!(
        "event_camera 640x480 full frames: {:.1} ns per pixel per frame, {:.2} M events per \
         CPU second ({events} events per run, camera set-up included)",
        cpu / px * 1e9,
        events as f64 * runs as f64 / cpu / 1e6
    );
}

criterion_group! {
    name = benches;
    config = report::criterion();
    targets = bench_snow, bench_camera, cpu_throughput
}
criterion_main!(benches);
