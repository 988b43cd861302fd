//! The synthetic rig's calibration: the DSEC issue #25 homography built from the written
//! `cam_to_cam.yaml` (parsed by the project's `calib` module) maps a point at infinity
//! rendered in the event view onto the same point rendered in the frame view.

use snowkey::calib::{event_view_homography, CamToCam};
use snowkey::simulate::scene::geometry::V3;
use snowkey::simulate::scene::render::{SkyMarker, View};
use snowkey::simulate::scene::shade::luminance;
use snowkey::simulate::scene::{SceneConfig, SceneSetup};
use std::path::Path;

fn setup() -> SceneSetup {
    let cfg = SceneConfig {
        frames: 2,
        fps: 50.0,
        exposure_us: 5000,
        seed: 9,
        ..SceneConfig::default()
    };
    SceneSetup::new(&cfg).unwrap()
}

/// Luminance of `view` at `s` with the marker minus without it: the marker alone.
fn marker_image(setup: &mut SceneSetup, view: &View, s: f32, marker: SkyMarker) -> Vec<f32> {
    let render = |setup: &SceneSetup| {
        let mut rgb = vec![[0f32; 3]; view.width * view.height];
        setup.model.accumulate_rgb(view, s, 1.0, &mut rgb);
        rgb.iter().map(|&c| luminance(c)).collect::<Vec<f32>>()
    };
    setup.model.sky_marker = None;
    let base = render(setup);
    setup.model.sky_marker = Some(marker);
    let with = render(setup);
    setup.model.sky_marker = None;
    with.iter().zip(&base).map(|(a, b)| a - b).collect()
}

fn centroid(img: &[f32], w: usize) -> (f64, f64, f64) {
    let (mut sx, mut sy, mut s) = (0.0, 0.0, 0.0);
    for (i, &v) in img.iter().enumerate() {
        if v > 1e-4 {
            let v = v as f64;
            sx += v * (i % w) as f64;
            sy += v * (i / w) as f64;
            s += v;
        }
    }
    (sx / s, sy / s, s)
}

fn bilinear(map: &[[f32; 2]], w: usize, x: f64, y: f64) -> (f64, f64) {
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (fx, fy) = (x - x0 as f64, y - y0 as f64);
    let at = |xx: usize, yy: usize, k: usize| map[yy * w + xx][k] as f64;
    let lerp = |k| {
        let a = at(x0, y0, k) * (1.0 - fx) + at(x0 + 1, y0, k) * fx;
        let b = at(x0, y0 + 1, k) * (1.0 - fx) + at(x0 + 1, y0 + 1, k) * fx;
        a * (1.0 - fy) + b * fy
    };
    (lerp(0), lerp(1))
}

#[test]
fn homography_from_the_yaml_maps_points_at_infinity_between_the_views() {
    let mut setup = setup();
    let cal = setup.calibration.clone();
    let cam = CamToCam::from_yaml_str(&cal.to_yaml(), Path::new("cam_to_cam.yaml")).unwrap();
    let p = event_view_homography(&cam).unwrap();
    let rect0 = View::event_rect(&cal);
    let raw = View::event_raw(&cal);
    let frame = View::frame_rect1(&cal);
    let map = cal.rectify_map();
    let s = 0.02;
    let rot = setup.model.trajectory.pose(s).world_from_rect0();
    for ray in [
        V3::new(0.0, -0.38, 1.0),
        V3::new(-0.12, -0.40, 1.0),
        V3::new(0.06, -0.33, 1.0),
    ] {
        let marker = SkyMarker {
            dir: rot.apply(ray).normalized(),
            sigma_rad: 0.004,
            gain: 1.0,
        };
        let (ex, ey, es) = centroid(&marker_image(&mut setup, &rect0, s, marker), 640);
        let (fx, fy, fs) = centroid(&marker_image(&mut setup, &frame, s, marker), 1440);
        let (rx, ry, rs) = centroid(&marker_image(&mut setup, &raw, s, marker), 640);
        assert!(
            es > 1.0 && fs > 1.0 && rs > 1.0,
            "marker {ray:?} not visible (occluded?) {es} {fs} {rs}"
        );
        // the event view sees the marker where the pinhole model says
        let (u, v) = (564.0 * ray.x as f64 + 320.5, 564.0 * ray.y as f64 + 238.7);
        assert!(
            (ex - u).abs() < 0.05 && (ey - v).abs() < 0.05,
            "{ex},{ey} vs {u},{v}"
        );
        let q = p * nalgebra::Vector3::new(ex, ey, 1.0);
        let (px, py) = (q.x / q.z, q.y / q.z);
        let err = ((px - fx).powi(2) + (py - fy).powi(2)).sqrt();
        assert!(
            err < 0.5,
            "camRect0 {ex:.2},{ey:.2} -> {px:.2},{py:.2}; frame {fx:.2},{fy:.2}"
        );
        // raw view -> rectify map -> camRect0 -> homography: same place too
        let (mx, my) = bilinear(&map, 640, rx, ry);
        assert!(
            (mx - ex).abs() < 0.1 && (my - ey).abs() < 0.1,
            "raw {rx},{ry} -> {mx},{my} vs {ex},{ey}"
        );
        let q = p * nalgebra::Vector3::new(mx, my, 1.0);
        let err = ((q.x / q.z - fx).powi(2) + (q.y / q.z - fy).powi(2)).sqrt();
        assert!(err < 0.5, "raw path error {err}");
    }
}

#[test]
fn the_sky_of_the_warped_frame_matches_the_event_view() {
    let setup = setup();
    let cal = &setup.calibration;
    let cam = CamToCam::from_yaml_str(&cal.to_yaml(), Path::new("cam_to_cam.yaml")).unwrap();
    let p = event_view_homography(&cam).unwrap();
    let (rect0, frame) = (View::event_rect(cal), View::frame_rect1(cal));
    let s = 0.01;
    let mut a = vec![[0f32; 3]; 640 * 480];
    let mut b = vec![[0f32; 3]; 1440 * 1080];
    setup.model.accumulate_rgb(&rect0, s, 1.0, &mut a);
    setup.model.accumulate_rgb(&frame, s, 1.0, &mut b);
    let mut depth = vec![0f32; 640 * 480];
    setup.model.render_depth(&rect0, s, &mut depth);
    let (mut n, mut err, mut spread) = (0usize, 0.0f64, 0.0f64);
    for y in 0..480 {
        for x in 0..640 {
            if depth[y * 640 + x].is_finite() {
                continue;
            }
            let q = p * nalgebra::Vector3::new(x as f64, y as f64, 1.0);
            let (u, v) = ((q.x / q.z).round() as usize, (q.y / q.z).round() as usize);
            let la = luminance(a[y * 640 + x]) as f64;
            let lb = luminance(b[v * 1440 + u]) as f64;
            err += (la - lb).abs();
            spread += (la - luminance(a[(y / 2) * 640 + (x + 37) % 640]) as f64).abs();
            n += 1;
        }
    }
    assert!(n > 10_000, "only {n} sky pixels");
    // nearest-neighbour sampling of a smooth sky: tiny differences, far below the spread
    assert!(err / (n as f64) < 0.01, "mean |diff| {}", err / n as f64);
    assert!(err < 0.2 * spread, "{err} vs {spread}");
}
