//! Depth sources without a network: the cache, known depth and DSEC disparity.

use snowkey::calib::CamToCam;
use snowkey::depth::{
    CachedDepth, DepthError, DepthMap, DepthSource, DsecDisparityDepth, FillParams, KnownDepth,
};
use snowkey::io::images::{self, Rgb};
use snowkey::render::DepthKind;
use std::cell::Cell;
use std::path::Path;

/// A source that counts its calls.
struct Counting {
    calls: Cell<u32>,
}

impl DepthSource for Counting {
    fn depth(&self, image: &Rgb) -> Result<DepthMap, DepthError> {
        self.calls.set(self.calls.get() + 1);
        let data = image.planes[0].iter().map(|&v| v as f32 * 2.0).collect();
        Ok(DepthMap {
            width: image.width,
            height: image.height,
            data,
            kind: DepthKind::Inverse,
        })
    }
    fn cache_identity(&self) -> Option<String> {
        Some("counting-v1".into())
    }
    fn kind(&self) -> DepthKind {
        DepthKind::Inverse
    }
    fn describe(&self) -> String {
        "counting".into()
    }
}

#[test]
fn cache_never_recomputes_and_keys_on_content() {
    let dir = tempfile::tempdir().unwrap();
    let cached = CachedDepth::new(
        Counting {
            calls: Cell::new(0),
        },
        dir.path(),
    )
    .unwrap();
    let mut a = Rgb::filled(9, 7, [0.25, 0.5, 0.75]);
    a.planes[0][3] = 0.9;
    let first = cached.depth(&a).unwrap();
    let again = cached.depth(&a.clone()).unwrap();
    assert_eq!(first, again);
    assert_eq!(cached.inner().calls.get(), 1);
    assert_eq!(cached.stats(), (1, 1));
    let mut b = a.clone();
    b.planes[2][0] = 0.1; // a different image: a new entry
    cached.depth(&b).unwrap();
    assert_eq!(cached.inner().calls.get(), 2);
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2);
}

fn fixture() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(std::env::var("SNOWKEY_FIXTURES").unwrap_or_else(|_| "../shared/fixtures".into()))
        .join("dsec/zurich_synth_00_a")
}

#[test]
fn known_depth_reads_metric_exr_and_rejects_bad_values() {
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("seq");
    let p = KnownDepth::frame_path(&seq, 3);
    assert!(p.ends_with("depth/event/000003.exr"));
    std::fs::create_dir_all(p.parent().unwrap()).unwrap();
    let z = vec![5.0, 50.0, f32::INFINITY, 200.0];
    images::write_exr_z(&p, 2, 2, &z).unwrap();
    let k = KnownDepth::open(&seq, 3, 100.0).unwrap();
    let d = k.depth(&Rgb::filled(2, 2, [0.0; 3])).unwrap();
    assert_eq!(d.normalised().unwrap(), vec![0.05, 0.5, 1.0, 1.0]);
    let e = k
        .depth(&Rgb::filled(3, 2, [0.0; 3]))
        .unwrap_err()
        .to_string();
    assert!(e.contains("000003.exr") && e.contains("3 x 2"), "{e}");
    images::write_exr_z(&p, 2, 2, &[1.0, f32::NAN, 1.0, 1.0]).unwrap();
    let e = KnownDepth::open(&seq, 3, 100.0).unwrap_err().to_string();
    assert!(
        e.starts_with(&p.display().to_string()) && e.contains("NaN"),
        "{e}"
    );
}

#[test]
fn dsec_disparity_becomes_dense_metric_depth_in_the_event_view() {
    let cam = CamToCam::from_file(&fixture().join("calibration/cam_to_cam.yaml")).unwrap();
    let png = fixture().join("disparity/image/000000.png");
    let src = DsecDisparityDepth::from_png(&png, &cam, FillParams::default(), 100.0).unwrap();
    let m = src.map();
    assert_eq!((m.width, m.height), (640, 480));
    assert!(src.measured > 0);
    // Every finite value is a positive depth from Z = f b / d of a measured disparity.
    let (_, _, disp) = snowkey::io::dsec::read_disparity_png(&png).unwrap();
    let dmax = disp.iter().cloned().fold(0.0f32, f32::max) as f64;
    let dmin = disp
        .iter()
        .cloned()
        .filter(|&v| v > 0.0)
        .fold(f32::INFINITY, f32::min) as f64;
    // Between the depths of the largest and the smallest measured disparity.
    let (zmin, zmax) = (1164.62 / 1.666944491 / dmax, 1164.62 / 1.666944491 / dmin);
    for (i, &z) in m.data.iter().enumerate() {
        assert!(
            z.is_infinite() || (z as f64 >= zmin * 0.999 && z as f64 <= zmax * 1.001),
            "pixel {i}: {z} m outside [{zmin}, {zmax}]"
        );
    }
    // Most of the event view is measured or filled, not sky.
    let finite = m.data.iter().filter(|z| z.is_finite()).count();
    assert!(finite > m.data.len() / 2, "{finite} finite depths");
    // d = min(1, Z / z_far), sky 1 (spec §7).
    let d = m.normalised().unwrap();
    for (z, v) in m.data.iter().zip(&d) {
        let want = if z.is_finite() && *z > 0.0 {
            (*z as f64 / 100.0).min(1.0)
        } else {
            1.0
        };
        assert!((*v as f64 - want).abs() < 1e-6, "{z} m -> {v}, spec {want}");
    }
    // Without the event-camera Q, an event-sized map is an error naming the key.
    let dir = tempfile::tempdir().unwrap();
    let small = dir.path().join("ev.png");
    images::write_grey16_raw(&small, 640, 480, &vec![256u16; 640 * 480]).unwrap();
    let e = DsecDisparityDepth::from_png(&small, &cam, FillParams::default(), 100.0).unwrap_err();
    assert!(e.to_string().contains("disparity_to_depth.cams_03"), "{e}");
}
