//! DSEC I/O: windowed reads (50 ms and 1 s windows, consecutive, wrapping around the file)
//! and streaming writes, in events/s.
//!
//! The read file is `target/dsec_bench/synth_1e7.h5` (1e7 events at 1.5 Mev/s, written by
//! this bench with snowkey's writer if missing; `DSEC_BENCH_FILE` overrides it). Compare
//! with `scripts/dsec_py_bench.py` on the same file (`make bench-dsec` runs both).
//! `SNOWKEY_BENCH_SCALE` scales the file and the writes (`benches/common/report.rs`).

#[path = "common/report.rs"]
mod report;
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use snowkey::io::dsec::{DsecEventFile, DsecWriteOptions, DsecWriter};
use snowkey::io::Compression;
use snowkey::{Events, Micros};
use std::hint::black_box;
use std::path::PathBuf;

const RATE: u64 = 1_500_000;
const N_FILE: u64 = 10_000_000;
const T_OFFSET: i64 = 52_248_000_000;

fn splitmix64(i: u64) -> u64 {
    let mut z = i.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Events `a..b` of the synthetic stream (same formula as `examples/dsec_synth.rs`).
fn synth(a: u64, b: u64) -> Events {
    let mut ev = Events::with_capacity((b - a) as usize);
    for k in a..b {
        let h = splitmix64(k);
        let t = T_OFFSET + 1234 + (k as u128 * 1_000_000 / RATE as u128) as i64;
        ev.push(
            ((h >> 20) % 640) as u16,
            ((h >> 40) % 480) as u16,
            t,
            (h >> 63) as u8,
        );
    }
    ev
}

fn write_file(path: &std::path::Path, n: u64) {
    let opts = DsecWriteOptions {
        t_offset: Some(T_OFFSET),
        ..Default::default()
    };
    let mut w = DsecWriter::create(path, opts).expect("create");
    let mut a = 0;
    while a < n {
        let b = (a + 65536).min(n);
        w.write(&synth(a, b), None).expect("write");
        a = b;
    }
    w.finish().expect("finish");
}

fn bench_file() -> PathBuf {
    if let Ok(p) = std::env::var("DSEC_BENCH_FILE") {
        return PathBuf::from(p);
    }
    // A smoke run (`SNOWKEY_BENCH_SCALE` < 1) reads a smaller file of its own.
    let n = report::scaled(N_FILE as usize, 100_000) as u64;
    let name = if n == N_FILE {
        "synth_1e7.h5".to_string()
    } else {
        format!("synth_{n}.h5")
    };
    let p = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .join("target/dsec_bench")
        .join(name);
    if !p.exists() {
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        // Written under a temporary name first: an interrupted run leaves no short file.
        let part = p.with_extension("h5.part");
        write_file(&part, n);
        std::fs::rename(&part, &p).unwrap();
    }
    p
}

fn reads(c: &mut Criterion) {
    let path = bench_file();
    let f = DsecEventFile::open(&path).expect("open bench file");
    let (t_first, t_last) = (f.first_t().unwrap().0, f.last_t().unwrap().0);
    let mut g = c.benchmark_group("dsec_read_window");
    for (name, w_us) in [("50ms", 50_000i64), ("1s", 1_000_000)] {
        let nwin = ((t_last - t_first) / w_us).max(1);
        // Events in a window of this stream (uniform rate): the same for every window.
        let per = f
            .read_window(Micros(t_first), Micros(t_first + w_us))
            .unwrap()
            .len();
        g.throughput(Throughput::Elements(per as u64));
        let mut k = 0;
        g.bench_function(name, |b| {
            b.iter(|| {
                let t0 = t_first + (k % nwin) * w_us;
                k += 1;
                black_box(f.read_window(Micros(t0), Micros(t0 + w_us)).unwrap())
            })
        });
    }
    g.finish();
}

fn writes(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let n = report::scaled(1_000_000, 10_000) as u64;
    let batches: Vec<Events> = (0..n / 65536 + 1)
        .map(|i| synth(i * 65536, ((i + 1) * 65536).min(n)))
        .collect();
    let mut g = c.benchmark_group("dsec_write");
    g.sample_size(10);
    g.throughput(Throughput::Elements(n));
    // The default (zstd:2), DSEC's old default (zstd:5) and lz4: chunks compressed in
    // parallel on the rayon pool (h5write::ColumnWriter).
    for comp in [
        Compression::DEFAULT,
        Compression::Zstd(5),
        Compression::Lz4(5),
    ] {
        let name = format!("1e6_events_{}", comp.to_string().replace(':', ""));
        g.bench_function(&name, |b| {
            b.iter(|| {
                let p = dir.path().join("w.h5");
                let opts = DsecWriteOptions {
                    t_offset: Some(T_OFFSET),
                    compression: comp,
                    ..Default::default()
                };
                let mut w = DsecWriter::create(&p, opts).unwrap();
                for ev in &batches {
                    w.write(ev, None).unwrap();
                }
                w.finish().unwrap();
            })
        });
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = report::criterion();
    targets = reads, writes
}
criterion_main!(benches);
