//! Decoder throughput (events/s, one core): EVT 3.0 and EVT 2.0 on an in-memory 10 M
//! event synthetic stream with vectors, the two real fixtures, DAT, CSV and NumPy.
//!
//! `cargo bench --bench decode -- --warm-up-time 1 --measurement-time 3`
//! (`SNOWKEY_BENCH_SCALE` scales the synthetic streams: `benches/common/report.rs`.)

#[path = "common/cputime.rs"]
mod cputime;
#[path = "common/fixtures.rs"]
mod fixtures;
use cputime::CpuTime;
#[path = "common/report.rs"]
mod report;
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use snowkey::io::prophesee::synth::{synthetic_stream, SynthOptions};
use snowkey::io::prophesee::{
    encode_evt3, DatDecoder, Evt2Decoder, Evt2Encoder, Evt3Decoder, RawHeader,
};
use snowkey::io::{create_sink, read_all, Format, OpenOptions};
use snowkey::{Events, SensorSize};
use std::hint::black_box;
use std::path::PathBuf;

/// Events of the synthetic stream: 10 M (scaled in smoke runs).
fn n_synth() -> usize {
    report::scaled(10_000_000, 10_000)
}

type C = Criterion<CpuTime>;
const HD: SensorSize = SensorSize::new(1280, 720);

fn payload(bytes: &[u8]) -> &[u8] {
    let h = RawHeader::parse(bytes).expect("header");
    &bytes[h.data_offset..]
}

fn bench_synthetic(c: &mut C) {
    let n = n_synth();
    let ev = synthetic_stream(n, 7, &SynthOptions::default());
    let evt3 = encode_evt3(&ev, HD).unwrap();
    let mut evt2 = Vec::new();
    Evt2Encoder::new().encode(&ev, &mut evt2);
    let mut g = c.benchmark_group("decode_synthetic_10M");
    g.sample_size(10);
    g.throughput(Throughput::Elements(n as u64));
    let mut out = Events::with_capacity(n);
    let data3 = payload(&evt3);
    g.bench_function("evt3", |b| {
        b.iter(|| {
            out.clear();
            let mut d = Evt3Decoder::new(HD);
            d.decode(black_box(data3), &mut out);
            assert_eq!(out.len(), n);
        })
    });
    g.bench_function("evt2", |b| {
        b.iter(|| {
            out.clear();
            let mut d = Evt2Decoder::new(HD);
            d.decode(black_box(&evt2), &mut out);
            assert_eq!(out.len(), n, "evt2");
        })
    });
    let mut dat = Vec::new();
    snowkey::io::prophesee::dat::encode_dat(&ev, &mut dat);
    g.bench_function("dat", |b| {
        b.iter(|| {
            out.clear();
            let mut d = DatDecoder::new(HD);
            d.decode(black_box(&dat), &mut out);
            assert_eq!(out.len(), n, "dat");
        })
    });
    g.finish();
}

fn fixture(name: &str) -> PathBuf {
    fixtures::fixtures()
        .unwrap_or_default()
        .join("prophesee")
        .join(name)
}

fn bench_fixtures(c: &mut C) {
    let mut g = c.benchmark_group("decode_fixture");
    for (name, evt3, size) in [
        ("evk3_gen41_evt3.raw", true, HD),
        ("fx3_gen3_evt2.raw", false, SensorSize::new(640, 480)),
    ] {
        let Ok(bytes) = std::fs::read(fixture(name)) else {
            eprintln!("fixture {name} not found, skipped");
            continue;
        };
        let data = payload(&bytes);
        let mut out = Events::new();
        let n = if evt3 {
            Evt3Decoder::new(size).decode(data, &mut out);
            out.len()
        } else {
            Evt2Decoder::new(size).decode(data, &mut out);
            out.len()
        };
        g.throughput(Throughput::Elements(n as u64));
        g.bench_with_input(BenchmarkId::from_parameter(name), data, |b, data| {
            b.iter(|| {
                out.clear();
                if evt3 {
                    Evt3Decoder::new(size).decode(black_box(data), &mut out);
                } else {
                    Evt2Decoder::new(size).decode(black_box(data), &mut out);
                }
                out.len()
            })
        });
    }
    g.finish();
}

/// Whole-file reads through `read_all` (file I/O, blocks, batches) for each format.
fn bench_files(c: &mut C) {
    let n = report::scaled(1_000_000, 10_000);
    let ev = synthetic_stream(n, 9, &SynthOptions::default());
    let dir = tempfile::tempdir().unwrap();
    let mut g = c.benchmark_group("read_all_1M");
    g.sample_size(10);
    g.throughput(Throughput::Elements(n as u64));
    for (name, f) in [
        ("a.raw", Format::Evt3),
        ("b.raw", Format::Evt2),
        ("c.dat", Format::Dat),
        ("d.csv", Format::Csv),
        ("e.npy", Format::Npy),
        ("f.npz", Format::Npz),
    ] {
        let path = dir.path().join(name);
        let mut s = create_sink(&path, Some(f), HD).unwrap();
        s.write(&ev).unwrap();
        s.finish().unwrap();
        g.bench_function(f.name(), |b| {
            b.iter(|| {
                let (e, _) = read_all(&path, &OpenOptions::default()).unwrap();
                assert_eq!(e.len(), n);
            })
        });
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = report::criterion().with_measurement(CpuTime);
    targets = bench_synthetic, bench_fixtures, bench_files
}
criterion_main!(benches);
