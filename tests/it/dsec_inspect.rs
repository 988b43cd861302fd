//! `snowkey inspect` on the shared DSEC fixture (every figure of its expected JSON) and on
//! files written by snowkey.

use crate::dsec_common::{expected, fixture_seq, inspect_json};
use assert_cmd::Command;
use snowkey::io::dsec::{DsecWriteOptions, DsecWriter};
use snowkey::io::evsnow_h5::write_evsnow_h5;
use snowkey::Events;

fn assert_matches_expected(got: &serde_json::Value) {
    let exp = expected();
    let exp = exp.as_object().unwrap();
    assert!(exp.len() >= 8);
    for (k, v) in exp {
        assert_eq!(&got[k.as_str()], v, "figure `{k}`");
    }
}

#[test]
fn inspect_fixture_folder_matches_every_expected_figure() {
    let got = inspect_json(&fixture_seq());
    assert_matches_expected(&got);
    assert_eq!(got["width"], 640);
    assert_eq!(got["height"], 480);
    assert_eq!(got["format"], "dsec-sequence");
    let seq = &got["sequence"];
    assert_eq!(seq["frames"], 5);
    assert_eq!(
        seq["exposures"][0],
        serde_json::json!([52248007234i64, 52248015234i64])
    );
    assert_eq!(seq["exposure_us_min"], 8000);
    assert_eq!(seq["disparity_maps"], 3);
    assert_eq!(got["duration_us"], 270_000);
    assert_eq!(
        got["on"].as_u64().unwrap() + got["off"].as_u64().unwrap(),
        400_000
    );
}

#[test]
fn inspect_fixture_events_file_matches_every_expected_figure() {
    let got = inspect_json(&fixture_seq().join("events/left/events.h5"));
    assert_matches_expected(&got);
    assert_eq!(got["format"], "dsec");
    assert_eq!(
        got["dtypes"],
        serde_json::json!(["uint16", "uint16", "uint32", "uint8"])
    );
}

#[test]
fn inspect_text_report_names_the_figures() {
    let out = Command::cargo_bin("snowkey")
        .unwrap()
        .arg("inspect")
        .arg(fixture_seq())
        .output()
        .unwrap();
    assert!(out.status.success());
    let s = String::from_utf8(out.stdout).unwrap();
    for want in [
        "400000",
        "52248001234",
        "52248271234",
        "640 x 480",
        "ON 200497",
        "frames      5",
    ] {
        assert!(s.contains(want), "missing `{want}` in\n{s}");
    }
}

#[test]
fn inspect_reports_data_larger_than_dsec_and_evsnow_files() {
    let dir = tempfile::tempdir().unwrap();
    let ev = Events::from_arrays(
        vec![0, 1000, 5],
        vec![0, 2, 700],
        vec![10, 20, 3_000_030],
        vec![1, 1, 0],
    )
    .unwrap();
    let p = dir.path().join("big.h5");
    let mut w = DsecWriter::create(&p, DsecWriteOptions::default()).unwrap();
    w.write(&ev, None).unwrap();
    w.finish().unwrap();
    let got = inspect_json(&p);
    assert_eq!(
        (got["width"].as_u64(), got["height"].as_u64()),
        (Some(1001), Some(701))
    );
    assert_eq!(got["size_source"], "data");
    assert_eq!(got["t_offset"], 10);
    assert_eq!(got["duration_us"], 3_000_020);
    assert!((got["rate_hz"].as_f64().unwrap() - 3.0 / 3.00002).abs() < 1e-9);
    let q = dir.path().join("events_000000.h5");
    write_evsnow_h5(&q, &ev, Some(&[0, 1, 1])).unwrap();
    let got = inspect_json(&q);
    assert_eq!(got["format"], "evsnow");
    assert_eq!(got["events"], 3);
    assert_eq!(got["t_last"], 3_000_030);
    assert_eq!(got["on"], 2);
}
