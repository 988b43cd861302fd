//! Compositor benchmarks on 640 x 480 with 20 M background and 4 M snow events:
//! - `in_memory`: `snowkey::composite::composite` (events/s over bg + snow);
//! - `straightforward`: per-pixel interval lists, check each event, sort at the end;
//! - `cli_file_to_file`: `snowkey composite` on DSEC-layout files (needs a release binary).
//!
//! `SNOWKEY_BENCH_SCALE` (default 1.0) scales the event counts for quick runs.

#[path = "common/cputime.rs"]
mod cputime;
use cputime::CpuTime;
#[path = "common/report.rs"]
mod report;
use criterion::measurement::Measurement;
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use snowkey::composite::{
    composite, composite_into, CompositeParams, Composited, Compositor, Frame,
};
use snowkey::simulate::{simulate_snow_to_events, SnowParams};
use snowkey::{Events, Micros, SensorSize};
use std::sync::OnceLock;

const W: u16 = 640;
const H: u16 = 480;

use report::scale;

/// Background, worst case: uniform random pixels, sorted times over `span_us`.
fn background_uniform(n: usize, span_us: i64, seed: u64) -> Events {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    let mut t: Vec<i64> = (0..n).map(|_| r.random_range(0..span_us)).collect();
    t.sort_unstable();
    let mut ev = Events::with_capacity(n);
    for ti in t {
        ev.push(
            r.random_range(0..W),
            r.random_range(0..H),
            ti,
            r.random_range(0..2),
        );
    }
    ev
}

/// Background like a driving sequence: 64 moving edges (100 px segments) fire events
/// along themselves, plus 5 % uniform noise. Like real recordings (the Gen3 fixture
/// touches about 2,800 distinct pixels per 16,384 consecutive events), consecutive events
/// are spatially local.
fn background_edges(n: usize, span_us: i64, seed: u64) -> Events {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    struct Edge {
        x: f64,
        y: f64,
        vx: f64,
        vy: f64,
        dx: f64,
        dy: f64,
    }
    let new_edge = |r: &mut ChaCha8Rng| {
        let a: f64 = r.random_range(0.0..std::f64::consts::PI);
        Edge {
            x: r.random_range(0.0..W as f64),
            y: r.random_range(0.0..H as f64),
            vx: r.random_range(-0.02..0.02),
            vy: r.random_range(-0.01..0.01),
            dx: a.cos(),
            dy: a.sin(),
        }
    };
    let mut edges: Vec<Edge> = (0..64).map(|_| new_edge(&mut r)).collect();
    let mut ev = Events::with_capacity(n);
    let dt = span_us as f64 / n as f64;
    let mut i = 0usize;
    while ev.len() < n {
        let t = (ev.len() as f64 * dt) as i64;
        i += 1;
        if r.random_bool(0.05) {
            ev.push(
                r.random_range(0..W),
                r.random_range(0..H),
                t,
                r.random_range(0..2),
            );
            continue;
        }
        let e = &mut edges[(i / 16) % 64];
        if i % 1024 == 0 {
            e.x += e.vx * 1024.0 * dt;
            e.y += e.vy * 1024.0 * dt;
            if e.x < 0.0 || e.y < 0.0 || e.x >= W as f64 || e.y >= H as f64 {
                *e = new_edge(&mut r);
            }
        }
        let s: f64 = r.random_range(-50.0..50.0);
        let (x, y) = (e.x + s * e.dx, e.y + s * e.dy);
        if x >= 0.0 && y >= 0.0 && x < W as f64 && y < H as f64 {
            ev.push(x as u16, y as u16, t, (e.vx > 0.0) as u8);
        }
    }
    ev
}

/// Snow from the snowfall simulator (`snowkey simulate snow`) on the 640 x 480 sensor:
/// density 12 gives 4.55 M events in 4 s (seed 2), truncated to `n` events (the first
/// 3.5 s of the snowfall).
fn snowfall(n: usize, span_us: i64, seed: u64) -> Events {
    let p = SnowParams {
        size: SensorSize::new(W, H),
        duration: Micros(span_us),
        seed,
        density: 12.0 * scale(),
        ..SnowParams::default()
    };
    let mut ev = simulate_snow_to_events(&p).expect("snowfall simulation");
    if ev.len() > n {
        ev = ev.slice(0..n);
    }
    ev
}

fn frame() -> Frame {
    let size = SensorSize::new(W, H);
    let lum = (0..size.pixels())
        .map(|i| ((i % 640) as f64 / 639.0).powi(2))
        .collect();
    Frame::uniform_brightness(size, lum, 0.8)
}

/// The straightforward implementation: interval lists per pixel, check every event, sort.
fn straightforward(bg: &Events, snow: &Events, frame: &Frame, p: &CompositeParams) -> usize {
    let size = frame.size;
    let (w, m) = (p.overlap_window_us, p.max_occlusion_us);
    let mut iv: Vec<Vec<(i64, i64)>> = vec![Vec::new(); size.pixels()];
    let mut pending: Vec<Vec<i64>> = vec![Vec::new(); size.pixels()];
    for i in 0..snow.len() {
        let px = size.index(snow.x[i], snow.y[i]);
        let t = snow.t[i];
        iv[px].push((t - w, t + w));
        if snow.p[i] == 1 {
            pending[px].push(t);
        } else {
            if let Some(&on) = pending[px].iter().find(|&&on| t - on <= m) {
                iv[px].push((on, t));
            }
            pending[px].clear();
        }
    }
    let mut out: Vec<(i64, u8, u16, u16, u8)> = Vec::new();
    for i in 0..bg.len() {
        let px = size.index(bg.x[i], bg.y[i]);
        let t = bg.t[i];
        if !iv[px].iter().any(|&(a, b)| a <= t && t <= b) {
            out.push((t, 0, bg.x[i], bg.y[i], bg.p[i]));
        }
    }
    for i in 0..snow.len() {
        let px = size.index(snow.x[i], snow.y[i]);
        let l = frame.luminance[px];
        let lo = (1.0 - p.alpha) * l + p.alpha * frame.brightness[px];
        if ((lo + 1e-3).ln() - (l + 1e-3).ln()).abs() > p.contrast {
            out.push((snow.t[i], 1, snow.x[i], snow.y[i], snow.p[i]));
        }
    }
    out.sort_by_key(|e| (e.0, e.1));
    out.len()
}

struct Data {
    bg: Events,
    snow: Events,
    frame: Frame,
}

const SPAN_US: i64 = 4_000_000; // 4 s: 5 M background events/s

fn n_bg() -> usize {
    (20_000_000.0 * scale()) as usize
}

fn n_snow() -> usize {
    (4_000_000.0 * scale()) as usize
}

fn data() -> &'static Data {
    static DATA: OnceLock<Data> = OnceLock::new();
    DATA.get_or_init(|| {
        let d = Data {
            bg: background_edges(n_bg(), SPAN_US, 1),
            snow: snowfall(n_snow(), SPAN_US, 2),
            frame: frame(),
        };
        eprintln!(
            "data: {} background + {} snow events (snow spans {:?}..{:?} us)",
            d.bg.len(),
            d.snow.len(),
            d.snow.t.first(),
            d.snow.t.last()
        );
        d
    })
}

fn data_uniform() -> &'static Data {
    static DATA: OnceLock<Data> = OnceLock::new();
    DATA.get_or_init(|| Data {
        bg: background_uniform(n_bg(), SPAN_US, 1),
        snow: snowfall(n_snow(), SPAN_US, 2),
        frame: frame(),
    })
}

fn group<M: Measurement>(c: &mut Criterion<M>, name: &str, naive: bool) {
    let d = data();
    let du = data_uniform();
    let p = CompositeParams::default();
    let mut g = c.benchmark_group(name);
    g.sample_size(10);
    g.throughput(Throughput::Elements((d.bg.len() + d.snow.len()) as u64));
    g.bench_function("in_memory", |b| {
        b.iter(|| composite(&d.bg, &d.snow, &d.frame, &p).unwrap().len())
    });
    // The same with the compositor and the output buffers made once and reused.
    let mut c = Compositor::new(&d.frame, &p, d.snow.len()).unwrap();
    let mut out = Composited::default();
    g.bench_function("in_memory_reused", |b| {
        b.iter(|| {
            composite_into(&mut c, &d.bg, &d.snow, &mut out).unwrap();
            out.len()
        })
    });
    g.throughput(Throughput::Elements((du.bg.len() + du.snow.len()) as u64));
    g.bench_function("in_memory_uniform_bg", |b| {
        b.iter(|| composite(&du.bg, &du.snow, &du.frame, &p).unwrap().len())
    });
    g.throughput(Throughput::Elements((d.bg.len() + d.snow.len()) as u64));
    if naive {
        g.bench_function("straightforward", |b| {
            b.iter(|| straightforward(&d.bg, &d.snow, &d.frame, &p))
        });
    }
    g.finish();
}

fn cpu_benches(c: &mut Criterion<CpuTime>) {
    group(c, "composite_640x480_cpu", true);
}

fn wall_benches(c: &mut Criterion) {
    group(c, "composite_640x480_wall", false);
    cli_file_to_file(c);
}

/// `snowkey composite` on DSEC-layout files (Blosc zstd), 20 M + 4 M events, wall time.
fn cli_file_to_file(c: &mut Criterion) {
    use snowkey::io::dsec::{DsecWriteOptions, DsecWriter};
    let dir = tempfile::tempdir().expect("temp dir");
    let lum_path = dir.path().join("lum.png");
    let exe = &report::snowkey_bin();
    let mut g = c.benchmark_group("composite_640x480_wall");
    g.sample_size(10);
    let d = data();
    g.throughput(Throughput::Elements((d.bg.len() + d.snow.len()) as u64));
    g.bench_function("cli_file_to_file", |b| {
        // Inputs written only when this benchmark is selected.
        let write = |name: &str, ev: &Events| {
            let mut w = DsecWriter::create(dir.path().join(name), DsecWriteOptions::default())
                .expect("create");
            for k in (0..ev.len()).step_by(1 << 20) {
                w.write(&ev.slice(k..(k + (1 << 20)).min(ev.len())), None)
                    .expect("write");
            }
            w.finish().expect("finish");
        };
        write("bg.h5", &d.bg);
        write("snow.h5", &d.snow);
        let lum: Vec<u16> = d
            .frame
            .luminance
            .iter()
            .map(|&v| snowkey::io::images::to_u16(v))
            .collect();
        snowkey::io::images::write_grey16_raw(&lum_path, W as usize, H as usize, &lum)
            .expect("png");
        b.iter(|| {
            let st = std::process::Command::new(exe)
                .arg("composite")
                .arg("--background")
                .arg(dir.path().join("bg.h5"))
                .arg("--snow")
                .arg(dir.path().join("snow.h5"))
                .arg("--luminance")
                .arg(&lum_path)
                .args(["--brightness-value", "0.8", "--out"])
                .arg(dir.path().join("out.h5"))
                .stdout(std::process::Stdio::null())
                .status()
                .expect("run snowkey");
            assert!(st.success());
        })
    });
    g.finish();
}

criterion_group! {
    name = cpu;
    config = report::criterion().with_measurement(CpuTime);
    targets = cpu_benches
}
criterion_group! {
    name = wall;
    config = report::criterion();
    targets = wall_benches
}
criterion_main!(cpu, wall);
