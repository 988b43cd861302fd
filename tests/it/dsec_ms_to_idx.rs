//! Every DSEC-layout writer makes `ms_to_idx` long enough for DSEC's `EventSlicer` (which
//! refuses a window `[t0, t1)` whose `ceil((t1 - t_offset) / 1000)` is not an entry) to
//! serve any window up to the recording's end: `ceil(t1_last / 1000) + 1` entries (relative
//! to `t_offset`), each the first index with `t >= ms * 1000`, the tail equal to the event
//! count. Writers: `DsecWriter` itself, `convert`, `simulate snow`, `composite`,
//! `simulate scene` (here) and `generate`'s DSEC layout (tests/pipeline_dsec_layout.rs).

use assert_cmd::Command;
use snowkey::io::dsec::{DsecEventFile, DsecWriteOptions, DsecWriter};
use snowkey::io::images;
use snowkey::simulate::scene::{generate_sequence, SceneConfig};
use snowkey::Events;
use std::path::Path;

/// Check the table of `path` against a recording that ends at `t1_last` (absolute µs,
/// exclusive); returns the number of events.
fn check(path: &Path, t1_last: i64) -> u64 {
    let f = DsecEventFile::open(path).unwrap();
    let n = f.len();
    let off = f.t_offset();
    let rel: Vec<i64> = f
        .read_range(0, n)
        .unwrap()
        .t
        .iter()
        .map(|t| t - off)
        .collect();
    let ms = f.ms_to_idx();
    let end_ms = ((t1_last - off) as f64 / 1000.0).ceil() as usize;
    assert_eq!(
        ms.len(),
        end_ms + 1,
        "{}: ms_to_idx for a recording ending at {t1_last} µs (t_offset {off})",
        path.display()
    );
    for (m, &i) in ms.iter().enumerate() {
        let first = rel.iter().filter(|&&t| t < m as i64 * 1000).count() as u64;
        assert_eq!(i, first, "{}: ms_to_idx[{m}]", path.display());
    }
    assert_eq!(*ms.last().unwrap(), n, "tail = event count");
    n
}

fn events(ts: &[i64]) -> Events {
    let mut e = Events::new();
    for (i, &t) in ts.iter().enumerate() {
        e.push((i % 30) as u16, (i % 20) as u16, t, (i % 2) as u8);
    }
    e
}

fn write(path: &Path, ev: &Events, t_offset: i64, end: Option<i64>) {
    let opts = DsecWriteOptions {
        t_offset: Some(t_offset),
        ..Default::default()
    };
    let mut w = DsecWriter::create(path, opts).unwrap();
    w.write(ev, None).unwrap();
    if let Some(e) = end {
        w.cover_until(e);
    }
    w.finish().unwrap();
}

#[test]
fn writer_covers_the_last_event_and_the_given_end() {
    let d = tempfile::tempdir().unwrap();
    let off = 5_000_000;
    // Last event on a millisecond boundary: a window [.., last + 1) ends in the next one.
    for (last, end, t1) in [
        (2000, None, 2001),
        (2500, None, 2501),
        (2999, None, 3000),
        (2000, Some(7_000), 7_000),
        (2000, Some(7_001), 7_001),
        (2000, Some(1_000), 2001), // an end before the last event changes nothing
    ] {
        let p = d.path().join(format!("{last}_{end:?}.h5"));
        let ev = events(&[off, off + 10, off + 999, off + 1000, off + last]);
        write(&p, &ev, off, end.map(|e| off + e));
        assert_eq!(check(&p, off + t1), 5);
    }
    // No events: the given end still counts (all entries 0).
    let p = d.path().join("empty.h5");
    write(&p, &Events::new(), off, Some(off + 3500));
    assert_eq!(check(&p, off + 3500), 0);
    // An end more than ten minutes after the last event is cut at the reader's bound, and
    // the file opens.
    let p = d.path().join("far.h5");
    write(
        &p,
        &events(&[off + 1500]),
        off,
        Some(off + 2 * 3_600_000_000),
    );
    let f = DsecEventFile::open(&p).unwrap();
    assert_eq!(f.ms_to_idx().len(), 1 + 600_001);
    assert_eq!(*f.ms_to_idx().last().unwrap(), 1);
}

fn snowkey() -> Command {
    Command::cargo_bin("snowkey").unwrap()
}

fn ok(c: &mut Command) -> std::process::Output {
    let o = c.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    o
}

#[test]
fn convert_covers_the_last_event() {
    let d = tempfile::tempdir().unwrap();
    let csv = d.path().join("in.csv");
    std::fs::write(&csv, "t,x,y,p\n100,1,2,1\n1500,3,4,0\n4000,5,6,1\n").unwrap();
    let out = d.path().join("out.h5");
    ok(snowkey()
        .arg("convert")
        .arg(&csv)
        .arg(&out)
        .args(["--width", "30", "--height", "20"]));
    // t_offset = 100: the last event is at 3900 µs relative, a window to 4001 ends in ms 4.
    assert_eq!(check(&out, 4001), 3);
}

#[test]
fn simulate_snow_covers_the_whole_duration() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("snow.h5");
    let start = 1_234_567;
    ok(snowkey()
        .args(["simulate", "snow", "--width", "64", "--height", "48"])
        .args(["--duration-ms", "40", "--density", "5", "--seed", "3"])
        .arg("--start-us")
        .arg(start.to_string())
        .arg("--out")
        .arg(&out));
    // Events lie in (start, start + duration]: windows up to start + duration + 1.
    assert!(check(&out, start + 40_000 + 1) > 0);
}

#[test]
fn composite_covers_the_background_recording() {
    let d = tempfile::tempdir().unwrap();
    let t0 = 1_600_000_000_000;
    let bg: Vec<i64> = (0..400).map(|i| t0 + 20_000 + i * 97).collect();
    let snow: Vec<i64> = (0..300).map(|i| t0 + 21_000 + i * 113).collect();
    // The background's own table reaches 9 ms past its last event.
    let bg_end = bg.last().unwrap() + 9_000;
    write(&d.path().join("bg.h5"), &events(&bg), t0, Some(bg_end));
    write(&d.path().join("snow.h5"), &events(&snow), t0 + 5_000, None);
    let lum: Vec<u16> = vec![30_000; 30 * 20];
    images::write_grey16_raw(&d.path().join("lum.png"), 30, 20, &lum).unwrap();
    ok(snowkey()
        .current_dir(d.path())
        .args(["composite", "--background", "bg.h5", "--snow", "snow.h5"])
        .args(["--luminance", "lum.png", "--brightness-value", "0.8"])
        .args(["--out", "out.h5"]));
    // The output serves what the background served: up to its table's last millisecond.
    let served = t0 + ((bg_end - t0) as f64 / 1000.0).ceil() as i64 * 1000;
    assert!(check(&d.path().join("out.h5"), served) > 0);
}

#[test]
fn simulate_scene_covers_its_timeline() {
    let d = tempfile::tempdir().unwrap();
    let cfg = SceneConfig {
        frames: 2,
        fps: 50.0,
        exposure_us: 5000,
        dt_us: 2000,
        blur_samples: 1,
        seed: 5,
        ..SceneConfig::default()
    };
    let dest = d.path().join("zurich_sim_00_a");
    generate_sequence(&cfg, &dest, false, &mut |_| {}).unwrap();
    // Events lie in (t0, t_end]: windows up to t_end + 1.
    let tl = cfg.timeline();
    assert!(check(&dest.join("events/left/events.h5"), tl.t_end.0 + 1) > 0);
}
