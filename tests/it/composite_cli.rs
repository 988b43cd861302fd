//! `snowkey composite` end to end: DSEC files in, DSEC + labels out, equal to the library;
//! bad inputs fail with a clear message and write nothing.

use crate::composite_common::*;
use assert_cmd::Command;
use snowkey::composite::{composite, coverage_matte, CompositeParams, Frame};
use snowkey::io::dsec::{DsecEventFile, DsecWriteOptions, DsecWriter};
use snowkey::io::images;
use snowkey::{Events, Micros, SensorSize};
use std::path::{Path, PathBuf};

const T0: i64 = 1_600_000_000_000; // absolute µs, like DSEC

fn write_dsec(path: &Path, ev: &Events, t_offset: i64) {
    let opts = DsecWriteOptions {
        t_offset: Some(t_offset),
        ..Default::default()
    };
    let mut w = DsecWriter::create(path, opts).unwrap();
    w.write(ev, None).unwrap();
    w.finish().unwrap();
}

fn shift(mut ev: Events, d: i64) -> Events {
    for t in &mut ev.t {
        *t += d;
    }
    ev
}

struct Case {
    dir: tempfile::TempDir,
    size: SensorSize,
    bg: Events,
    snow: Events,
    frame: Frame,
}

impl Case {
    fn new(seed: u64) -> Self {
        let mut r = rng(seed);
        let size = SensorSize::new(32, 24);
        let bg = shift(random_stream(&mut r, size, 3000, 60_000), T0 + 20_000);
        let snow = shift(random_stream(&mut r, size, 1500, 60_000), T0 + 30_000);
        let mut frame = random_frame(&mut r, size, false);
        // Quantise as the PNGs will hold them.
        for v in frame
            .luminance
            .iter_mut()
            .chain(frame.brightness.iter_mut())
        {
            *v = images::to_u16(*v) as f64 / 65535.0;
        }
        let dir = tempfile::tempdir().unwrap();
        write_dsec(&dir.path().join("bg.h5"), &bg, T0 + 4_000);
        write_dsec(&dir.path().join("snow.h5"), &snow, T0);
        let png = |name: &str, v: &[f64]| {
            let q: Vec<u16> = v.iter().map(|&x| images::to_u16(x)).collect();
            images::write_grey16_raw(&dir.path().join(name), 32, 24, &q).unwrap();
        };
        png("lum.png", &frame.luminance);
        png("bri.png", &frame.brightness);
        Self {
            dir,
            size,
            bg,
            snow,
            frame,
        }
    }

    fn p(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    fn cmd(&self) -> Command {
        self.cmd_files(&self.p("bg.h5"), &self.p("snow.h5"))
    }

    fn cmd_files(&self, bg: &Path, snow: &Path) -> Command {
        let mut c = Command::cargo_bin("snowkey").unwrap();
        c.arg("composite")
            .arg("--background")
            .arg(bg)
            .arg("--snow")
            .arg(snow)
            .arg("--luminance")
            .arg(self.p("lum.png"))
            .arg("--out")
            .arg(self.p("out.h5"));
        c
    }
}

#[test]
fn file_to_file_equals_library() {
    let c = Case::new(5);
    let out = c
        .cmd()
        .args(["--brightness"])
        .arg(c.p("bri.png"))
        .args(["--contrast", "0.1", "--overlap-window-us", "300"])
        .args([
            "--max-occlusion-us",
            "4000",
            "--blend",
            "additive",
            "--alpha",
            "0.7",
        ])
        .args([
            "--polarity",
            "physical",
            "--refractory-us",
            "200",
            "--batch",
            "97",
        ])
        .arg("--exposure")
        .arg(format!("{}:{}", T0 + 30_000, T0 + 40_000))
        .arg("--matte")
        .arg(c.p("matte.png"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let params = CompositeParams {
        contrast: 0.1,
        overlap_window_us: 300,
        max_occlusion_us: 4000,
        alpha: 0.7,
        blend: snowkey::composite::Blend::Additive,
        polarity: snowkey::composite::Polarity::Physical,
        refractory_us: 200,
        thinning: None,
    };
    let want = composite(&c.bg, &c.snow, &c.frame, &params).unwrap();
    let f = DsecEventFile::open(c.p("out.h5")).unwrap();
    assert_eq!(f.t_offset(), T0 + 4_000, "background's t_offset is earlier");
    let n = f.len();
    assert_eq!(f.read_range(0, n).unwrap(), want.events);
    assert_eq!(f.read_labels(0, n).unwrap().unwrap(), want.labels);
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["background_kept"], want.counts.background_kept);
    assert_eq!(json["background_dropped"], want.counts.background_dropped);
    assert_eq!(json["snow_kept"], want.counts.snow_kept);
    assert_eq!(json["snow_dropped"], want.counts.snow_dropped);
    assert_eq!(json["snow_refractory"], want.counts.snow_refractory);
    assert!(want.counts.background_dropped > 0 && want.counts.snow_kept > 0);
    let (_, _, matte) = images::read_grey_u16(&c.p("matte.png")).unwrap();
    let m = coverage_matte(
        &c.snow,
        c.size,
        Micros(T0 + 30_000),
        Micros(T0 + 40_000),
        params.presence(),
    );
    assert_eq!(matte, m);
    assert!(m.iter().any(|&v| v > 0));
}

#[test]
fn thinning_from_cli_matches_library() {
    let c = Case::new(9);
    let k: Vec<u16> = (0..c.size.pixels())
        .map(|i| (i * 97 % 65536) as u16)
        .collect();
    images::write_grey16_raw(&c.p("k.png"), 32, 24, &k).unwrap();
    let out = c
        .cmd()
        .args([
            "--brightness-value",
            "0.8",
            "--seed",
            "7",
            "--sequence",
            "s",
        ])
        .args(["--sample", "000001", "--keep-probability"])
        .arg(c.p("k.png"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut frame = Frame::uniform_brightness(c.size, c.frame.luminance.clone(), 0.8);
    frame.keep_probability = Some(k.iter().map(|&v| v as f64 / 65535.0).collect());
    let params = CompositeParams {
        thinning: Some(snowkey::composite::ThinningKey::new(7, "s", "000001")),
        ..Default::default()
    };
    let want = composite(&c.bg, &c.snow, &frame, &params).unwrap();
    assert!(want.counts.background_thinned > 0);
    let f = DsecEventFile::open(c.p("out.h5")).unwrap();
    assert_eq!(f.read_range(0, f.len()).unwrap(), want.events);
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["background_thinned"], want.counts.background_thinned);
}

#[test]
fn t_offset_is_first_output_event_when_earlier() {
    let c = Case::new(3);
    // Snow starting before the background's t_offset.
    write_dsec(
        &c.p("snow.h5"),
        &shift(c.snow.clone(), -30_000),
        T0 - 20_000,
    );
    let out = c
        .cmd()
        .args(["--brightness-value", "0.9", "--contrast", "0"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let f = DsecEventFile::open(c.p("out.h5")).unwrap();
    let first = f.read_range(0, 1).unwrap().t[0];
    assert!(first < T0 + 4_000);
    assert_eq!(f.t_offset(), first);
}

/// docs/cli.md: an error starts with the file it concerns.
fn starts_with_file(err: &str, path: &std::path::Path) -> bool {
    err.starts_with(&format!("error: {}: ", path.display()))
}

fn fails(c: &Case, args: &[&str], needle: &str) {
    let out = c.cmd().args(args).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "should fail: {args:?}");
    assert!(err.contains(needle), "stderr `{err}` lacks `{needle}`");
    if needle.ends_with(".png") || needle.ends_with(".h5") {
        assert!(starts_with_file(&err, &c.p(needle)), "{err}");
    }
    assert!(!c.p("out.h5").exists(), "output left behind for {args:?}");
    let leftovers: Vec<_> = std::fs::read_dir(c.dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.starts_with("out") || n.starts_with(".out") || n.contains("matte"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn bad_parameters_fail_and_write_nothing() {
    let c = Case::new(1);
    let b = ["--brightness-value", "0.5"];
    let with = |extra: &[&'static str]| [&b[..], extra].concat();
    fails(
        &c,
        &with(&["--overlap-window-us", "0"]),
        "overlap_window_us",
    );
    fails(
        &c,
        &with(&["--overlap-window-us", "-5"]),
        "overlap_window_us",
    );
    fails(&c, &with(&["--max-occlusion-us", "0"]), "max_occlusion_us");
    fails(&c, &with(&["--refractory-us", "-1"]), "refractory_us");
    fails(&c, &with(&["--alpha", "1.5"]), "alpha");
    fails(&c, &with(&["--blend", "screen"]), "screen");
    fails(&c, &with(&["--polarity", "upside"]), "upside");
    fails(&c, &["--brightness-value", "1.5"], "[0, 1]");
    fails(&c, &["--brightness-value", "-0.1"], "[0, 1]");
    let m = c.p("matte.png");
    let ms = m.to_str().unwrap();
    fails(
        &c,
        &[&b[..], &["--exposure", "100:100", "--matte", ms]].concat(),
        "T1 > T0",
    );
}

#[test]
fn wrong_sizes_fail_and_write_nothing() {
    let c = Case::new(2);
    images::write_grey16_raw(&c.p("small.png"), 16, 24, &vec![0; 16 * 24]).unwrap();
    let small = c.p("small.png");
    fails(&c, &["--brightness", small.to_str().unwrap()], "small.png");
    // Events outside the 32 x 24 frame.
    let mut wide = c.bg.clone();
    wide.x[10] = 40;
    write_dsec(&c.p("wide.h5"), &wide, T0);
    let mut cmd = c.cmd_files(&c.p("wide.h5"), &c.p("snow.h5"));
    cmd.args(["--brightness-value", "0.5"]);
    let out = cmd.output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        starts_with_file(&err, &c.p("wide.h5")) && err.contains("outside"),
        "{err}"
    );
    assert!(!c.p("out.h5").exists());
    // A snow file declaring another sensor size (EVT 3.0 RAW, 64 x 48).
    let raw = c.p("snow.raw");
    let mut sink = snowkey::io::create_sink(&raw, None, SensorSize::new(64, 48)).unwrap();
    sink.write(&c.snow).unwrap();
    sink.finish().unwrap();
    let mut cmd = c.cmd_files(&c.p("bg.h5"), &raw);
    cmd.args(["--brightness-value", "0.5"]);
    let out = cmd.output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        starts_with_file(&err, &c.p("snow.raw")) && err.contains("64 x 48"),
        "{err}"
    );
    assert!(!c.p("out.h5").exists());
}

#[test]
fn unsorted_input_fails_and_writes_nothing() {
    let c = Case::new(4);
    let mut s = String::from("t,x,y,p\n");
    for (t, x) in [(T0 + 100, 1), (T0 + 50, 2), (T0 + 200, 3)] {
        s += &format!("{t},{x},1,1\n");
    }
    std::fs::write(c.p("snow.csv"), s).unwrap();
    let mut cmd = c.cmd_files(&c.p("bg.h5"), &c.p("snow.csv"));
    cmd.args(["--brightness-value", "0.5"]);
    let out = cmd.output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        starts_with_file(&err, &c.p("snow.csv")) && err.contains("sort"),
        "{err}"
    );
    assert!(!c.p("out.h5").exists());
}

/// `--keep-probability` must match the luminance's size (an error starting with the file,
/// nothing written), and `--seed` selects the thinning draws: another seed keeps another
/// set of background events, the same seed the same bytes.
#[test]
fn keep_probability_size_is_checked_and_seed_selects_the_draws() {
    let c = Case::new(10);
    images::write_grey16_raw(&c.p("k16.png"), 16, 24, &vec![30000; 16 * 24]).unwrap();
    let k16 = c.p("k16.png");
    fails(
        &c,
        &[
            "--brightness-value",
            "0.5",
            "--keep-probability",
            k16.to_str().unwrap(),
            "--seed",
            "1",
        ],
        "k16.png",
    );
    images::write_grey16_raw(&c.p("k.png"), 32, 24, &vec![32768; 32 * 24]).unwrap();
    let k = c.p("k.png");
    let run = |seed: &str| {
        let o = c
            .cmd()
            .args(["--brightness-value", "0.5", "--keep-probability"])
            .arg(&k)
            .args(["--seed", seed])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let f = DsecEventFile::open(c.p("out.h5")).unwrap();
        f.read_range(0, f.len()).unwrap()
    };
    let (a, b, a2) = (run("1"), run("2"), run("1"));
    assert_eq!(a, a2, "same seed, same output");
    assert_ne!(a, b, "another seed must draw other events");
    // k = 1/2: each seed keeps about half of the background that survives the overlap rule.
    let kept_without = {
        let o = c
            .cmd()
            .args(["--brightness-value", "0.5"])
            .output()
            .unwrap();
        assert!(o.status.success());
        let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        j["background_kept"].as_u64().unwrap() as f64
    };
    let snow_kept = {
        let f = DsecEventFile::open(c.p("out.h5")).unwrap();
        f.len() as f64 - kept_without
    };
    for ev in [&a, &b] {
        let bg = ev.len() as f64 - snow_kept;
        let sd = (kept_without * 0.25).sqrt();
        assert!(
            (bg - kept_without / 2.0).abs() < 5.0 * sd,
            "{bg} of {kept_without} kept at k = 1/2"
        );
    }
}

/// An input error found after the output has started streaming (a time going back deep in
/// the background, read in small batches) fails with the file and the event named, and
/// leaves no output or temporary file behind. Regression: the message named the file twice
/// (`error: late.csv: late.csv: line 2502: ...`).
#[test]
fn an_error_after_streaming_started_leaves_no_output_and_names_the_file_once() {
    let c = Case::new(11);
    let mut s = String::from("t,x,y,p\n");
    for i in 0..c.bg.len() {
        let t = if i == 2500 {
            c.bg.t[i - 1] - 1
        } else {
            c.bg.t[i]
        };
        s += &format!("{t},{},{},{}\n", c.bg.x[i], c.bg.y[i], c.bg.p[i]);
    }
    std::fs::write(c.p("late.csv"), s).unwrap();
    let out = c
        .cmd_files(&c.p("late.csv"), &c.p("snow.h5"))
        .args(["--brightness-value", "0.5", "--batch", "256"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    // Row 2502 of the file: the header, then event 2500 (0-based) on line 2502.
    assert!(
        starts_with_file(&err, &c.p("late.csv")) && err.contains("line 2502"),
        "{err}"
    );
    assert_eq!(err.matches("late.csv").count(), 1, "{err}");
    let left: Vec<_> = std::fs::read_dir(c.dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.contains("out"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}
