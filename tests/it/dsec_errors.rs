//! Bad DSEC input: every case gives an error naming the file and the object, a non-zero
//! exit from `snowkey inspect`, and no panic.

use crate::dsec_common::{fixture_seq, inspect_fails, inspect_json};
use snowkey::io::dsec::{DsecEventFile, DsecSequence};
use snowkey::Micros;
use std::path::{Path, PathBuf};

struct Craft {
    x: Vec<i64>,
    t: Vec<i64>,
    n_p: usize,
    x_float: bool,
    t_offset_shape: Vec<usize>,
    ms_to_idx: Option<Vec<u64>>,
    skip: &'static str,
    /// y and p chunked with Blosc too (x and t always are), so that the direct chunk
    /// reads apply.
    all_chunked: bool,
    /// Polarity values (default: alternating 0/1).
    p: Option<Vec<u8>>,
}

impl Default for Craft {
    fn default() -> Self {
        let t: Vec<i64> = (0..5000).map(|i| i * 3).collect();
        Self {
            x: (0..5000).map(|i| i % 640).collect(),
            t,
            n_p: 5000,
            x_float: false,
            t_offset_shape: vec![],
            ms_to_idx: None,
            skip: "",
            all_chunked: false,
            p: None,
        }
    }
}

/// A file found by the `hdf5` fuzz target, kept in `tests/data/fuzz/`.
fn fuzzed(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/fuzz")
        .join(name)
}

/// Write a DSEC-like file with the given defects (via the hdf5 crate directly).
fn craft(dir: &Path, name: &str, c: Craft) -> PathBuf {
    let path = dir.join(name);
    // The oldest file format, as h5py writes by default (DSEC's own files): object headers
    // without checksums, so the tests below can patch bytes of a message in place.
    let f = hdf5::File::with_options()
        .with_fapl(|p| p.libver_earliest())
        .create(&path)
        .unwrap();
    let g = f.create_group("events").unwrap();
    let n = c.t.len();
    if c.skip != "x" {
        if c.x_float {
            let v: Vec<f32> = c.x.iter().map(|&v| v as f32).collect();
            g.new_dataset_builder().with_data(&v).create("x").unwrap();
        } else {
            let v: Vec<u16> = c.x.iter().map(|&v| v as u16).collect();
            g.new_dataset_builder()
                .chunk(1024)
                .blosc_zstd(5, true)
                .with_data(&v)
                .create("x")
                .unwrap();
        }
    }
    let y: Vec<u16> = (0..n).map(|i| (i % 480) as u16).collect();
    if c.all_chunked {
        let b = g.new_dataset_builder().chunk(1024).blosc_zstd(5, true);
        b.with_data(&y).create("y").unwrap();
    } else {
        g.new_dataset_builder().with_data(&y).create("y").unwrap();
    }
    let t: Vec<u32> = c.t.iter().map(|&v| v as u32).collect();
    g.new_dataset_builder()
        .chunk(1024)
        .blosc_zstd(5, true)
        .with_data(&t)
        .create("t")
        .unwrap();
    if c.skip != "p" {
        let p: Vec<u8> =
            c.p.clone()
                .unwrap_or_else(|| (0..c.n_p).map(|i| (i % 2) as u8).collect());
        if c.all_chunked {
            let b = g.new_dataset_builder().chunk(1024).blosc_zstd(5, true);
            b.with_data(&p).create("p").unwrap();
        } else {
            g.new_dataset_builder().with_data(&p).create("p").unwrap();
        }
    }
    if c.skip != "ms_to_idx" {
        let ms = c.ms_to_idx.unwrap_or_else(|| {
            let last = *c.t.last().unwrap_or(&0);
            (0..=last / 1000)
                .map(|ms| c.t.partition_point(|&v| v < ms * 1000) as u64)
                .collect()
        });
        f.new_dataset_builder()
            .with_data(&ms)
            .create("ms_to_idx")
            .unwrap();
    }
    let off = f
        .new_dataset::<i64>()
        .shape(c.t_offset_shape.clone())
        .create("t_offset")
        .unwrap();
    let vals = vec![1_000_000i64; c.t_offset_shape.iter().product::<usize>().max(1)];
    if c.t_offset_shape.is_empty() {
        off.write_scalar(&vals[0]).unwrap();
    } else {
        off.write_raw(&vals).unwrap();
    }
    drop((g, off));
    f.close().unwrap();
    path
}

#[test]
fn missing_file_and_not_hdf5() {
    let dir = tempfile::tempdir().unwrap();
    let e = inspect_fails(&dir.path().join("nope.h5"));
    assert!(e.contains("nope.h5"), "{e}");
    let txt = dir.path().join("notes.h5");
    std::fs::write(&txt, "hello, not hdf5").unwrap();
    let e = inspect_fails(&txt);
    assert!(e.contains("not an HDF5 file"), "{e}");
    let e = DsecEventFile::open(&txt).unwrap_err().to_string();
    assert!(e.contains("notes.h5") && e.contains("HDF5"), "{e}");
}

#[test]
fn missing_datasets_name_the_object() {
    let dir = tempfile::tempdir().unwrap();
    for (skip, obj) in [
        ("p", "events/p"),
        ("x", "events/x"),
        ("ms_to_idx", "ms_to_idx"),
    ] {
        let p = craft(
            dir.path(),
            &format!("no_{skip}.h5"),
            Craft {
                skip,
                ..Default::default()
            },
        );
        let e = inspect_fails(&p);
        assert!(
            e.contains(&format!("`{obj}`")) && e.contains("missing"),
            "{e}"
        );
    }
}

#[test]
fn wrong_dtype_shape_and_lengths() {
    let dir = tempfile::tempdir().unwrap();
    let p = craft(
        dir.path(),
        "float_x.h5",
        Craft {
            x_float: true,
            ..Default::default()
        },
    );
    let e = inspect_fails(&p);
    assert!(e.contains("`events/x`") && e.contains("integer"), "{e}");

    let p = craft(
        dir.path(),
        "short_p.h5",
        Craft {
            n_p: 4999,
            ..Default::default()
        },
    );
    let e = inspect_fails(&p);
    assert!(
        e.contains("`events`") && e.contains("different lengths"),
        "{e}"
    );

    let p = craft(
        dir.path(),
        "toff.h5",
        Craft {
            t_offset_shape: vec![2],
            ..Default::default()
        },
    );
    let e = inspect_fails(&p);
    assert!(e.contains("`t_offset`") && e.contains("shape"), "{e}");
}

#[test]
fn t_offset_of_shape_one_is_accepted() {
    let dir = tempfile::tempdir().unwrap();
    let p = craft(
        dir.path(),
        "toff1.h5",
        Craft {
            t_offset_shape: vec![1],
            ..Default::default()
        },
    );
    let f = DsecEventFile::open(&p).unwrap();
    assert_eq!(f.t_offset(), 1_000_000);
    assert_eq!(f.first_t(), Some(Micros(1_000_000)));
}

#[test]
fn unsorted_timestamps() {
    let dir = tempfile::tempdir().unwrap();
    let mut t: Vec<i64> = (0..5000).map(|i| i * 3).collect();
    t.swap(2000, 2001);
    let p = craft(
        dir.path(),
        "unsorted.h5",
        Craft {
            t,
            ..Default::default()
        },
    );
    let e = inspect_fails(&p);
    assert!(e.contains("`events/t`") && e.contains("not sorted"), "{e}");
    let f = DsecEventFile::open(&p).unwrap();
    let e = f
        .read_window(Micros(1_005_000), Micros(1_007_000))
        .unwrap_err()
        .to_string();
    assert!(e.contains("events/t") && e.contains("not sorted"), "{e}");
}

#[test]
fn inconsistent_ms_to_idx() {
    let dir = tempfile::tempdir().unwrap();
    let t: Vec<i64> = (0..5000).map(|i| i * 3).collect();
    let mut ms: Vec<u64> = (0..=t[4999] / 1000)
        .map(|m| t.partition_point(|&v| v < m * 1000) as u64)
        .collect();
    ms[5] += 40; // points past the first event of ms 5
    let p = craft(
        dir.path(),
        "ms.h5",
        Craft {
            t: t.clone(),
            ms_to_idx: Some(ms.clone()),
            ..Default::default()
        },
    );
    let f = DsecEventFile::open(&p).unwrap();
    let e = f
        .read_window(Micros(1_005_000), Micros(1_006_000))
        .unwrap_err()
        .to_string();
    assert!(e.contains("ms.h5") && e.contains("`ms_to_idx`"), "{e}");
    drop(f);
    ms[5] = 99_999; // past the events and decreasing
    let p = craft(
        dir.path(),
        "ms2.h5",
        Craft {
            t,
            ms_to_idx: Some(ms),
            ..Default::default()
        },
    );
    let e = inspect_fails(&p);
    assert!(e.contains("`ms_to_idx`"), "{e}");
}

#[test]
fn truncated_fixture_copy() {
    let dir = tempfile::tempdir().unwrap();
    let src = std::fs::read(fixture_seq().join("events/left/events.h5")).unwrap();
    for frac in [0.1, 0.5, 0.9, 0.999] {
        let p = dir.path().join(format!("trunc_{frac}.h5"));
        std::fs::write(&p, &src[..(src.len() as f64 * frac) as usize]).unwrap();
        let e = inspect_fails(&p);
        assert!(e.contains("truncated") || e.contains("corrupt"), "{e}");
    }
}

#[test]
fn corrupt_chunk_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = std::fs::read(fixture_seq().join("events/left/events.h5")).unwrap();
    // Overwrite a stretch in the middle of the data (inside compressed chunks).
    let mid = bytes.len() / 2;
    for b in &mut bytes[mid..mid + 4096] {
        *b = 0xA5;
    }
    let p = dir.path().join("corrupt.h5");
    std::fs::write(&p, &bytes).unwrap();
    let e = inspect_fails(&p);
    assert!(e.contains("HDF5 object `events/"), "{e}");
}

#[test]
fn sequence_errors_name_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("seq_a");
    std::fs::create_dir_all(root.join("events/left")).unwrap();
    std::fs::create_dir_all(root.join("images/left")).unwrap();
    // no events.h5 yet
    let e = inspect_fails(&root);
    assert!(
        e.contains("events/left/events.h5") && e.contains("missing"),
        "{e}"
    );
    std::fs::copy(
        fixture_seq().join("events/left/events.h5"),
        root.join("events/left/events.h5"),
    )
    .unwrap();
    std::fs::write(root.join("images/timestamps.txt"), "100\n200\nabc\n").unwrap();
    let e = DsecSequence::open(&root).unwrap_err().to_string();
    assert!(
        e.contains("images/timestamps.txt") && e.contains("line 3") && e.contains("abc"),
        "{e}"
    );
    std::fs::write(root.join("images/timestamps.txt"), "100\n200\n").unwrap();
    std::fs::write(
        root.join("images/left/exposure_timestamps.txt"),
        "# start, end\n90, 110\n190\n",
    )
    .unwrap();
    let e = inspect_fails(&root);
    assert!(
        e.contains("exposure_timestamps.txt") && e.contains("line 3"),
        "{e}"
    );
    std::fs::write(
        root.join("images/left/exposure_timestamps.txt"),
        "# s, e\n90, 110\n190, 210\n",
    )
    .unwrap();
    assert_eq!(DsecSequence::open(&root).unwrap().exposures.len(), 2);
}

#[test]
fn written_file_is_released_while_another_is_open() {
    // Regression: a file written in-process must be readable by another process at once,
    // even while this process keeps another HDF5 file open.
    let dir = tempfile::tempdir().unwrap();
    let keep = DsecEventFile::open(fixture_seq().join("events/left/events.h5")).unwrap();
    let p = dir.path().join("w.h5");
    let ev = keep.read_range(0, 1000).unwrap();
    let mut w = snowkey::io::dsec::DsecWriter::create(&p, Default::default()).unwrap();
    w.write(&ev, None).unwrap();
    w.finish().unwrap();
    inspect_json(&p);
    drop(keep);
}

/// A Blosc filter whose parameters name an unknown compressor (a fuzz finding: reading it
/// crashed inside hdf5-metno's filter callback) is refused before any data are read.
#[test]
fn blosc_filter_with_unknown_compressor_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = craft(dir.path(), "badcomp.h5", Craft::default());
    let mut bytes = std::fs::read(&p).unwrap();
    // cd_values (u32 LE) end with clevel 5, shuffle 1, compressor 5 (zstd): make it 99.
    let pat: Vec<u8> = [5u32, 1, 5].iter().flat_map(|v| v.to_le_bytes()).collect();
    let mut hits = 0;
    for i in 0..bytes.len().saturating_sub(pat.len()) {
        if bytes[i..i + pat.len()] == pat[..] {
            bytes[i + 8] = 99;
            hits += 1;
        }
    }
    assert!(hits >= 1, "filter parameters not found in the crafted file");
    std::fs::write(&p, &bytes).unwrap();
    let e = inspect_fails(&p);
    assert!(
        e.contains("filter pipeline") && e.contains("corrupt"),
        "{e}"
    );
    let e = DsecEventFile::open(&p).unwrap_err().to_string();
    assert!(e.contains("filter pipeline"), "{e}");
}

/// A Blosc chunk whose header disagrees with the chunk (another fuzz finding: such a
/// header made hdf5-metno's Blosc callback hand HDF5 freed memory) is refused, naming the
/// dataset and the chunk, before HDF5 decodes it.
#[test]
fn blosc_chunk_header_that_disagrees_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = craft(dir.path(), "badhead.h5", Craft::default());
    let mut bytes = std::fs::read(&p).unwrap();
    // Chunks of events/t: Blosc version 2, typesize 4, nbytes 4096 (1024 u32 values).
    let mut hits = 0;
    for i in 4..bytes.len().saturating_sub(4) {
        if bytes[i - 4] == 2 && bytes[i - 1] == 4 && bytes[i..i + 4] == 4096u32.to_le_bytes() {
            bytes[i..i + 4].copy_from_slice(&8192u32.to_le_bytes());
            hits += 1;
        }
    }
    assert!(hits >= 1, "no Blosc chunk header found in the crafted file");
    std::fs::write(&p, &bytes).unwrap();
    let e = inspect_fails(&p);
    assert!(
        e.contains("`events/t`") && e.contains("Blosc header"),
        "{e}"
    );
}

/// A fuzzed file (kept in tests/data/fuzz) whose `events/t` lost its filter pipeline while
/// its chunks stayed Blosc-compressed: libhdf5 read past the 1280 stored bytes of a chunk
/// it took for 4096 unfiltered ones. Now refused before HDF5 reads it.
#[test]
fn unfiltered_chunk_smaller_than_a_chunk_is_refused() {
    let p = fuzzed("hdf5_chunk_larger_than_stored.h5");
    let e = inspect_fails(&p);
    assert!(
        e.contains("`events/t`") && e.contains("unfiltered chunk is 4096 bytes"),
        "{e}"
    );
}

/// An `ms_to_idx` far longer than the recording (a fuzz finding: its declared shape made
/// the reader allocate for it) is refused before it is read.
#[test]
fn ms_to_idx_longer_than_the_recording_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    // Events span 15 ms; 700 000 entries would be more than the ten minutes (600 001
    // entries) accepted past the last event.
    let p = craft(
        dir.path(),
        "long_ms.h5",
        Craft {
            ms_to_idx: Some(vec![5000; 700_000]),
            ..Default::default()
        },
    );
    let e = inspect_fails(&p);
    assert!(
        e.contains("`ms_to_idx`") && e.contains("700000 entries"),
        "{e}"
    );
}

/// Fuzz finding 8: a compact `u16` dataset whose layout message holds 2 bytes of data for
/// 3000 elements; libhdf5 1.10 copied past the buffer on `H5Dread`. Now refused when the
/// dataset is opened: by HDF5 2.2 itself (the default build), or by snowkey's own size check
/// when linked against Debian's 1.10 (`--no-default-features`).
#[test]
fn compact_dataset_smaller_than_its_shape_is_refused() {
    let p = fuzzed("hdf5_compact_smaller_than_shape.h5");
    let e = inspect_fails(&p);
    let own_check = e.contains("compact with 2 bytes stored") && e.contains("6000");
    let hdf5_2 = e.contains("size of compact dataset's data buffer doesn't match");
    assert!(e.contains("`events/y`") && (own_check || hdf5_2), "{e}");
}

/// Fuzz finding 11: a layout message with a chunk dimension of 0. Debian's libhdf5 1.10.8
/// divides by it inside `H5Dopen` (SIGFPE, before snowkey can look at the layout); HDF5 2.2,
/// which the default build links, refuses it. The process must exit with an error naming
/// the file and the dataset, not a signal.
///
/// In both builds: the default one gives HDF5 2.2's error; the `--no-default-features` one
/// (libhdf5 1.10) still takes the signal inside `H5Dopen`, and the binary's SIGFPE guard
/// turns it into an error starting with the file, exit 1 (`inspect_fails` checks both).
#[test]
fn zero_chunk_dimension_is_refused_not_a_crash() {
    let p = fuzzed("hdf5_chunk_dim_zero.h5");
    let e = inspect_fails(&p);
    if cfg!(feature = "static") {
        assert!(
            e.contains("`events/t`") && e.contains("bad dimensions for chunked storage"),
            "{e}"
        );
    } else if hdf5::library_version() < (1, 12, 0) {
        // Debian's 1.10.8 divides by the zero: the guard's error (exit 1, starts with the file).
        assert!(e.contains("crashed (SIGFPE) reading a corrupt file"), "{e}");
    } else {
        assert!(
            e.contains("`events/t`") && e.contains("bad dimensions for chunked storage"),
            "{e}"
        );
    }
}

/// The direct chunk reads (conversion and checks in the per-chunk tasks) report the same
/// errors as the HDF5 reads: out-of-order times inside a chunk, across a chunk boundary and
/// just outside a window, an `ms_to_idx` that disagrees, a polarity of 2.
#[test]
fn direct_reads_report_the_same_errors_as_hdf5_reads() {
    let dir = tempfile::tempdir().unwrap();
    let base: Vec<i64> = (0..5000).map(|i| i * 3).collect();
    let swapped = |a: usize| {
        let mut t = base.clone();
        t.swap(a, a + 1);
        t
    };
    let good_ms: Vec<u64> = (0..=base[4999] / 1000)
        .map(|m| base.partition_point(|&v| v < m * 1000) as u64)
        .collect();
    let mut ms = good_ms.clone();
    ms[5] += 40;
    // The event just after the window [4, 6) ms (index 2000) goes back in time.
    let mut after = base.clone();
    after[2000] = 5990;
    let mut pol: Vec<u8> = (0..5000).map(|i| (i % 2) as u8).collect();
    pol[3001] = 2;
    // (name, times, ms_to_idx, polarity, window [t0, t1) relative ms, expected text)
    type Case = (
        &'static str,
        Vec<i64>,
        Option<Vec<u64>>,
        Option<Vec<u8>>,
        i64,
        i64,
        &'static str,
    );
    let cases: Vec<Case> = vec![
        (
            "inside",
            swapped(2000),
            None,
            None,
            5,
            7,
            "not sorted: event 2001",
        ),
        (
            "boundary",
            swapped(1023),
            None,
            None,
            3,
            4,
            "not sorted: event 1024",
        ),
        (
            "neighbour",
            after,
            Some(good_ms),
            None,
            4,
            6,
            "not sorted: event 2000",
        ),
        ("ms", base.clone(), Some(ms), None, 5, 6, "`ms_to_idx`"),
        (
            "pol",
            base.clone(),
            None,
            Some(pol),
            8,
            10,
            "value 2 at index 3001",
        ),
    ];
    for (name, t, ms, p, w0, w1, want) in cases {
        let path = craft(
            dir.path(),
            &format!("{name}.h5"),
            Craft {
                t,
                ms_to_idx: ms,
                p,
                all_chunked: true,
                ..Default::default()
            },
        );
        let fast = DsecEventFile::open(&path).unwrap();
        assert!(fast.uses_fast_path(), "{name}");
        let mut slow = DsecEventFile::open(&path).unwrap();
        slow.disable_direct_reads();
        let (a, b) = (Micros(1_000_000 + w0 * 1000), Micros(1_000_000 + w1 * 1000));
        let ef = fast.read_window(a, b).expect_err(name).to_string();
        let es = slow.read_window(a, b).expect_err(name).to_string();
        assert!(ef.contains(want), "{name}: {ef}");
        assert_eq!(ef, es, "{name}");
        if name != "ms" {
            let ef = fast.read_range(0, 5000).unwrap_err().to_string();
            let es = slow.read_range(0, 5000).unwrap_err().to_string();
            assert!(ef.contains(want), "{name}: {ef}");
            assert_eq!(ef, es, "{name}");
        }
    }
}

/// Fuzz finding 9: a version-0 superblock whose driver information block (inside the
/// superblock itself) declares 4 GB; libhdf5 allocated and zeroed that much before failing.
/// Now refused before libhdf5 opens the file, at once and without the allocation.
#[test]
fn driver_block_beyond_the_file_is_refused_before_hdf5_opens_it() {
    let p = fuzzed("hdf5_driver_block_4gb.h5");
    let t = std::time::Instant::now();
    let e = inspect_fails(&p);
    assert!(
        e.contains("superblock") && e.contains("declares 4294967040 bytes"),
        "{e}"
    );
    assert!(t.elapsed().as_secs_f64() < 5.0, "took {:?}", t.elapsed());
}

/// Fuzz finding 10: the root group's cached B-tree and local heap addresses (superblock
/// symbol table entry) point at garbage; libhdf5 1.10 crashed with a NULL `memcpy` while
/// loading the heap on the first link look-up. Now refused before libhdf5 opens the file.
#[test]
fn root_group_addresses_that_point_at_garbage_are_refused() {
    let p = fuzzed("hdf5_root_heap_address_garbage.h5");
    let e = inspect_fails(&p);
    assert!(
        e.contains("superblock") && e.contains("root group's B-tree address 136"),
        "{e}"
    );
}

/// The binary's SIGFPE guard (finding 11's crash in libhdf5 1.10, exercised here in any
/// build): a SIGFPE while `inspect` waits on its input (a FIFO nobody writes) gives an
/// error that starts with that file and exit status 1, not death by the signal.
#[cfg(unix)]
#[test]
fn sigfpe_inside_a_c_library_is_an_error_naming_the_file() {
    use std::os::unix::process::ExitStatusExt;
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("events.h5");
    let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    // SAFETY: a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    let child = std::process::Command::new(assert_cmd::cargo::cargo_bin("snowkey"))
        .arg("inspect")
        .arg(&fifo)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    // Wait until the handler is installed (SIGFPE = 8: bit 7 of SigCgt).
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(20);
    loop {
        let st = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
        let cgt = st
            .lines()
            .find_map(|l| l.strip_prefix("SigCgt:"))
            .and_then(|v| u64::from_str_radix(v.trim(), 16).ok())
            .unwrap_or(0);
        if cgt & (1 << 7) != 0 {
            break;
        }
        assert!(std::time::Instant::now() < deadline, "no SIGFPE handler");
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    // SAFETY: signals our own child.
    assert_eq!(unsafe { libc::kill(pid as i32, libc::SIGFPE) }, 0);
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.signal(), None, "killed by a signal: {err}");
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.starts_with(&format!("error: {}: ", fifo.display())) && err.contains("SIGFPE"),
        "{err}"
    );
}
