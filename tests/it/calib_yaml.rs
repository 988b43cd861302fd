//! cam_to_cam.yaml parsing: the fixture, flow and block styles, and bad files.

use snowkey::calib::{depth_from_disparity, CalibError, CamToCam};
use std::path::{Path, PathBuf};

fn fixture() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join(std::env::var("SNOWKEY_FIXTURES").unwrap_or_else(|_| "../shared/fixtures".into()))
        .join("dsec/zurich_synth_00_a/calibration/cam_to_cam.yaml")
}

#[test]
fn reads_the_fixture() {
    let c = CamToCam::from_file(&fixture()).unwrap();
    assert_eq!(c.cam_rect0.resolution, (640, 480));
    assert_eq!(c.cam_rect1.resolution, (1440, 1080));
    assert_eq!(c.cam_rect0.fx, 569.76);
    assert_eq!(c.cam0.distortion_model.as_deref(), Some("radtan"));
    assert_eq!(c.cam0.distortion_coeffs.len(), 4);
    assert_eq!(c.t_10[(0, 3)], -0.0457);
    assert_eq!(c.r_rect1[(2, 0)], -0.005999964);
    let q = c.q_frames.expect("cams_12");
    // Z = f b / d with f = 1164.62 and b = 1 / 1.666944491.
    let z = depth_from_disparity(&q, 10.0).unwrap();
    assert!((z - 1164.62 / 1.666944491 / 10.0).abs() < 1e-9);
    assert!(depth_from_disparity(&q, 0.0).is_none());
}

fn text() -> String {
    std::fs::read_to_string(fixture()).unwrap()
}

#[test]
fn flow_and_block_styles_agree() {
    // Rewrite R_rect0 in flow style and camRect0's camera_matrix in block style.
    let t = text();
    let flow = t.replace(
        "  R_rect0:\n    - [0.9999375007, -0.002043981574, -0.0109916682]\n    - [0.001999877668, 0.999989912, -0.004021980699]\n    - [0.01099977817, 0.003999747336, 0.9999315011]\n",
        "  R_rect0: [[0.9999375007, -0.002043981574, -0.0109916682], [0.001999877668, 0.999989912, -0.004021980699], [0.01099977817, 0.003999747336, 0.9999315011]]\n",
    ).replace(
        "    camera_matrix: [569.76, 569.76, 335.1, 221.24]\n",
        "    camera_matrix:\n      - 569.76\n      - 569.76\n      - 335.1\n      - 221.24\n",
    );
    assert_ne!(flow, t);
    let a = CamToCam::from_yaml_str(&t, Path::new("a.yaml")).unwrap();
    let b = CamToCam::from_yaml_str(&flow, Path::new("a.yaml")).unwrap();
    assert_eq!(a, b);
}

fn err(t: &str) -> String {
    let e = CamToCam::from_yaml_str(t, Path::new("calib/cam_to_cam.yaml")).unwrap_err();
    let s = e.to_string();
    assert!(s.starts_with("calib/cam_to_cam.yaml: "), "{s}");
    s
}

#[test]
fn missing_keys_are_named() {
    let t = text();
    let no_rect1 = t.replace("  R_rect1:", "  R_rectX:");
    assert!(err(&no_rect1).contains("`extrinsics.R_rect1`"));
    let no_res = t.replacen("    resolution: [640, 480]\n  cam1", "  cam1", 1);
    assert!(err(&no_res).contains("`intrinsics.cam0.resolution`"));
    let e = CamToCam::from_file(Path::new("/nonexistent/cam_to_cam.yaml")).unwrap_err();
    assert!(matches!(e, CalibError::Io { .. }));
    assert!(e.to_string().contains("/nonexistent/cam_to_cam.yaml"));
}

#[test]
fn singular_and_malformed_matrices_are_rejected() {
    let t = text();
    let singular = t.replace(
        "    - [0.001999877668, 0.999989912, -0.004021980699]\n",
        "    - [0.9999375007, -0.002043981574, -0.0109916682]\n",
    );
    let s = err(&singular);
    assert!(s.contains("`extrinsics.R_rect0` is not invertible"), "{s}");
    let zero_f = t.replace(
        "[569.76, 569.76, 335.1, 221.24]",
        "[0, 569.76, 335.1, 221.24]",
    );
    assert!(err(&zero_f).contains("intrinsics.camRect0.camera_matrix"));
    let short = t.replace("    - [0, 0, 0, 1]\n", "");
    assert!(err(&short).contains("expected a 4 x 4 matrix"));
    let word = t.replace("-0.0457", "abc");
    assert!(err(&word).contains("`extrinsics.T_10`"));
    assert!(err("intrinsics: [unclosed").contains("not valid YAML"));
}
