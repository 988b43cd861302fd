//! DSEC sequence folder, rectify maps, disparity PNGs, EVSnow per-sample files.

use crate::dsec_common::fixture_seq;
use snowkey::events::SensorSize;
use snowkey::io::dsec::{
    read_disparity_png, read_rectify_map, rectify, write_rectify_map, DsecSequence, RectifyMap,
};
use snowkey::io::evsnow_h5::{write_evsnow_h5, EvsnowH5Reader, EvsnowH5Writer};
use snowkey::io::EventSource;
use snowkey::{Events, Micros};

#[test]
fn fixture_sequence_metadata() {
    let s = DsecSequence::open(fixture_seq()).unwrap();
    assert_eq!(s.name, "zurich_synth_00_a");
    assert_eq!(s.frames.len(), 5);
    assert_eq!(s.frame_timestamps.len(), 5);
    assert_eq!(s.frame_timestamps[0], Micros(52248011234));
    assert_eq!(s.frame_timestamps[1], Micros(52248061234));
    assert_eq!(s.exposures.len(), 5);
    assert_eq!(s.exposures[0].start, Micros(52248007234));
    assert_eq!(s.exposures[0].end, Micros(52248015234));
    assert_eq!(s.disparity_image.len(), 3);
    assert_eq!(s.disparity_timestamps.len(), 3);
    assert!(s
        .calibration_path
        .as_ref()
        .unwrap()
        .ends_with("calibration/cam_to_cam.yaml"));
    assert!(s.rectify_map_path.is_some());
    assert_eq!(s.open_events().unwrap().len(), 400_000);
}

#[test]
fn fixture_rectify_map_and_rectification() {
    let s = DsecSequence::open(fixture_seq()).unwrap();
    let m = s.read_rectify_map().unwrap();
    assert_eq!(m.size, SensorSize::new(640, 480));
    assert_eq!(m.map.len(), 640 * 480);
    let f = s.open_events().unwrap();
    let ev = f.read_range(0, 50_000).unwrap();
    let (r, dropped) = rectify(&ev, &m);
    assert_eq!(r.len() as u64 + dropped, 50_000);
    for i in 0..r.len() {
        assert!(r.x[i] < 640 && r.y[i] < 480);
    }
    // The rounding rule by hand for every raw event: kept iff its rounded map position
    // lies on the sensor, in stream order, time and polarity unchanged.
    let mut want = Events::new();
    for i in 0..ev.len() {
        let [u, v] = m.map[ev.y[i] as usize * 640 + ev.x[i] as usize];
        let (ru, rv) = ((u as f64 + 0.5).floor(), (v as f64 + 0.5).floor());
        if (0.0..640.0).contains(&ru) && (0.0..480.0).contains(&rv) {
            want.push(ru as u16, rv as u16, ev.t[i], ev.p[i]);
        }
    }
    assert_eq!(r, want);
    // The fixture's map is not the identity: the check moves events.
    assert!(
        (0..r.len())
            .filter(|&i| (r.x[i], r.y[i]) != (ev.x[i], ev.y[i]))
            .count()
            > 0
    );
    assert!(dropped > 0 && want.len() > 40_000, "{dropped} dropped");
}

#[test]
fn rectify_rounds_half_up_and_drops_outside() {
    let size = SensorSize::new(4, 2);
    let mut m = RectifyMap::identity(size);
    m.map[0] = [1.5, 0.49]; // -> (2, 0)
    m.map[1] = [-0.51, 0.0]; // -> -1: dropped
    m.map[2] = [3.49, 1.5]; // -> (3, 2): y outside, dropped
    m.map[3] = [f32::NAN, 0.0]; // dropped
    let ev = Events::from_arrays(
        vec![0, 1, 2, 3, 0],
        vec![0, 0, 0, 0, 1],
        vec![1, 2, 3, 4, 5],
        vec![1, 0, 1, 0, 1],
    )
    .unwrap();
    let (r, d) = rectify(&ev, &m);
    assert_eq!(d, 3);
    assert_eq!(r.x, vec![2, 0]);
    assert_eq!(r.y, vec![0, 1]);
    assert_eq!(r.t, vec![1, 5]);
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("rectify_map.h5");
    write_rectify_map(&p, &m).unwrap();
    let back = read_rectify_map(&p).unwrap();
    assert_eq!(back.size, size);
    assert_eq!(back.map[..3], m.map[..3]);
    assert!(back.map[3][0].is_nan());
}

#[test]
fn disparity_png_values() {
    let s = DsecSequence::open(fixture_seq()).unwrap();
    let (w, h, d) = read_disparity_png(&s.disparity_image[0]).unwrap();
    assert_eq!((w, h), (1440, 1080));
    assert_eq!(d.len(), 1440 * 1080);
    let raw = image::open(&s.disparity_image[0]).unwrap().into_luma16();
    for (i, &v) in raw.as_raw().iter().enumerate().step_by(997) {
        assert_eq!(d[i], v as f32 / 256.0);
    }
    assert!(d.contains(&0.0) && d.iter().any(|&v| v > 0.0));
    // An 8-bit PNG is not a disparity map.
    let e = read_disparity_png(&s.frames[0]).unwrap_err().to_string();
    assert!(e.contains("000000.png") && e.contains("16-bit"), "{e}");
}

#[test]
fn evsnow_round_trip_and_source() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("events_000000.h5");
    let n = 40_000usize;
    let ev = Events::from_arrays(
        (0..n).map(|i| (i % 640) as u16).collect(),
        (0..n).map(|i| (i % 480) as u16).collect(),
        (0..n).map(|i| 52_248_000_000 + i as i64 / 3).collect(),
        (0..n).map(|i| (i % 2) as u8).collect(),
    )
    .unwrap();
    let labels: Vec<u8> = (0..n).map(|i| (i % 5 == 0) as u8).collect();
    let mut w = EvsnowH5Writer::create(&p, true).unwrap();
    w.write(&ev.slice(0..100), Some(&labels[..100])).unwrap();
    w.write(&ev.slice(100..n), Some(&labels[100..])).unwrap();
    w.finish().unwrap();
    let mut r = EvsnowH5Reader::open(&p).unwrap();
    assert!(r.has_label());
    let (back, l) = r.read_all().unwrap();
    assert_eq!(back, ev);
    assert_eq!(l.unwrap(), labels);
    let mut got = Events::new();
    while let Some(b) = r.next_batch(7000).unwrap() {
        got.extend_from(&b);
    }
    assert_eq!(got, ev);
    let p2 = dir.path().join("nolabel.h5");
    write_evsnow_h5(&p2, &ev, None).unwrap();
    assert!(!EvsnowH5Reader::open(&p2).unwrap().has_label());
}
