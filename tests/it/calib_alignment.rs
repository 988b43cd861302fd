//! Alignment (issue #5): a scene at infinity rendered in the rectified frame camera
//! (camRect1, 1440 x 1080) and warped with the DSEC issue-#25 homography lands within
//! 0.5 px of the same scene rendered directly in the event view (camRect0, 640 x 480).
//! Both renders use only the 3-D geometry of the fixture's calibration, not the homography.

use nalgebra::{Matrix3, Vector3};
use snowkey::calib::{self, CamToCam};
use snowkey::io::images::Rgb;
use std::path::PathBuf;

fn fixture() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join(std::env::var("SNOWKEY_FIXTURES").unwrap_or_else(|_| "../shared/fixtures".into()))
        .join("dsec/zurich_synth_00_a/calibration/cam_to_cam.yaml")
}

/// Blob directions (unit vectors in the cam1 frame), spread over the event view.
fn blobs() -> Vec<Vector3<f64>> {
    let mut v = Vec::new();
    for i in 0..5 {
        for j in 0..4 {
            let ax = -0.38 + 0.19 * i as f64 + 0.01 * j as f64;
            let ay = -0.27 + 0.18 * j as f64 - 0.007 * i as f64;
            v.push(Vector3::new(ax.tan(), ay.tan(), 1.0).normalize());
        }
    }
    v
}

/// Render Gaussian blobs (angular sigma `sigma` rad) through `ray(u, v) -> cam1 direction`.
fn render(w: usize, h: usize, sigma: f64, ray: impl Fn(f64, f64) -> Vector3<f64>) -> Rgb {
    let dirs = blobs();
    let mut img = Rgb::filled(w, h, [0.0; 3]);
    for y in 0..h {
        for x in 0..w {
            let d = ray(x as f64, y as f64).normalize();
            let mut s = 0.0;
            for b in &dirs {
                let a2 = (d - b).norm_squared();
                if a2 < (8.0 * sigma).powi(2) {
                    s += (-a2 / (2.0 * sigma * sigma)).exp();
                }
            }
            for c in 0..3 {
                img.planes[c][y * w + x] = s;
            }
        }
    }
    img
}

/// Intensity-weighted centroid in a window around the brightest pixel near `(x, y)`.
fn centroid(img: &Rgb, x: f64, y: f64, r: isize) -> (f64, f64) {
    let p = &img.planes[1];
    let (mut sx, mut sy, mut sw) = (0.0, 0.0, 0.0);
    for dy in -r..=r {
        for dx in -r..=r {
            let (u, v) = (x.round() as isize + dx, y.round() as isize + dy);
            if u < 0 || v < 0 || u >= img.width as isize || v >= img.height as isize {
                continue;
            }
            let val = p[v as usize * img.width + u as usize];
            sx += val * u as f64;
            sy += val * v as f64;
            sw += val;
        }
    }
    (sx / sw, sy / sw)
}

fn project(k: &Matrix3<f64>, d: Vector3<f64>) -> (f64, f64) {
    let p = k * d;
    (p.x / p.z, p.y / p.z)
}

#[test]
fn frame_warped_to_event_view_aligns_below_half_a_pixel() {
    let cam = CamToCam::from_file(&fixture()).unwrap();
    let k0 = cam.cam_rect0.k();
    let k1 = cam.cam_rect1.k();
    let (k0i, k1i) = (k0.try_inverse().unwrap(), k1.try_inverse().unwrap());
    let r10 = cam.r_10();
    let (rr0, rr1) = (cam.r_rect0, cam.r_rect1);
    let sigma = 2.0 / cam.cam_rect0.fx; // about 2 px in the event view
                                        // camRect1 pixel -> camRect1 ray -> cam1 ray.
    let frame = render(1440, 1080, sigma, |u, v| {
        rr1.transpose() * (k1i * Vector3::new(u, v, 1.0))
    });
    // camRect0 pixel -> camRect0 ray -> cam0 ray -> cam1 ray.
    let direct = render(640, 480, sigma, |u, v| {
        r10 * (rr0.transpose() * (k0i * Vector3::new(u, v, 1.0)))
    });
    let h = calib::event_view_homography(&cam).unwrap();
    let warped = calib::warp_to_event_view(&frame, &h, (640, 480));
    let mut worst: f64 = 0.0;
    for b in blobs() {
        // Where the blob is in the event view: camRect0 ray = R_rect0 R_10^T b.
        let (x, y) = project(&k0, rr0 * (r10.transpose() * b));
        assert!(
            x > 10.0 && y > 10.0 && x < 630.0 && y < 470.0,
            "blob at ({x}, {y})"
        );
        let a = centroid(&direct, x, y, 7);
        let w = centroid(&warped, x, y, 7);
        let err = ((a.0 - w.0).powi(2) + (a.1 - w.1).powi(2)).sqrt();
        worst = worst.max(err);
        // The direct render's centroid itself matches the projection.
        assert!(
            (a.0 - x).abs() < 0.1 && (a.1 - y).abs() < 0.1,
            "{a:?} vs ({x}, {y})"
        );
    }
    assert!(worst < 0.5, "worst misalignment {worst} px");
    eprintln!("worst misalignment after the warp: {worst:.4} px");
}

#[test]
fn inverse_mapping_round_trips_points_and_events() {
    let cam = CamToCam::from_file(&fixture()).unwrap();
    let h = calib::event_view_homography(&cam).unwrap();
    let hi = calib::frame_view_homography(&cam).unwrap();
    for (x, y) in [(0.0, 0.0), (320.0, 240.0), (639.0, 479.0)] {
        let (u, v) = calib::map_point(&h, x, y).unwrap();
        let (xb, yb) = calib::map_point(&hi, u, v).unwrap();
        assert!((xb - x).abs() < 1e-9 && (yb - y).abs() < 1e-9);
        assert!(u > 0.0 && v > 0.0 && u < 1440.0, "({u}, {v})");
    }
    let mut ev = snowkey::Events::new();
    ev.push(320, 240, 5, 1);
    ev.push(0, 0, 6, 0);
    let (out, dropped) = calib::events_to_frame_view(&ev, &h, (1440, 1080));
    assert_eq!(dropped, 0);
    let (u, v) = calib::map_point(&h, 320.0, 240.0).unwrap();
    assert_eq!(
        (out.x[0], out.y[0]),
        ((u + 0.5).floor() as u16, (v + 0.5).floor() as u16)
    );
    assert_eq!(out.t, vec![5, 6]);
    // Tiny frame view: both events fall outside and are dropped.
    let (out, dropped) = calib::events_to_frame_view(&ev, &h, (10, 10));
    assert_eq!((out.len(), dropped), (0, 2));
}

#[test]
fn warp_of_a_linear_ramp_is_exact() {
    // Bilinear sampling reproduces an affine intensity exactly inside the source.
    let (w, h) = (50, 40);
    let mut src = Rgb::filled(w, h, [0.0; 3]);
    for y in 0..h {
        for x in 0..w {
            src.planes[0][y * w + x] = 0.01 * x as f64 + 0.02 * y as f64;
        }
    }
    let hm = Matrix3::new(0.9, 0.05, 3.3, -0.04, 1.1, 2.7, 0.0, 0.0, 1.0);
    let (out, outside) = calib::warp_bilinear(&src, &hm, (30, 25));
    assert_eq!(outside, 0);
    for v in 0..25 {
        for u in 0..30 {
            let (x, y) = calib::map_point(&hm, u as f64, v as f64).unwrap();
            let want = 0.01 * x + 0.02 * y;
            assert!((out.planes[0][v * 30 + u] - want).abs() < 1e-12);
        }
    }
}

#[test]
fn warp_of_stored_samples_equals_warp_of_f64_planes_bit_for_bit() {
    // The pipeline warps a frame from its PNG samples as stored (read_rgb_samples); the
    // result must be read_rgb + warp_bilinear exactly, for 8- and 16-bit, RGB and grey.
    use snowkey::io::images::{self, Grey};
    let dir = tempfile::tempdir().unwrap();
    let (w, h) = (61, 47);
    let mut img = Rgb::filled(w, h, [0.0; 3]);
    for i in 0..w * h {
        let v = ((i * 2654435761usize) % 1000) as f64 / 999.0;
        img.planes[0][i] = v;
        img.planes[1][i] = 1.0 - v;
        img.planes[2][i] = (v * 7.0).fract();
    }
    let grey = Grey {
        width: w,
        height: h,
        data: img.planes[2].clone(),
    };
    let files = [
        (
            "rgb8.png",
            images::write_rgb8(&dir.path().join("rgb8.png"), &img),
        ),
        (
            "rgb16.png",
            images::write_rgb16(&dir.path().join("rgb16.png"), &img),
        ),
        (
            "grey8.png",
            images::write_grey8(&dir.path().join("grey8.png"), &grey),
        ),
        (
            "grey16.png",
            images::write_grey16(&dir.path().join("grey16.png"), &grey),
        ),
    ];
    let hm = Matrix3::new(0.93, 0.04, -2.2, -0.03, 1.07, 1.6, 1e-4, -2e-4, 1.0);
    for (name, written) in files {
        written.unwrap();
        let path = dir.path().join(name);
        let planes = images::read_rgb(&path).unwrap();
        let stored = images::read_rgb_samples(&path).unwrap();
        assert_eq!(stored.to_rgb(), planes, "{name}");
        let (a, oa) = calib::warp_bilinear(&planes, &hm, (70, 40));
        let (b, ob) = calib::warp_bilinear(&stored, &hm, (70, 40));
        assert!(oa > 0 && oa < 70 * 40, "{name}: {oa} outside");
        assert_eq!(oa, ob, "{name}");
        for c in 0..3 {
            let same = a.planes[c]
                .iter()
                .zip(&b.planes[c])
                .all(|(x, y)| x.to_bits() == y.to_bits());
            assert!(same, "{name}: channel {c} differs");
        }
        // Distinct channels for RGB, replicated grey.
        let rgb = name.starts_with("rgb");
        assert_eq!(a.planes[0] != a.planes[1], rgb, "{name}");
    }
}
