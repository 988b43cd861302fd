//! `snowkey desnow --method model-based` writes predictions that `eval` scores, and they
//! undo the fabricated flakes (which follow the baseline's own event model).

use crate::stats_fixture;
use assert_cmd::Command;
use std::path::Path;

fn snowkey() -> Command {
    Command::cargo_bin("snowkey").unwrap()
}

fn eval_json(pred: &Path, ds: &Path) -> serde_json::Value {
    let out = snowkey()
        .arg("eval")
        .arg("--pred")
        .arg(pred)
        .arg("--dataset")
        .arg(ds)
        .arg("--json")
        .assert()
        .success()
        .get_output()
        .stdout
        .clone();
    serde_json::from_slice(&out).unwrap()
}

fn snowy_as_predictions(ds: &Path, pred: &Path) {
    for s in snowkey::stats::scan(ds).unwrap().samples {
        let d = pred.join(&s.split).join(&s.sequence);
        std::fs::create_dir_all(&d).unwrap();
        std::fs::copy(&s.snowy, d.join(format!("{}.png", s.name))).unwrap();
    }
}

#[test]
fn baseline_beats_the_snowy_input_in_both_motion_modes() {
    let root = tempfile::tempdir().unwrap();
    let ds = root.path().join("ds");
    stats_fixture::build_evsnow(&ds, 2);
    let ds = ds.as_path();
    let snowy = root.path().join("snowy_pred");
    snowy_as_predictions(ds, &snowy);
    let before = eval_json(&snowy, ds);
    for motion in ["static", "streak"] {
        let out = root.path().join(format!("pred_{motion}"));
        snowkey()
            .args(["desnow", "--method", "model-based"])
            .arg(ds)
            .arg("--out")
            .arg(&out)
            .args(["--contrast", "0.2", "--motion", motion])
            .assert()
            .success();
        let after = eval_json(&out, ds);
        let (b, a) = (
            before["psnr"].as_f64().unwrap(),
            after["psnr"].as_f64().unwrap(),
        );
        assert!(a > b + 3.0, "{motion}: PSNR {b} -> {a}");
        assert!(
            after["ssim"].as_f64().unwrap() > before["ssim"].as_f64().unwrap(),
            "{motion}"
        );
    }
}

#[test]
fn desnow_refuses_a_non_empty_output_and_bad_parameters() {
    let ds = tempfile::tempdir().unwrap();
    stats_fixture::build_evsnow(ds.path(), 1);
    let outdir = tempfile::tempdir().unwrap();
    let out = outdir.path().join("pred");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("keep.txt"), "x").unwrap();
    let e = snowkey()
        .arg("desnow")
        .arg(ds.path())
        .arg("--out")
        .arg(&out)
        .assert()
        .failure()
        .get_output()
        .stderr
        .clone();
    assert!(String::from_utf8_lossy(&e).contains("--force"));
    assert!(out.join("keep.txt").is_file());
    let e = snowkey()
        .arg("desnow")
        .arg(ds.path())
        .arg("--out")
        .arg(&out)
        .args(["--force", "--contrast=-1"])
        .assert()
        .failure()
        .get_output()
        .stderr
        .clone();
    assert!(String::from_utf8_lossy(&e).contains("--contrast"));
    snowkey()
        .arg("desnow")
        .arg(ds.path())
        .arg("--out")
        .arg(&out)
        .arg("--force")
        .assert()
        .success();
    assert!(!out.join("keep.txt").exists());
    assert!(out.join("train/seq_a/000000.png").is_file());
}

/// `--split` restricts the run to one split; `--min-support` larger than any pixel's event
/// count detects no flake, so every prediction is the snowy input itself; `--window-us`
/// changes what the baseline sees (`--motion`: the test above).
#[test]
fn desnow_split_min_support_and_window_options() {
    let root = tempfile::tempdir().unwrap();
    let ds = root.path().join("ds");
    stats_fixture::build_evsnow(&ds, 1);
    let run = |name: &str, extra: &[&str]| {
        let out = root.path().join(name);
        snowkey()
            .arg("desnow")
            .arg(&ds)
            .arg("--out")
            .arg(&out)
            .args(extra)
            .assert()
            .success();
        out
    };
    let only_test = run("test_only", &["--split", "test"]);
    let top: Vec<String> = std::fs::read_dir(&only_test)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    assert_eq!(top, vec!["test".to_string()]);
    let samples = snowkey::stats::scan(&ds).unwrap().samples;
    let pixels = |p: &Path| image::open(p).unwrap().into_rgb8().into_raw();
    let pred = |out: &Path, s: &snowkey::stats::SampleFiles| {
        out.join(&s.split)
            .join(&s.sequence)
            .join(format!("{}.png", s.name))
    };
    let none = run("none", &["--min-support", "1000000000"]);
    let default = run("default", &[]);
    let wide = run("wide", &["--window-us", "200"]);
    let mut changed = (0, 0);
    for s in &samples {
        assert!(
            pixels(&pred(&none, s)) == pixels(&s.snowy),
            "{}: nothing detected must leave the snowy image",
            s.name
        );
        let d = pixels(&pred(&default, s));
        changed.0 += (d != pixels(&s.snowy)) as usize;
        changed.1 += (d != pixels(&pred(&wide, s))) as usize;
    }
    assert_eq!(changed.0, samples.len(), "the default run removes flakes");
    assert!(changed.1 > 0, "--window-us 200 changes nothing");
}
