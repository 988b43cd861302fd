//! DSEC reader/writer: the shared fixture, round trips, the window rule against a brute
//! force slice, streaming sources.

use crate::dsec_common;
use crate::dsec_common::fixture_seq;
use snowkey::io::dsec::{DsecEventFile, DsecWriteOptions, DsecWriter, DSEC_SENSOR};
use snowkey::io::EventSource;
use snowkey::{Events, Micros};

fn sums(ev: &Events) -> (u64, u64, i128, u64) {
    (
        ev.x.iter().map(|&v| v as u64).sum(),
        ev.y.iter().map(|&v| v as u64).sum(),
        ev.t.iter().map(|&v| v as i128).sum(),
        ev.p.iter().map(|&v| v as u64).sum(),
    )
}

#[test]
fn fixture_figures_match_expected_json() {
    let exp = dsec_common::expected();
    let f = DsecEventFile::open(fixture_seq().join("events/left/events.h5")).unwrap();
    assert_eq!(f.len(), exp["events"].as_u64().unwrap());
    assert_eq!(f.t_offset(), exp["t_offset"].as_i64().unwrap());
    assert_eq!(f.first_t(), Some(Micros(exp["t_first"].as_i64().unwrap())));
    assert_eq!(f.last_t(), Some(Micros(exp["t_last"].as_i64().unwrap())));
    assert_eq!(f.sensor_size(), DSEC_SENSOR);
    let all = f.read_range(0, f.len()).unwrap();
    let (sx, sy, st, sp) = sums(&all);
    assert_eq!(sx, exp["sum_x"].as_u64().unwrap());
    assert_eq!(sy, exp["sum_y"].as_u64().unwrap());
    assert_eq!(st, exp["sum_t_abs"].as_i64().unwrap() as i128);
    assert_eq!(sp, exp["sum_p"].as_u64().unwrap());
}

#[test]
fn windows_match_brute_force_and_tile_the_stream() {
    let f = DsecEventFile::open(fixture_seq().join("events/left/events.h5")).unwrap();
    let all = f.read_range(0, f.len()).unwrap();
    let t_first = f.first_t().unwrap().0;
    // Unaligned edges, windows before, across and after the data.
    let edges: Vec<i64> = (-3..40).map(|k| t_first - 2_345 + k * 7_777).collect();
    let mut total = 0;
    for w in edges.windows(2) {
        let (t0, t1) = (Micros(w[0]), Micros(w[1]));
        let got = f.read_window(t0, t1).unwrap();
        assert_eq!(got, all.window(t0, t1), "window [{}, {})", w[0], w[1]);
        total += got.len();
    }
    assert_eq!(
        total,
        all.window(Micros(edges[0]), Micros(*edges.last().unwrap()))
            .len()
    );
    // Far outside and empty windows.
    assert!(f.read_window(Micros(0), Micros(10)).unwrap().is_empty());
    assert!(f
        .read_window(Micros(i64::MAX - 10), Micros(i64::MAX))
        .unwrap()
        .is_empty());
    assert!(f
        .read_window(Micros(t_first + 5), Micros(t_first + 5))
        .unwrap()
        .is_empty());
    assert_eq!(
        f.read_window(Micros(i64::MIN), Micros(i64::MAX)).unwrap(),
        all
    );
}

#[test]
fn source_streams_every_event_in_order() {
    let f = DsecEventFile::open(fixture_seq().join("events/left/events.h5")).unwrap();
    let all = f.read_range(0, f.len()).unwrap();
    let mut src = f.into_source();
    let mut got = Events::new();
    while let Some(b) = src.next_batch(30_001).unwrap() {
        assert!(b.len() <= 30_001);
        got.extend_from(&b);
    }
    assert_eq!(got, all);
    assert_eq!(src.sensor_size(), Some(DSEC_SENSOR));
}

fn synthetic(n: usize, t0: i64, seed: u64) -> Events {
    let mut ev = Events::with_capacity(n);
    let mut s = seed;
    let mut t = t0;
    for _ in 0..n {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        t += ((s >> 33) % 7) as i64; // gaps of 0..6 µs, ties included
        ev.push(
            ((s >> 20) % 640) as u16,
            ((s >> 40) % 480) as u16,
            t,
            ((s >> 62) & 1) as u8,
        );
    }
    ev
}

#[test]
fn writer_round_trip_with_labels_and_ms_to_idx() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("events.h5");
    let ev = synthetic(100_000, 1_000_000_123, 7);
    let labels: Vec<u8> = (0..ev.len()).map(|i| (i % 3 == 0) as u8).collect();
    let opts = DsecWriteOptions {
        t_offset: Some(1_000_000_000),
        with_label: true,
        chunk: 4096,
        compression: snowkey::io::Compression::Zstd(3),
    };
    let mut w = DsecWriter::create(&path, opts).unwrap();
    for (a, b) in [
        (0, 1),
        (1, 5000),
        (5000, 5000),
        (5000, 77_777),
        (77_777, ev.len()),
    ] {
        w.write(&ev.slice(a..b), Some(&labels[a..b])).unwrap();
    }
    assert!(!path.exists(), "nothing at the final name before finish");
    w.finish().unwrap();
    let f = DsecEventFile::open(&path).unwrap();
    assert_eq!(f.t_offset(), 1_000_000_000);
    assert_eq!(f.read_range(0, f.len()).unwrap(), ev);
    assert_eq!(f.read_labels(0, f.len()).unwrap().unwrap(), labels);
    // ms_to_idx: searchsorted-left of ms * 1000 over relative t, up to the millisecond
    // that a window ending just after the last event, [.., t_last + 1), needs:
    // ceil((t_last + 1) / 1000), so DSEC's slicer serves it.
    let rel: Vec<i64> = ev.t.iter().map(|t| t - 1_000_000_000).collect();
    let end_ms = ((*rel.last().unwrap() + 1) as f64 / 1000.0).ceil() as i64;
    let want: Vec<u64> = (0..=end_ms)
        .map(|ms| rel.partition_point(|&t| t < ms * 1000) as u64)
        .collect();
    assert_eq!(*want.last().unwrap(), ev.len() as u64);
    assert_eq!(f.ms_to_idx(), &want[..]);
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 1, "no temp files left: {names:?}");
}

/// Two writes of the same events, a second apart, give the same bytes (no object times in
/// the headers), in the oldest HDF5 file format (superblock version 0, as h5py writes).
#[test]
fn writer_output_is_byte_identical_across_runs() {
    let dir = tempfile::tempdir().unwrap();
    let ev = synthetic(20_000, 5_000_000, 3);
    let write = |name: &str| {
        let path = dir.path().join(name);
        let mut w = DsecWriter::create(&path, DsecWriteOptions::default()).unwrap();
        w.write(&ev, None).unwrap();
        w.finish().unwrap();
        std::fs::read(path).unwrap()
    };
    let a = write("a.h5");
    std::thread::sleep(std::time::Duration::from_millis(1100));
    let b = write("b.h5");
    assert!(a == b, "two runs wrote different bytes");
    assert_eq!(&a[..8], b"\x89HDF\r\n\x1a\n");
    assert_eq!(a[8], 0, "superblock version");
}

#[test]
fn writer_default_offset_is_first_event_and_drop_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("a.h5");
    let ev = synthetic(1000, 52_000_000_000, 3);
    let mut w = DsecWriter::create(&path, DsecWriteOptions::default()).unwrap();
    w.write(&ev, None).unwrap();
    w.finish().unwrap();
    let f = DsecEventFile::open(&path).unwrap();
    assert_eq!(f.t_offset(), ev.t[0]);
    assert_eq!(f.read_range(0, 1000).unwrap(), ev);

    let p2 = dir.path().join("b.h5");
    let mut w = DsecWriter::create(&p2, DsecWriteOptions::default()).unwrap();
    w.write(&ev, None).unwrap();
    drop(w);
    let n = std::fs::read_dir(dir.path()).unwrap().count();
    assert_eq!(n, 1, "a dropped writer leaves no file");
}

#[test]
fn writer_rejects_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.h5");
    let ev = synthetic(10, 5_000_000_000, 1);
    // relative t beyond u32
    let mut w = DsecWriter::create(
        &path,
        DsecWriteOptions {
            t_offset: Some(0),
            ..Default::default()
        },
    )
    .unwrap();
    let e = w.write(&ev, None).unwrap_err().to_string();
    assert!(
        e.contains("bad.h5") && e.contains("events/t") && e.contains("u32"),
        "{e}"
    );
    drop(w);
    // unsorted across batches
    let mut w = DsecWriter::create(&path, DsecWriteOptions::default()).unwrap();
    w.write(&ev.slice(5..10), None).unwrap();
    let e = w.write(&ev.slice(0..5), None).unwrap_err().to_string();
    assert!(e.contains("back in time"), "{e}");
    drop(w);
    // labels expected
    let mut w = DsecWriter::create(
        &path,
        DsecWriteOptions {
            with_label: true,
            ..Default::default()
        },
    )
    .unwrap();
    assert!(w
        .write(&ev, None)
        .unwrap_err()
        .to_string()
        .contains("events/label"));
    drop(w);
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

#[test]
fn empty_stream_writes_a_valid_empty_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("e.h5");
    DsecWriter::create(&path, DsecWriteOptions::default())
        .unwrap()
        .finish()
        .unwrap();
    let f = DsecEventFile::open(&path).unwrap();
    assert_eq!(f.len(), 0);
    assert_eq!(f.first_t(), None);
    assert!(f.read_window(Micros(0), Micros(1000)).unwrap().is_empty());
}

#[test]
fn direct_chunk_reads_equal_hdf5_reads() {
    // Odd chunk size, a partial last chunk, windows crossing chunk edges.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("odd.h5");
    let ev = synthetic(54_321, 7_000_000_000, 11);
    let opts = DsecWriteOptions {
        chunk: 1000,
        ..Default::default()
    };
    let mut w = DsecWriter::create(&path, opts).unwrap();
    w.write(&ev, None).unwrap();
    w.finish().unwrap();
    for p in [path, fixture_seq().join("events/left/events.h5")] {
        let fast = DsecEventFile::open(&p).unwrap();
        assert!(fast.uses_fast_path());
        let mut slow = DsecEventFile::open(&p).unwrap();
        slow.disable_direct_reads();
        assert!(!slow.uses_fast_path());
        let t0 = fast.first_t().unwrap().0;
        for k in 0..60 {
            let (a, b) = (Micros(t0 - 500 + k * 3_333), Micros(t0 + 1_200 + k * 5_555));
            assert_eq!(
                fast.read_window(a, b).unwrap(),
                slow.read_window(a, b).unwrap()
            );
        }
        let n = fast.len();
        for (a, b) in [(0, n), (0, 1), (n - 1, n), (999, 1001), (17, n / 2)] {
            assert_eq!(
                fast.read_range(a, b).unwrap(),
                slow.read_range(a, b).unwrap()
            );
        }
    }
}

/// Chunks are compressed on the rayon pool and written in index order: the file's bytes
/// are the same for 1, 2 and 3 threads, for every compression, and read back as written
/// (also through libhdf5's own filter, `disable_direct_reads`). Chunks of 1000 and 150 k
/// events: several parallel batches and a partial last chunk.
#[test]
fn writer_bytes_do_not_depend_on_thread_count() {
    use snowkey::io::Compression;
    let dir = tempfile::tempdir().unwrap();
    let ev = synthetic(150_000, 3_000_000, 5);
    let labels: Vec<u8> = (0..ev.len()).map(|i| (i % 5 == 0) as u8).collect();
    for comp in [
        Compression::Zstd(1),
        Compression::Zstd(5),
        Compression::Lz4(5),
        Compression::Deflate(4),
        Compression::None,
    ] {
        let mut files = Vec::new();
        for threads in [1, 2, 3] {
            let path = dir.path().join(format!("{threads}.h5"));
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let opts = DsecWriteOptions {
                    with_label: true,
                    chunk: 1000,
                    compression: comp,
                    ..Default::default()
                };
                let mut w = DsecWriter::create(&path, opts).unwrap();
                for (a, b) in [(0, 7), (7, 60_000), (60_000, ev.len())] {
                    w.write(&ev.slice(a..b), Some(&labels[a..b])).unwrap();
                }
                w.finish().unwrap();
            });
            files.push(std::fs::read(&path).unwrap());
            for direct in [true, false] {
                let mut f = DsecEventFile::open(&path).unwrap();
                if !direct {
                    f.disable_direct_reads();
                }
                assert_eq!(f.read_range(0, f.len()).unwrap(), ev, "{comp}");
                assert_eq!(f.read_labels(0, f.len()).unwrap().unwrap(), labels);
            }
        }
        assert!(files[0] == files[1], "{comp}: 1 and 2 threads differ");
        assert!(files[0] == files[2], "{comp}: 1 and 3 threads differ");
        // The filter recorded is the one asked for (Blosc 32001 with its codec and level).
        let f = hdf5::File::open(dir.path().join("1.h5")).unwrap();
        let filters = f.dataset("events/t").unwrap().filters();
        use hdf5::filters::{Blosc, BloscShuffle, Filter};
        let want = match comp {
            Compression::Zstd(l) => vec![Filter::Blosc(Blosc::ZStd, l, BloscShuffle::Byte)],
            Compression::Lz4(l) => vec![Filter::Blosc(Blosc::LZ4, l, BloscShuffle::Byte)],
            Compression::Deflate(l) => vec![Filter::Deflate(l)],
            Compression::None => vec![],
        };
        assert_eq!(filters, want, "{comp}");
    }
}
