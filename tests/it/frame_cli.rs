//! `snowkey frame` end to end: outputs equal the spec's formulas, the matte equals the
#![allow(clippy::needless_range_loop)]
//! compositor's coverage, and bad input fails with the file named and nothing written.

use assert_cmd::Command;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use snowkey::composite::presence::{covered_us, PresenceParams};
use snowkey::events::{Events, Micros, SensorSize};
use snowkey::io::dsec::{DsecWriteOptions, DsecWriter};
use snowkey::io::images::{self, Rgb};
use std::path::{Path, PathBuf};

use crate::render_common::{direct_gaussian, luminance, max_diff, u16_of};

const W: usize = 64;
const H: usize = 48;

fn random_inputs(dir: &Path) -> (PathBuf, PathBuf, Rgb, Vec<f32>) {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut p = || (0..W * H).map(|_| rng.random::<f64>()).collect::<Vec<_>>();
    let img = Rgb::from_planes(W, H, [p(), p(), p()]).unwrap();
    let ip = dir.join("j.png");
    images::write_rgb8(&ip, &img).unwrap();
    let img = images::read_rgb(&ip).unwrap(); // quantised, as the CLI sees it
    let d: Vec<f32> = (0..W * H)
        .map(|i| ((i * 7919) % 1000) as f32 / 999.0)
        .collect();
    let dp = dir.join("d.exr");
    images::write_exr_z(&dp, W, H, &d).unwrap();
    (ip, dp, img, d)
}

fn snow_file(dir: &Path) -> (PathBuf, Events) {
    let mut e = Events::new();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut t = 0i64;
    for _ in 0..3000 {
        t += rng.random_range(0..20);
        e.push(
            rng.random_range(0..W as u16),
            rng.random_range(0..H as u16),
            t,
            rng.random_range(0..2),
        );
    }
    let p = dir.join("snow.h5");
    let mut w = DsecWriter::create(&p, DsecWriteOptions::default()).unwrap();
    w.write(&e, None).unwrap();
    w.finish().unwrap();
    (p, e)
}

fn snowkey() -> Command {
    Command::cargo_bin("snowkey").unwrap()
}

fn grey16(p: &Path) -> Vec<u16> {
    images::read_grey_u16(p).unwrap().2
}

#[test]
fn outputs_equal_the_spec_formulas() {
    let dir = tempfile::tempdir().unwrap();
    let (ip, dp, img, d) = random_inputs(dir.path());
    let (sp, snow) = snow_file(dir.path());
    let out = dir.path().join("out");
    snowkey()
        .args(["frame", "--image"])
        .arg(&ip)
        .arg("--depth")
        .arg(&dp)
        .args([
            "--A",
            "0.85",
            "--beta",
            "1.3",
            "--exposure",
            "10000:40000",
            "--alpha",
            "0.8",
        ])
        .args([
            "--blend",
            "additive",
            "--a-amb",
            "0.7",
            "--light-sigma",
            "3",
        ])
        .arg("--snow")
        .arg(&sp)
        .arg("--out")
        .arg(&out)
        .assert()
        .success();
    // haze.png: the formula per pixel, 8-bit.
    let haze = images::read_rgb(&out.join("haze.png")).unwrap();
    for c in 0..3 {
        for i in 0..W * H {
            let t = (-1.3 * d[i] as f64).exp();
            let want = img.planes[c][i] * t + 0.85 * (1.0 - t);
            assert_eq!(images::to_u8(haze.planes[c][i]), images::to_u8(want));
        }
    }
    assert_eq!(images::read_exr_z(&out.join("depth.exr")).unwrap().data, d);
    // luminance.png and brightness.png from the spec alone (§1, §5, §7): the hazy image per
    // channel, L = 0.299 R + 0.587 G + 0.114 B, b = min(1, a_amb A + a_loc G(L)) with G a
    // direct Gaussian sum (sigma 3, radius 12, reflected borders), 16-bit.
    let hz: Vec<[f64; 3]> = (0..W * H)
        .map(|i| {
            let t = (-1.3 * d[i] as f64).exp();
            [0, 1, 2].map(|c| img.planes[c][i] * t + 0.85 * (1.0 - t))
        })
        .collect();
    let lum: Vec<f64> = hz.iter().map(|p| luminance(p[0], p[1], p[2])).collect();
    let want: Vec<u16> = lum.iter().map(|&v| u16_of(v)).collect();
    let got = grey16(&out.join("luminance.png"));
    assert!(max_diff(&got, &want) <= 1, "luminance.png");
    let g = direct_gaussian(&lum, W, H, 3.0);
    let b: Vec<f64> = g.iter().map(|&v| (0.7 * 0.85 + 0.6 * v).min(1.0)).collect();
    let want: Vec<u16> = b.iter().map(|&v| u16_of(v)).collect();
    let got = grey16(&out.join("brightness.png"));
    assert!(max_diff(&got, &want) <= 1, "brightness.png");
    // The local term matters here: a plain ambient brightness would fail.
    assert!(got
        .iter()
        .any(|&v| v.abs_diff(u16_of(0.7 * 0.85 + 0.6 * 0.5)) > 1000));
    // matte.png: the compositor's coverage, encoded exactly.
    let cov = covered_us(
        &snow,
        SensorSize::new(W as u16, H as u16),
        Micros(10000),
        Micros(40000),
        PresenceParams::default(),
    );
    let enc: Vec<u16> = cov
        .iter()
        .map(|&c| ((2 * c as u64 * 65535 + 30000) / 60000) as u16)
        .collect();
    assert_eq!(grey16(&out.join("matte.png")), enc);
    assert!(cov.iter().any(|&c| c > 0) && cov.contains(&0));
    let (_, _, mask) = images::read_grey_u16(&out.join("mask.png")).unwrap();
    for (m, c) in mask.iter().zip(&cov) {
        assert_eq!(*m, if *c > 0 { 65535 } else { 0 });
    }
    let snowy = images::read_rgb(&out.join("snowy.png")).unwrap();
    let mut off_by_one = 0;
    for c in 0..3 {
        for i in 0..W * H {
            let k = 0.8 * cov[i] as f64 / 30000.0;
            let want = images::to_u8((hz[i][c] + k * b[i]).min(1.0));
            let got = images::to_u8(snowy.planes[c][i]);
            assert!(got.abs_diff(want) <= 1, "snowy.png pixel {i} channel {c}");
            off_by_one += (got != want) as usize;
        }
    }
    // Only rounding ties of the independent sum may differ.
    assert!(off_by_one <= 3, "{off_by_one} snowy samples off by one");
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("frame.json")).unwrap()).unwrap();
    assert_eq!(meta["haze"]["A"], 0.85);
    assert_eq!(meta["haze"]["beta"], 1.3);
    assert_eq!(meta["snow"]["blend"], "additive");
    assert_eq!(meta["snow"]["a_amb"], 0.7);
    assert_eq!(meta["snow"]["a_loc"], 0.6);
    assert_eq!(meta["matte"]["exposure"]["t1"], 40000);
    assert_eq!(meta["depth"]["kind"]["kind"], "depth");
    assert_eq!(meta["outputs"].as_array().unwrap().len(), 8);
}

/// Run and expect failure whose stderr names `needle`; nothing may be written to `out`.
fn fails(args: &[&std::ffi::OsStr], out: &Path, needle: &str) -> String {
    let o = snowkey()
        .arg("frame")
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(!o.status.success(), "succeeded: {args:?}");
    assert!(err.contains(needle), "stderr lacks `{needle}`: {err}");
    // docs/cli.md: errors start with the file they concern.
    if [".exr", ".png", ".h5", ".yaml"]
        .iter()
        .any(|x| needle.ends_with(x))
    {
        let head = err.strip_prefix("error: ").unwrap_or("").split(": ").next();
        assert!(
            head.is_some_and(|h| h.ends_with(needle)),
            "stderr does not start with the file `{needle}`: {err}"
        );
    }
    let leftovers = std::fs::read_dir(out).map(|r| r.count()).unwrap_or(0);
    assert_eq!(leftovers, 0, "partial output in {}", out.display());
    err
}

#[test]
fn bad_input_names_the_file_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let (ip, _, _, _) = random_inputs(dir.path());
    let out = dir.path().join("out");
    let os = |s: &str| std::ffi::OsString::from(s);
    let base = |depth: &Path| {
        vec![
            os("--image"),
            ip.clone().into(),
            os("--depth"),
            depth.into(),
            os("--A"),
            os("0.8"),
            os("--beta"),
            os("1"),
        ]
    };
    let run = |v: Vec<std::ffi::OsString>, needle: &str| {
        let r: Vec<&std::ffi::OsStr> = v.iter().map(|s| s.as_os_str()).collect();
        fails(&r, &out, needle)
    };
    // NaN and negative depth.
    let nan = dir.path().join("nan.exr");
    let mut d = vec![0.5f32; W * H];
    d[W + 3] = f32::NAN;
    images::write_exr_z(&nan, W, H, &d).unwrap();
    let e = run(base(&nan), "nan.exr");
    assert!(e.contains("NaN") && e.contains("(3, 1)"), "{e}");
    let neg = dir.path().join("neg.exr");
    d[W + 3] = -2.0;
    images::write_exr_z(&neg, W, H, &d).unwrap();
    let mut v = base(&neg);
    v.extend([os("--depth-kind"), os("metric")]);
    assert!(run(v, "neg.exr").contains("negative"));
    // Depth map of the wrong size.
    let small = dir.path().join("small.exr");
    images::write_exr_z(&small, 8, 8, &[0.5; 64]).unwrap();
    assert!(run(base(&small), "small.exr").contains("8 x 8"));
    // Missing image; junk PNG.
    let good = dir.path().join("good.exr");
    images::write_exr_z(&good, W, H, &[0.5; W * H]).unwrap();
    let mut v = base(&good);
    v[1] = dir.path().join("missing.png").into();
    run(v, "missing.png");
    // Bad parameters and exposure.
    let mut v = base(&good);
    v[5] = os("1.5");
    run(v, "`A`");
    let sp = snow_file(dir.path()).0;
    let mut v = base(&good);
    v.extend([
        os("--snow"),
        sp.clone().into(),
        os("--exposure"),
        os("50:50"),
    ]);
    run(v, "T1 > T0");
    // Snow events outside the image.
    let mut v = base(&good);
    v[1] = {
        let p = dir.path().join("tiny.png");
        images::write_rgb8(&p, &Rgb::filled(8, 8, [0.5; 3])).unwrap();
        p.into()
    };
    v[3] = {
        let p = dir.path().join("tinyd.exr");
        images::write_exr_z(&p, 8, 8, &[0.5; 64]).unwrap();
        p.into()
    };
    v.extend([os("--snow"), sp.into(), os("--exposure"), os("0:100")]);
    run(v, "snow.h5");
}

#[test]
fn calibration_errors_name_the_yaml() {
    let dir = tempfile::tempdir().unwrap();
    let (ip, dp, _, _) = random_inputs(dir.path());
    let out = dir.path().join("out");
    let fixture = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(std::env::var("SNOWKEY_FIXTURES").unwrap_or_else(|_| "../shared/fixtures".into()))
        .join("dsec/zurich_synth_00_a/calibration/cam_to_cam.yaml");
    let text = std::fs::read_to_string(fixture).unwrap();
    let y = dir.path().join("cam_to_cam.yaml");
    std::fs::write(&y, text.replace("  T_10:", "  T_99:")).unwrap();
    let args = |y: &Path| -> Vec<std::ffi::OsString> {
        vec![
            "--image".into(),
            ip.clone().into(),
            "--depth".into(),
            dp.clone().into(),
            "--A".into(),
            "0.8".into(),
            "--beta".into(),
            "1".into(),
            "--calib".into(),
            y.into(),
        ]
    };
    let v = args(&y);
    let r: Vec<&std::ffi::OsStr> = v.iter().map(|s| s.as_os_str()).collect();
    let e = fails(&r, &out, "cam_to_cam.yaml");
    assert!(e.contains("extrinsics.T_10"), "{e}");
    // A valid calibration but a 64 x 48 image: neither camRect0 nor camRect1 sized.
    let ok = dir.path().join("ok.yaml");
    std::fs::write(&ok, &text).unwrap();
    let v = args(&ok);
    let r: Vec<&std::ffi::OsStr> = v.iter().map(|s| s.as_os_str()).collect();
    let e = fails(&r, &out, "j.png");
    assert!(e.contains("1440 x 1080"), "{e}");
}

/// `--lighting night` takes the night defaults `a_amb = 0.9, a_loc = 1.2` (docs/frame.md)
/// into b = min(1, a_amb A + a_loc G(L)) (G: sigma 15, radius 60, reflected borders), and
/// `--mask-threshold` sets the mask to `coverage > threshold`; both recorded in frame.json.
#[test]
fn night_lighting_and_mask_threshold() {
    let dir = tempfile::tempdir().unwrap();
    let (ip, dp, img, d) = random_inputs(dir.path());
    let (sp, snow) = snow_file(dir.path());
    let out = dir.path().join("out");
    snowkey()
        .args(["frame", "--image"])
        .arg(&ip)
        .arg("--depth")
        .arg(&dp)
        .args(["--A", "0.2", "--beta", "0.9", "--exposure", "10000:40000"])
        .args(["--lighting", "night", "--mask-threshold", "0.3", "--snow"])
        .arg(&sp)
        .arg("--out")
        .arg(&out)
        .assert()
        .success();
    let lum: Vec<f64> = (0..W * H)
        .map(|i| {
            let t = (-0.9 * d[i] as f64).exp();
            let c = |k: usize| img.planes[k][i] * t + 0.2 * (1.0 - t);
            luminance(c(0), c(1), c(2))
        })
        .collect();
    let g = direct_gaussian(&lum, W, H, 15.0);
    let want: Vec<u16> = g
        .iter()
        .map(|&v| u16_of((0.9 * 0.2 + 1.2 * v).min(1.0)))
        .collect();
    let got = grey16(&out.join("brightness.png"));
    assert!(max_diff(&got, &want) <= 1, "night brightness.png");
    let cov = covered_us(
        &snow,
        SensorSize::new(W as u16, H as u16),
        Micros(10000),
        Micros(40000),
        PresenceParams::default(),
    );
    let mask = grey16(&out.join("mask.png"));
    let above = cov.iter().filter(|&&c| c as f64 / 30000.0 > 0.3).count();
    assert!(above > 0 && above < cov.iter().filter(|&&c| c > 0).count());
    for (m, c) in mask.iter().zip(&cov) {
        assert_eq!(*m > 0, *c as f64 / 30000.0 > 0.3);
    }
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("frame.json")).unwrap()).unwrap();
    assert_eq!(meta["snow"]["a_loc"], 1.2, "{}", meta["snow"]);
    let text = meta.to_string();
    assert!(text.contains("night") && text.contains("0.3"), "{text}");
}
