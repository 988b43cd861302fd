//! `snowkey eval` end to end: scores, JSON, CSV, and the errors for bad prediction folders.

use crate::stats_fixture;
use assert_cmd::Command;
use std::path::Path;

fn copy_gt_as_predictions(ds: &Path, pred: &Path) {
    for split in ["train", "test"] {
        for seq in std::fs::read_dir(ds.join(split)).unwrap() {
            let seq = seq.unwrap().path();
            let out = pred.join(split).join(seq.file_name().unwrap());
            std::fs::create_dir_all(&out).unwrap();
            for f in std::fs::read_dir(seq.join("gt_images")).unwrap() {
                let f = f.unwrap().path();
                std::fs::copy(&f, out.join(f.file_name().unwrap())).unwrap();
            }
        }
    }
}

fn eval(pred: &Path, ds: &Path, extra: &[&str]) -> assert_cmd::assert::Assert {
    Command::cargo_bin("snowkey")
        .unwrap()
        .arg("eval")
        .arg("--pred")
        .arg(pred)
        .arg("--dataset")
        .arg(ds)
        .args(extra)
        .assert()
}

#[test]
fn perfect_predictions_have_infinite_psnr_left_out_of_means() {
    let ds = tempfile::tempdir().unwrap();
    let pred = tempfile::tempdir().unwrap();
    stats_fixture::build_evsnow(ds.path(), 1);
    copy_gt_as_predictions(ds.path(), pred.path());
    // One imperfect prediction: the snowy image.
    std::fs::copy(
        ds.path().join("train/seq_a/masked_images/000000.png"),
        pred.path().join("train/seq_a/000000.png"),
    )
    .unwrap();
    let csv = pred.path().join("scores.csv");
    let out = eval(
        pred.path(),
        ds.path(),
        &["--json", "--csv", csv.to_str().unwrap()],
    )
    .success()
    .get_output()
    .stdout
    .clone();
    let v: serde_json::Value = serde_json::from_slice(&out).unwrap();
    let samples = v["samples"].as_array().unwrap();
    assert_eq!(samples.len(), 3);
    let finite: Vec<f64> = samples.iter().filter_map(|s| s["psnr"].as_f64()).collect();
    assert_eq!(finite.len(), 1);
    assert_eq!(v["psnr"].as_f64().unwrap(), finite[0]);
    assert_eq!(v["psnr_infinite"], 2);
    let ssim: f64 = samples
        .iter()
        .map(|s| s["ssim"].as_f64().unwrap())
        .sum::<f64>()
        / 3.0;
    assert!((v["ssim"].as_f64().unwrap() - ssim).abs() < 1e-12);
    assert!(samples.iter().all(|s| s["name"].is_string()));
    let text = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(text.lines().count(), 4);
    // Split selection and the common conventions.
    let out = eval(
        pred.path(),
        ds.path(),
        &["--json", "--split", "test", "--conventions", "common"],
    )
    .success()
    .get_output()
    .stdout
    .clone();
    let v: serde_json::Value = serde_json::from_slice(&out).unwrap();
    assert_eq!(v["samples"].as_array().unwrap().len(), 1);
    assert_eq!(v["conventions"], "common");
    assert_eq!(v["ssim"].as_f64().unwrap(), 1.0);
    // Plain summary.
    let out = eval(pred.path(), ds.path(), &[])
        .success()
        .get_output()
        .stdout
        .clone();
    let text = String::from_utf8(out).unwrap();
    assert!(
        text.contains("train") && text.contains("infinite PSNR"),
        "{text}"
    );
}

#[test]
fn bad_prediction_folders_list_every_problem() {
    let ds = tempfile::tempdir().unwrap();
    let pred = tempfile::tempdir().unwrap();
    stats_fixture::build_evsnow(ds.path(), 2);
    copy_gt_as_predictions(ds.path(), pred.path());
    std::fs::remove_file(pred.path().join("train/seq_a/000001.png")).unwrap();
    std::fs::remove_file(pred.path().join("test/seq_c/000000.png")).unwrap();
    image::RgbImage::new(10, 10)
        .save(pred.path().join("train/seq_b/000000.png"))
        .unwrap();
    image::RgbImage::new(10, 10)
        .save(pred.path().join("train/seq_b/000099.png"))
        .unwrap();
    let err = eval(pred.path(), ds.path(), &[])
        .failure()
        .get_output()
        .stderr
        .clone();
    let err = String::from_utf8(err).unwrap();
    for want in [
        "seq_a/000001.png: missing",
        "seq_c/000000.png: missing",
        "seq_b/000000.png: is 10 x 10",
        "seq_b/000099.png: extra file",
    ] {
        assert!(err.contains(want), "`{want}` not in {err}");
    }
}

#[test]
fn a_dataset_in_neither_layout_is_a_clear_error() {
    let ds = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(ds.path().join("train/whatever/frames")).unwrap();
    let err = eval(ds.path(), ds.path(), &[])
        .failure()
        .get_output()
        .stderr
        .clone();
    let err = String::from_utf8(err).unwrap();
    assert!(
        err.contains("not a dataset in the EVSnow or the DSEC-like layout")
            && err.contains("whatever"),
        "{err}"
    );
}
