//! `snowkey convert` end to end: lossless chains between formats and bad input.

use crate::rss_common::peak_rss_kb;
use assert_cmd::Command;
use snowkey::io::{read_all, OpenOptions};
use snowkey::Events;
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join(std::env::var("SNOWKEY_FIXTURES").unwrap_or_else(|_| "../shared/fixtures".into()))
        .join("prophesee")
        .join(name)
}

fn snowkey() -> Command {
    Command::cargo_bin("snowkey").unwrap()
}

fn read(p: &Path) -> Events {
    read_all(p, &OpenOptions::default()).unwrap().0
}

fn expected_evt3() -> Events {
    read(&fixture("evk3_gen41_evt3.expected.npz"))
}

/// Run `snowkey convert args...`, returning (success, stderr).
fn convert(args: &[&str]) -> (bool, String) {
    let out = snowkey().arg("convert").args(args).output().unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn convert_chain_dsec_csv_npy_is_lossless() {
    let d = tempfile::tempdir().unwrap();
    let want = expected_evt3();
    let raw = fixture("evk3_gen41_evt3.raw");
    let h5 = d.path().join("a.h5");
    let csv = d.path().join("b.csv");
    let npy = d.path().join("c.npy");
    let h5b = d.path().join("d.h5");
    let npz = d.path().join("e.npz");
    let raw2 = d.path().join("f.raw");
    let steps: [(&Path, &Path, &[&str]); 6] = [
        (&raw, &h5, &[]),
        (&h5, &csv, &[]),
        (&csv, &npy, &[]),
        (&npy, &h5b, &["--width", "1280", "--height", "720"]),
        (&h5b, &npz, &["--to", "npz"]),
        (&npz, &raw2, &["--width", "1280", "--height", "720"]),
    ];
    for (a, b, extra) in steps {
        let mut args = vec![s(a), s(b)];
        args.extend_from_slice(extra);
        let (ok, err) = convert(&args);
        assert!(ok, "{} -> {}: {err}", a.display(), b.display());
        assert!(
            err.contains("219596 events decoded, 219596 written"),
            "{err}"
        );
        assert!(read(b) == want, "{}: events differ", b.display());
    }
    // h5 -> csv -> h5 gives the same DSEC datasets back (t_offset included).
    let back = snowkey::io::dsec::DsecEventFile::open(&h5b).unwrap();
    let first = snowkey::io::dsec::DsecEventFile::open(&h5).unwrap();
    assert_eq!(back.t_offset(), first.t_offset());
    assert_eq!(back.ms_to_idx(), first.ms_to_idx());
}

#[test]
fn wrong_extension_is_read_by_content_with_a_warning() {
    let d = tempfile::tempdir().unwrap();
    let fake = d.path().join("recording.csv");
    std::fs::copy(fixture("evk3_gen41_evt3.raw"), &fake).unwrap();
    let out = d.path().join("out.npy");
    let (ok, err) = convert(&[s(&fake), s(&out)]);
    assert!(ok, "{err}");
    assert!(err.contains("does not match the content"), "{err}");
    assert!(read(&out) == expected_evt3());
}

fn payload_of(raw: &Path) -> Vec<u8> {
    let b = std::fs::read(raw).unwrap();
    let h = snowkey::io::prophesee::RawHeader::parse(&b).unwrap();
    b[h.data_offset..].to_vec()
}

#[test]
fn raw_without_header_needs_format_and_geometry() {
    let d = tempfile::tempdir().unwrap();
    let bare = d.path().join("bare.raw");
    std::fs::write(&bare, payload_of(&fixture("evk3_gen41_evt3.raw"))).unwrap();
    let out = d.path().join("out.csv");
    let (ok, err) = convert(&[s(&bare), s(&out)]);
    assert!(!ok);
    assert!(
        err.contains("bare.raw") && err.contains("--format"),
        "{err}"
    );
    let (ok, err) = convert(&[s(&bare), s(&out), "--format", "evt3"]);
    assert!(!ok);
    assert!(err.contains("--width"), "{err}");
    assert!(!out.exists());
    let (ok, err) = convert(&[
        s(&bare),
        s(&out),
        "--format",
        "evt3",
        "--width",
        "1280",
        "--height",
        "720",
    ]);
    assert!(ok, "{err}");
    assert!(read(&out) == expected_evt3());
}

#[test]
fn raw_header_without_geometry_is_an_error() {
    let d = tempfile::tempdir().unwrap();
    let f = d.path().join("nogeo.raw");
    let mut b = b"% evt 3.0\n% date today\n".to_vec();
    b.extend(payload_of(&fixture("evk3_gen41_evt3.raw")));
    std::fs::write(&f, b).unwrap();
    let (ok, err) = convert(&[s(&f), s(&d.path().join("o.csv"))]);
    assert!(!ok);
    assert!(
        err.contains("nogeo.raw") && err.contains("geometry") && err.contains("--width"),
        "{err}"
    );
}

#[test]
fn events_outside_geometry_are_dropped_and_counted() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("small.csv");
    let raw = fixture("evk3_gen41_evt3.raw");
    let (ok, err) = convert(&[s(&raw), s(&out), "--width", "640", "--height", "480"]);
    assert!(ok, "{err}");
    let want = expected_evt3();
    let inside = (0..want.len())
        .filter(|&i| want.x[i] < 640 && want.y[i] < 480)
        .count();
    let dropped = want.len() - inside;
    assert!(dropped > 0);
    assert!(
        err.contains(&format!(
            "warning: {dropped} events outside the sensor geometry dropped"
        )),
        "{err}"
    );
    assert_eq!(read(&out).len(), inside);
}

#[test]
fn csv_time_going_back_names_the_line_and_leaves_no_output() {
    let d = tempfile::tempdir().unwrap();
    let f = d.path().join("back.csv");
    std::fs::write(&f, "t,x,y,p\n10,1,1,1\n20,2,2,0\n15,3,3,1\n").unwrap();
    let out = d.path().join("o.npy");
    let (ok, err) = convert(&[s(&f), s(&out)]);
    assert!(!ok);
    assert!(
        err.contains("back.csv") && err.contains("line 4") && err.contains("goes back"),
        "{err}"
    );
    assert_eq!(
        std::fs::read_dir(d.path()).unwrap().count(),
        1,
        "no output or temp file left"
    );
}

#[test]
fn npy_time_going_back_names_the_row() {
    let d = tempfile::tempdir().unwrap();
    let f = d.path().join("back.npy");
    let mut b = snowkey::io::npy_header::build("'<i8'", "(3, 4)", None);
    for row in [[10i64, 1, 1, 1], [30, 2, 2, 0], [20, 3, 3, 1]] {
        for v in row {
            b.extend_from_slice(&v.to_le_bytes());
        }
    }
    std::fs::write(&f, b).unwrap();
    let (ok, err) = convert(&[s(&f), s(&d.path().join("o.csv"))]);
    assert!(!ok);
    assert!(err.contains("back.npy") && err.contains("row 2"), "{err}");
}

fn evt3_file(path: &Path, words: &[u16]) {
    let mut b = b"% evt 3.0\n% format EVT3;height=720;width=1280\n% end\n".to_vec();
    for w in words {
        b.extend_from_slice(&w.to_le_bytes());
    }
    std::fs::write(path, b).unwrap();
}

#[test]
fn raw_time_going_back_is_kept_counted_and_repairable() {
    let d = tempfile::tempdir().unwrap();
    let f = d.path().join("back.raw");
    // TIME_HIGH 1, TIME_LOW 0x100, y 5, x 7; TIME_LOW 0x010 (back), x 8.
    evt3_file(&f, &[0x8001, 0x6100, 0x0005, 0x2007, 0x6010, 0x2008]);
    let (ev, _) = read_all(&f, &OpenOptions::default()).unwrap();
    assert_eq!(
        ev.t,
        vec![4096 + 0x100, 4096 + 0x10],
        "openeb keeps the back-step"
    );
    let out = d.path().join("o.csv");
    let (ok, err) = convert(&[s(&f), s(&out)]);
    assert!(!ok);
    assert!(err.contains("--clamp-backwards"), "{err}");
    assert!(!out.exists());
    let (ok, err) = convert(&[s(&f), s(&out), "--clamp-backwards"]);
    assert!(ok, "{err}");
    assert!(err.contains("1 event times raised"), "{err}");
    assert_eq!(read(&out).t, vec![4096 + 0x100, 4096 + 0x100]);
}

#[test]
fn truncated_last_word_is_a_counted_repair() {
    let d = tempfile::tempdir().unwrap();
    let f = d.path().join("cut.raw");
    let b = std::fs::read(fixture("fx3_gen3_evt2.raw")).unwrap();
    std::fs::write(&f, &b[..b.len() - 3]).unwrap();
    let out = d.path().join("o.npy");
    let (ok, err) = convert(&[s(&f), s(&out)]);
    assert!(ok, "{err}");
    assert!(
        err.contains("1 bytes of a truncated last word ignored"),
        "{err}"
    );
    assert!(err.contains("truncated recording"), "{err}");
    let want = read(&fixture("fx3_gen3_evt2.expected.npz"));
    let got = read(&out);
    assert_eq!(got.len(), want.len() - 1);
    assert!(got == want.slice(0..want.len() - 1));
}

#[test]
fn garbage_is_an_error_without_output() {
    let d = tempfile::tempdir().unwrap();
    let f = d.path().join("noise.bin");
    let bytes: Vec<u8> = (0..10_000u32)
        .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
        .collect();
    std::fs::write(&f, bytes).unwrap();
    let out = d.path().join("o.csv");
    let (ok, err) = convert(&[s(&f), s(&out)]);
    assert!(!ok);
    assert!(
        err.contains("noise.bin") && err.contains("not a known event file"),
        "{err}"
    );
    assert!(!out.exists());
}

#[test]
fn metavision_hdf5_is_explained() {
    let d = tempfile::tempdir().unwrap();
    let f = d.path().join("mv.hdf5");
    {
        let h = hdf5::File::create(&f).unwrap();
        let g = h.create_group("CD").unwrap();
        g.new_dataset::<u8>().shape(4).create("events").unwrap();
    }
    let (ok, err) = convert(&[s(&f), s(&d.path().join("o.csv"))]);
    assert!(!ok);
    assert!(
        err.contains("ECF") && err.contains("metavision_file_to_dat"),
        "{err}"
    );
}

#[test]
fn roi_and_time_shift() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("roi.raw");
    let raw = fixture("fx3_gen3_evt2.raw");
    let args = [
        s(&raw),
        s(&out),
        "--to",
        "evt2",
        "--roi",
        "100,50,200,100",
        "--time-shift",
        "first",
    ];
    let (ok, err) = convert(&args);
    assert!(ok, "{err}");
    let want = read(&fixture("fx3_gen3_evt2.expected.npz"));
    let t0 = want.t[0];
    let mut exp = Events::new();
    for i in 0..want.len() {
        let (x, y) = (want.x[i], want.y[i]);
        if (100..300).contains(&x) && (50..150).contains(&y) {
            exp.push(x - 100, y - 50, want.t[i] - t0, want.p[i]);
        }
    }
    let (got, size) = read_all(&out, &OpenOptions::default()).unwrap();
    assert_eq!(size, Some(snowkey::SensorSize::new(200, 100)));
    assert!(got == exp);
    assert!(err.contains("outside the ROI dropped"), "{err}");
}

/// `--csv-columns`, `--csv-header` and `--time-unit` (docs/formats.md): a headerless
/// `x;y;p;t` file in seconds, a header of unknown names overridden by the flags, integer
/// times read as seconds; the output CSV is `t,x,y,p` in integer µs (rounded).
#[test]
fn convert_csv_columns_header_and_time_unit() {
    let d = tempfile::tempdir().unwrap();
    let want = "t,x,y,p\n1500,3,4,1\n2000001,5,6,0\n2000002,7,0,1\n";
    let check = |name: &str, text: &str, flags: &[&str]| {
        let inp = d.path().join(name);
        std::fs::write(&inp, text).unwrap();
        let out = d.path().join(format!("{name}.out.csv"));
        let mut args = vec![s(&inp), s(&out)];
        args.extend_from_slice(flags);
        let (ok, err) = convert(&args);
        assert!(ok, "{name}: {err}");
        assert_eq!(std::fs::read_to_string(&out).unwrap(), want, "{name}");
    };
    let body = "3;4;1;0.0015\n5;6;0;2.0000014\n7;0;1;2.0000016\n";
    check(
        "cols.csv",
        body,
        &["--csv-columns", "x,y,p,t", "--time-unit", "s"],
    );
    // Decimal times are seconds under `auto` too.
    check("auto.csv", body, &["--csv-columns", "x,y,p,t"]);
    // A header whose names mean nothing is skipped with `yes` and the flags give the order.
    check(
        "hdr.csv",
        &format!("a;b;c;d\n{body}"),
        &["--csv-columns", "x,y,p,t", "--csv-header", "yes"],
    );
    // Integer times in µs, the default; the same file with `--time-unit s` is 10^6 times later.
    check(
        "us.csv",
        "1500,3,4,1\n2000001,5,6,0\n2000002,7,0,1\n",
        &["--csv-header", "no", "--time-unit", "us"],
    );
    let inp = d.path().join("s.csv");
    std::fs::write(&inp, "1,3,4,1\n2,5,6,0\n").unwrap();
    let out = d.path().join("s.out.csv");
    let (ok, err) = convert(&[s(&inp), s(&out), "--time-unit", "s"]);
    assert!(ok, "{err}");
    assert_eq!(
        std::fs::read_to_string(&out).unwrap(),
        "t,x,y,p\n1000000,3,4,1\n2000000,5,6,0\n"
    );
    // Without the flags the headerless x;y;p;t file is read as t,x,y,p: polarity 0.0015 is
    // an error naming the line, and nothing is written.
    let inp = d.path().join("cols.csv");
    let out = d.path().join("plain.csv");
    let (ok, err) = convert(&[s(&inp), s(&out)]);
    assert!(!ok && err.contains("line 1"), "{err}");
    assert!(
        err.starts_with(&format!("error: {}", inp.display())),
        "{err}"
    );
    assert!(!out.exists());
}

/// Recordings are never read whole (docs/cli.md, convert: memory stays bounded): converting
/// a 12 M-event EVT 3.0 recording (156 MB as in-memory events) to EVT 2.0 and inspecting it
/// peak below 100 MB, and the peak hardly grows from a 2 M-event prefix (a few seconds).
#[test]
fn convert_and_inspect_memory_does_not_grow_with_the_recording() {
    let d = tempfile::tempdir().unwrap();
    let size = snowkey::SensorSize::new(1280, 720);
    let write = |name: &str, batches: usize| {
        let p = d.path().join(name);
        let mut sink = snowkey::io::create_sink(&p, None, size).unwrap();
        let mut t0 = 0;
        for k in 0..batches {
            let opts = snowkey::io::prophesee::synth::SynthOptions {
                size,
                t0,
                ..Default::default()
            };
            let ev = snowkey::io::prophesee::synth::synthetic_stream(1_000_000, k as u64, &opts);
            t0 = *ev.t.last().unwrap();
            sink.write(&ev).unwrap();
        }
        sink.finish().unwrap();
        p
    };
    let (small, big) = (write("small.raw", 2), write("big.raw", 12));
    let os = |s: &str| std::ffi::OsString::from(s);
    let mut peaks = Vec::new();
    for (inp, out) in [(&small, "small.evt2.raw"), (&big, "big.evt2.raw")] {
        let conv = peak_rss_kb(&[
            os("convert").as_os_str(),
            inp.as_os_str(),
            d.path().join(out).as_os_str(),
            os("--to").as_os_str(),
            os("evt2").as_os_str(),
        ]);
        let insp = peak_rss_kb(&[os("inspect").as_os_str(), inp.as_os_str()]);
        peaks.push((conv, insp));
    }
    eprintln!(
        "peak RSS kB (convert, inspect): 2 M events {:?}, 12 M events {:?}",
        peaks[0], peaks[1]
    );
    let whole_kb = 12_000_000 * 13 / 1024;
    for (what, small, big) in [
        ("convert", peaks[0].0, peaks[1].0),
        ("inspect", peaks[0].1, peaks[1].1),
    ] {
        assert!(
            big < 100 * 1024,
            "{what}: {big} kB (a whole read is {whole_kb} kB)"
        );
        assert!(
            big < small + 30 * 1024,
            "{what}: {small} kB -> {big} kB with 6x the events"
        );
    }
    assert_eq!(
        read_all(&d.path().join("big.evt2.raw"), &OpenOptions::default())
            .unwrap()
            .0
            .len(),
        12_000_000
    );
}

/// `--compression` sets the filter of an .h5 output (events unchanged); for a format
/// without compression, and for a bad value, it is an error naming the file or the value
/// that leaves no output.
#[test]
fn convert_compression_choice() {
    let d = tempfile::tempdir().unwrap();
    let want = expected_evt3();
    let raw = fixture("evk3_gen41_evt3.raw");
    let mut sizes = Vec::new();
    for c in ["zstd:1", "zstd:5", "lz4", "none", "gzip:1"] {
        let h5 = d.path().join(format!("{}.h5", c.replace(':', "_")));
        let (ok, err) = convert(&[s(&raw), s(&h5), "--compression", c]);
        assert!(ok, "{c}: {err}");
        assert!(read(&h5) == want, "{c}: events differ");
        let f = hdf5::File::open(&h5).unwrap();
        let got = f.dataset("events/x").unwrap().filters();
        let want_c: snowkey::io::Compression = c.parse().unwrap();
        use hdf5::filters::{Blosc, BloscShuffle, Filter};
        let want_f = match want_c {
            snowkey::io::Compression::Zstd(l) => {
                vec![Filter::Blosc(Blosc::ZStd, l, BloscShuffle::Byte)]
            }
            snowkey::io::Compression::Lz4(l) => {
                vec![Filter::Blosc(Blosc::LZ4, l, BloscShuffle::Byte)]
            }
            snowkey::io::Compression::Deflate(l) => vec![Filter::Deflate(l)],
            snowkey::io::Compression::None => vec![],
        };
        assert_eq!(got, want_f, "{c}");
        sizes.push(std::fs::metadata(&h5).unwrap().len());
    }
    // Uncompressed is the largest; zstd:5 no larger than zstd:1.
    assert!(sizes[3] > sizes[0] && sizes[3] > sizes[2], "{sizes:?}");
    assert!(sizes[1] <= sizes[0], "{sizes:?}");
    let csv = d.path().join("x.csv");
    let (ok, err) = convert(&[s(&raw), s(&csv), "--compression", "lz4"]);
    assert!(
        !ok && err.contains("x.csv") && err.contains("HDF5"),
        "{err}"
    );
    let h5 = d.path().join("bad.h5");
    let (ok, err) = convert(&[s(&raw), s(&h5), "--compression", "zstd:10"]);
    assert!(
        !ok && err.contains("zstd:10") && err.contains("--compression"),
        "{err}"
    );
    assert!(!csv.exists() && !h5.exists());
}

/// Disk full while writing (a 1 MB tmpfs for a 2 MB output; needs root): one error naming the output file and
/// the cause, exit status 1, and nothing left in the folder.
#[test]
fn disk_full_is_reported_once_and_leaves_nothing() {
    let d = tempfile::tempdir().unwrap();
    let full = d.path().join("full");
    std::fs::create_dir(&full).unwrap();
    let mounted = std::process::Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=1m", "tmpfs"])
        .arg(&full)
        .output()
        .is_ok_and(|o| o.status.success());
    if !mounted {
        eprintln!("SKIPPED disk_full_is_reported_once_and_leaves_nothing: cannot mount a tmpfs (not root?)");
        return;
    }
    let out = full.join("out.h5");
    let raw = fixture("evk3_gen41_evt3.raw");
    let (ok, err) = convert(&[s(&raw), s(&out), "--compression", "none"]);
    let left: Vec<_> = std::fs::read_dir(&full)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    let _ = std::process::Command::new("umount").arg(&full).status();
    assert!(!ok, "{err}");
    assert!(
        err.contains("out.h5") && err.contains("No space left"),
        "{err}"
    );
    assert_eq!(err.matches("error:").count(), 1, "{err}");
    assert!(left.is_empty(), "left behind: {left:?}");
}
