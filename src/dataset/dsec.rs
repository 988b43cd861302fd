//! The DSEC-like output layout (spec/dataset.md): per sequence one `events/left/events.h5`
//! covering the whole sequence (DSEC datasets `events/{x,y,t,p,label}`, `ms_to_idx`,
//! `t_offset`, Blosc zstd), `images/left/{snowy,gt,mask,haze}/<name>.png`,
//! `images/timestamps.txt`, `images/left/exposure_timestamps.txt`, an identity
//! `events/left/rectify_map.h5` and a `calibration/cam_to_cam.yaml` whose raw and rectified
//! cameras agree (the events and images are already in camRect0).
//!
//! Samples are written per sample (atomically, as in the EVSnow layout), each with its own
//! window's events in `events/left/samples/<name>.h5`. The sequence files are assembled
//! from them by [`write_sequence`], a pure function of the samples: the sequence's events
//! are the union of the samples' windows in time order; where windows overlap, the
//! earlier window keeps its events and the later sample contributes only after it ends
//! ([`contributions`]).

use super::DatasetError;
use crate::calib::Camera;
use crate::events::{Events, Micros, SensorSize};
use crate::io::dsec::{write_rectify_map, DsecWriteOptions, DsecWriter, RectifyMap};
use crate::io::evsnow_h5::EvsnowH5Reader;
use crate::io::Compression;
use nalgebra::Matrix4;
use std::path::{Path, PathBuf};

/// File names of one sample in the DSEC-like layout (relative to the sequence folder).
pub fn snowy(name: &str) -> String {
    format!("images/left/snowy/{name}.png")
}
pub fn gt(name: &str) -> String {
    format!("images/left/gt/{name}.png")
}
pub fn mask(name: &str) -> String {
    format!("images/left/mask/{name}.png")
}
pub fn haze(name: &str) -> String {
    format!("images/left/haze/{name}.png")
}
/// Depth in camRect0, the layout `simulate scene` writes known depth in.
pub fn depth(name: &str) -> String {
    format!("depth/event/{name}.exr")
}
/// The sample's own window (EVSnow h5: root x, y, t, p, label), which the sequence's
/// `events.h5` is assembled from.
pub fn part(name: &str) -> String {
    format!("events/left/samples/{name}.h5")
}
pub fn meta(name: &str) -> String {
    format!("meta/{name}.json")
}

/// Sequence-level files (relative to the sequence folder), in the order they are written.
pub const EVENTS: &str = "events/left/events.h5";
pub const RECTIFY_MAP: &str = "events/left/rectify_map.h5";
pub const TIMESTAMPS: &str = "images/timestamps.txt";
pub const EXPOSURES: &str = "images/left/exposure_timestamps.txt";
pub const CAM_TO_CAM: &str = "calibration/cam_to_cam.yaml";
/// Record of a finished sequence (hashes of its samples' metas and of the files above);
/// written last, so a sequence whose record matches is complete.
pub const RECORD: &str = "sequence.json";

/// One sample as the sequence step sees it.
#[derive(Debug, Clone)]
pub struct SeqSample {
    pub name: String,
    /// Mid-exposure frame time (`images/timestamps.txt`).
    pub frame_t: Micros,
    pub exposure: (Micros, Micros),
    /// Event window `[W0, W1)`.
    pub window: (Micros, Micros),
    /// The sample's events file ([`part`]), absolute.
    pub part: PathBuf,
}

/// The part `[c0, c1)` of each window that goes into the sequence, for windows in time
/// order (sorted by start): `c0 = max(W0_k, max_{j<k} W1_j)`, `c1 = W1_k` (empty when a
/// window lies inside earlier ones). The results are disjoint and increasing.
pub fn contributions(windows: &[(Micros, Micros)]) -> Vec<(Micros, Micros)> {
    let mut end: Option<Micros> = None;
    windows
        .iter()
        .map(|&(w0, w1)| {
            let c0 = end.map_or(w0, |e| e.max(w0));
            end = Some(end.map_or(w1, |e| e.max(w1)));
            (c0, w1.max(c0))
        })
        .collect()
}

/// Sort samples as the sequence orders them: by window start, then end, then name.
pub fn order(samples: &mut [SeqSample]) {
    samples
        .sort_by(|a, b| (a.window.0, a.window.1, &a.name).cmp(&(b.window.0, b.window.1, &b.name)));
}

/// `images/timestamps.txt`: one mid-exposure µs per frame.
pub fn timestamps_text(samples: &[SeqSample]) -> String {
    samples
        .iter()
        .map(|s| format!("{}\n", s.frame_t.0))
        .collect()
}

/// `images/left/exposure_timestamps.txt` as DSEC writes it.
pub fn exposures_text(samples: &[SeqSample]) -> String {
    let mut s = String::from("# exposure_start_timestamp_us, exposure_end_timestamp_us\n");
    for x in samples {
        s.push_str(&format!("{}, {}\n", x.exposure.0 .0, x.exposure.1 .0));
    }
    s
}

fn num(v: f64) -> String {
    format!("{v:?}")
}

fn matrix(s: &mut String, key: &str, rows: &[Vec<f64>]) {
    s.push_str(&format!("  {key}:\n"));
    for r in rows {
        let v: Vec<String> = r.iter().map(|&x| num(x)).collect();
        s.push_str(&format!("  - [{}]\n", v.join(", ")));
    }
}

/// A `cam_to_cam.yaml` in DSEC's key layout for data that is already in `rect0` (the
/// background's camRect0): `cam0`, `cam1`, `camRect0` and `camRect1` are that camera with
/// no distortion, `R_rect0 = R_rect1 = T_10 = I`, so the event-view homography of
/// `calib::event_view_homography` is the identity. `q`: the background's
/// `disparity_to_depth.cams_03`, kept when known.
pub fn identity_cam_to_cam(rect0: &Camera, q: Option<&Matrix4<f64>>) -> String {
    let k = [rect0.fx, rect0.fy, rect0.cx, rect0.cy].map(num).join(", ");
    let (w, h) = rect0.resolution;
    let mut s = String::from(
        "# snowkey DSEC-like output: events and images are already rectified (camRect0)\n",
    );
    s.push_str("intrinsics:\n");
    for cam in ["cam0", "cam1", "camRect0", "camRect1"] {
        s.push_str(&format!("  {cam}:\n    camera_matrix: [{k}]\n"));
        if !cam.starts_with("camRect") {
            s.push_str("    distortion_coeffs: [0.0, 0.0, 0.0, 0.0]\n");
            s.push_str("    distortion_model: radtan\n");
        }
        s.push_str(&format!("    resolution: [{w}, {h}]\n"));
    }
    s.push_str("extrinsics:\n");
    let eye = |n: usize| -> Vec<Vec<f64>> {
        (0..n)
            .map(|i| (0..n).map(|j| if i == j { 1.0 } else { 0.0 }).collect())
            .collect()
    };
    matrix(&mut s, "R_rect0", &eye(3));
    matrix(&mut s, "R_rect1", &eye(3));
    matrix(&mut s, "T_10", &eye(4));
    if let Some(q) = q {
        s.push_str("disparity_to_depth:\n");
        let rows: Vec<Vec<f64>> = q.row_iter().map(|r| r.iter().copied().collect()).collect();
        matrix(&mut s, "cams_03", &rows);
    }
    s
}

/// Assemble the sequence's `events.h5` at `path` (temp name, renamed on success) from the
/// samples' parts, in [`order`]; one part in memory at a time. `t_offset` is the first
/// window's start; `ms_to_idx` runs to the latest window end, so DSEC's slicer serves every
/// sample window. Returns the number of events written.
pub fn write_events(
    path: &Path,
    samples: &[SeqSample],
    compression: Compression,
) -> Result<u64, DatasetError> {
    let windows: Vec<_> = samples.iter().map(|s| s.window).collect();
    let opts = DsecWriteOptions {
        t_offset: Some(windows.first().map_or(0, |w| w.0 .0)),
        with_label: true,
        compression,
        ..Default::default()
    };
    let mut w = DsecWriter::create(path, opts)?;
    if let Some(end) = windows.iter().map(|w| w.1 .0).max() {
        w.cover_until(end);
    }
    for (s, (c0, c1)) in samples.iter().zip(contributions(&windows)) {
        let r = EvsnowH5Reader::open(&s.part)?;
        let (ev, labels) = r.read_all()?;
        let labels = labels.ok_or_else(|| DatasetError::Invalid {
            path: s.part.clone(),
            message: "has no `label` dataset (regenerate the sample)".into(),
        })?;
        let rg = ev.window_range(c0, c1);
        let part: Events = ev.slice(rg.clone());
        w.write(&part, Some(&labels[rg]))?;
    }
    let n = w.len();
    w.finish()?;
    Ok(n)
}

/// An identity `rectify_map.h5` of `size`.
pub fn write_identity_rectify_map(path: &Path, size: SensorSize) -> Result<(), DatasetError> {
    Ok(write_rectify_map(path, &RectifyMap::identity(size))?)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn w(a: i64, b: i64) -> (Micros, Micros) {
        (Micros(a), Micros(b))
    }

    #[test]
    fn contributions_tile_the_union_without_overlap() {
        // Gap, overlap, a window inside an earlier one, then a touching one.
        let c = contributions(&[w(0, 10), w(20, 40), w(30, 50), w(32, 45), w(50, 60)]);
        assert_eq!(
            c,
            vec![w(0, 10), w(20, 40), w(40, 50), w(50, 50), w(50, 60)]
        );
        assert!(contributions(&[]).is_empty());
    }

    #[test]
    fn identity_calibration_parses_and_gives_the_identity_homography() {
        let cam = Camera {
            fx: 560.5,
            fy: 560.5,
            cx: 319.5,
            cy: 239.5,
            resolution: (640, 480),
            distortion_coeffs: vec![],
            distortion_model: None,
        };
        let text = identity_cam_to_cam(&cam, None);
        let c = crate::calib::CamToCam::from_yaml_str(&text, Path::new("x.yaml")).unwrap();
        assert_eq!(c.cam_rect0.resolution, (640, 480));
        assert_eq!(c.cam0.fx, cam.fx);
        assert_eq!(c.cam_rect1.cx, cam.cx);
        let h = crate::calib::event_view_homography(&c).unwrap();
        assert!(
            (h - nalgebra::Matrix3::identity()).abs().max() < 1e-12,
            "{h}"
        );
    }
}
