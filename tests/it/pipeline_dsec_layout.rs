//! `[output] layout = "dsec"` (spec/dataset.md): byte-identical for any --jobs and any
//! sharding, resumable after a kill, sequence files rebuilt when tampered with, the
//! sequence's events.h5 equal to the samples' windows by the overlap rule, identity
//! calibration, and `snowkey inspect` reading the sequence folder.

use crate::pipeline_common::*;

use snowkey::dataset::dsec;
use snowkey::io::dsec::DsecEventFile;
use snowkey::io::evsnow_h5::EvsnowH5Reader;
use std::path::Path;

/// The fixture recipe in the DSEC-like layout.
fn recipe() -> String {
    format!("{RECIPE}[output]\nlayout = \"dsec\"\n")
}

/// Fixed 80 ms windows ending at the frame time: frames are 50 ms apart, so they overlap.
fn overlapping() -> String {
    format!(
        "{}[sampling]\nwindow = \"fixed\"\nwindow_ms = 80.0\n",
        recipe()
    )
}

fn seq_dirs(root: &Path) -> Vec<std::path::PathBuf> {
    let mut v = Vec::new();
    for split in ["train", "test"] {
        for e in std::fs::read_dir(root.join(split)).unwrap() {
            v.push(e.unwrap().path());
        }
    }
    v.sort();
    v
}

#[test]
fn dsec_layout_is_identical_for_jobs_and_shards_and_inspectable() {
    let d = setup(&recipe());
    ok(d.path(), &["--out", "j1/ds", "--jobs", "1"]);
    ok(d.path(), &["--out", "j2/ds", "--jobs", "2"]);
    let j1 = d.path().join("j1/ds");
    assert_eq!(samples_in(&j1), 6);
    assert_same(&j1, &d.path().join("j2/ds"));
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(j1.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["layout"], "dsec");
    assert_eq!(m["sequences"].as_array().unwrap().len(), 3);
    // Two shards, copied together and merged, equal the single run.
    ok(
        d.path(),
        &["--out", "s0/ds", "--shard", "0/2", "--jobs", "2"],
    );
    ok(
        d.path(),
        &["--out", "s1/ds", "--shard", "1/2", "--jobs", "1"],
    );
    let merged = d.path().join("merged/ds");
    for src in ["s0/ds", "s1/ds"] {
        for (k, v) in tree(&d.path().join(src)) {
            let p = merged.join(&k);
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            if let Ok(old) = std::fs::read(&p) {
                assert_eq!(old, v, "{k} of {src} conflicts with the other shard");
            }
            std::fs::write(p, v).unwrap();
        }
    }
    ok(d.path(), &["--out", "merged/ds", "--merge-manifests"]);
    for f in ["manifest.shard-0-of-2.json", "manifest.shard-1-of-2.json"] {
        std::fs::remove_file(merged.join(f)).unwrap();
    }
    assert_same(&j1, &merged);
    // `snowkey inspect` reads each sequence folder as a DSEC sequence.
    let mut past_last = 0;
    for dir in seq_dirs(&j1) {
        let r = crate::dsec_common::inspect_json(&dir);
        let rec: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join("sequence.json")).unwrap()).unwrap();
        assert_eq!(r["format"], "dsec-sequence");
        assert_eq!(r["events"], rec["events"]);
        assert!(r["events"].as_u64().unwrap() > 1000);
        assert_eq!(r["sequence"]["exposures"].as_array().unwrap().len(), 2);
        assert_eq!(r["sequence"]["rectify_map"], "events/left/rectify_map.h5");
        past_last += check_ms_to_idx(&dir);
    }
    assert!(
        past_last > 0,
        "some last window should end after its last event's millisecond"
    );
}

/// `ms_to_idx` runs to the latest sample window's end, `ceil((t1 - t_offset) / 1000) + 1`
/// entries, so DSEC's slicer (which refuses a window whose end millisecond is not an entry)
/// serves every sample window; each entry is the first index with `t >= ms * 1000`, the
/// tail the event count. Returns the number of entries past the last event's millisecond.
fn check_ms_to_idx(dir: &Path) -> usize {
    let mut t1_last = i64::MIN;
    for e in std::fs::read_dir(dir.join("meta")).unwrap() {
        let m: serde_json::Value =
            serde_json::from_slice(&std::fs::read(e.unwrap().path()).unwrap()).unwrap();
        t1_last = t1_last.max(m["window"]["t1"].as_i64().unwrap());
    }
    let f = DsecEventFile::open(dir.join(dsec::EVENTS)).unwrap();
    let off = f.t_offset();
    let rel: Vec<i64> = f
        .read_range(0, f.len())
        .unwrap()
        .t
        .iter()
        .map(|t| t - off)
        .collect();
    let end_ms = ((t1_last - off) as f64 / 1000.0).ceil() as i64;
    let want: Vec<u64> = (0..=end_ms)
        .map(|ms| rel.iter().filter(|&&t| t < ms * 1000).count() as u64)
        .collect();
    assert_eq!(f.ms_to_idx(), &want[..], "{}: ms_to_idx", dir.display());
    assert_eq!(*want.last().unwrap(), f.len());
    (end_ms - rel.last().unwrap() / 1000) as usize
}

/// Sequence events = the union of the sample windows in time order, the earlier window
/// winning (docs/dataset.md), written from that statement: with samples sorted by (window
/// start, end, name), an event of sample k at time t is in the sequence iff t lies in its
/// own window `[W0_k, W1_k)` and in no earlier sample's window. Labels follow. Returns the
/// number of samples that lose events to an earlier window.
fn check_sequence_events(dir: &Path) -> usize {
    let mut metas = Vec::new();
    for e in std::fs::read_dir(dir.join("meta")).unwrap() {
        let m: serde_json::Value =
            serde_json::from_slice(&std::fs::read(e.unwrap().path()).unwrap()).unwrap();
        metas.push(m);
    }
    let win = |m: &serde_json::Value| {
        let w = &m["window"];
        (w["t0"].as_i64().unwrap(), w["t1"].as_i64().unwrap())
    };
    metas.sort_by_key(|m| (win(m), m["name"].as_str().unwrap().to_string()));
    let f = DsecEventFile::open(dir.join(dsec::EVENTS)).unwrap();
    assert_eq!(f.t_offset(), win(&metas[0]).0);
    let all = f.read_range(0, f.len()).unwrap();
    let labels = f.read_labels(0, f.len()).unwrap().expect("events/label");
    let (mut t, mut l) = (Vec::new(), Vec::new());
    let mut overlaps = 0;
    for (k, m) in metas.iter().enumerate() {
        let (w0, w1) = win(m);
        let name = m["name"].as_str().unwrap();
        let (ev, lab) = EvsnowH5Reader::open(dir.join(dsec::part(name)))
            .unwrap()
            .read_all()
            .unwrap();
        let lab = lab.unwrap();
        let mut lost = false;
        for (&ti, &li) in ev.t.iter().zip(&lab) {
            if ti < w0 || ti >= w1 {
                continue;
            }
            if metas[..k].iter().map(win).any(|(a, b)| a <= ti && ti < b) {
                lost = true;
                continue;
            }
            t.push(ti);
            l.push(li);
        }
        overlaps += lost as usize;
    }
    assert_eq!(
        all.t,
        t,
        "{}: events.h5 is not the union by the rule",
        dir.display()
    );
    assert_eq!(labels, l);
    overlaps
}

#[test]
fn sequence_events_follow_the_overlap_rule_and_calibration_is_identity() {
    let d = setup(&overlapping());
    ok(d.path(), &["--out", "o", "--no-stats"]);
    let mut overlaps = 0;
    for dir in seq_dirs(&d.path().join("o")) {
        overlaps += check_sequence_events(&dir);
        check_ms_to_idx(&dir);
        let cal =
            snowkey::calib::CamToCam::from_file(&dir.join("calibration/cam_to_cam.yaml")).unwrap();
        let h = snowkey::calib::event_view_homography(&cal).unwrap();
        assert!((h - nalgebra::Matrix3::identity()).abs().max() < 1e-12);
        assert_eq!(cal.cam0, cal.cam1);
        assert_eq!(cal.cam0.fx, cal.cam_rect0.fx);
        let map = snowkey::io::dsec::read_rectify_map(dir.join(dsec::RECTIFY_MAP)).unwrap();
        assert_eq!(map, snowkey::io::dsec::RectifyMap::identity(map.size));
        let ts = std::fs::read_to_string(dir.join(dsec::TIMESTAMPS)).unwrap();
        let snowy = std::fs::read_dir(dir.join("images/left/snowy"))
            .unwrap()
            .count();
        assert_eq!(ts.lines().count(), snowy);
    }
    assert!(overlaps > 0, "the recipe should make windows overlap");
}

#[test]
fn dsec_layout_resumes_after_a_kill_and_rebuilds_tampered_sequence_files() {
    let d = setup(&recipe());
    ok(d.path(), &["--out", "full", "--jobs", "1", "--no-stats"]);
    fails(
        d.path(),
        &["--out", "cut", "--jobs", "1", "--no-stats"],
        &[("SNOWKEY_CRASH_AT", "3")],
    );
    let cut = d.path().join("cut");
    let t = tree(&cut);
    assert_eq!(t.keys().filter(|k| k.contains("/meta/")).count(), 3);
    assert!(
        !t.keys().any(|k| k.ends_with("events/left/events.h5")),
        "no sequence file before all its samples exist"
    );
    let out = ok(
        d.path(),
        &["--out", "cut", "--resume", "--jobs", "2", "--no-stats"],
    );
    assert!(out.contains("3 generated, 3 already complete"), "{out}");
    assert_same(&d.path().join("full"), &cut);
    // A damaged sequence file is rebuilt without regenerating any sample.
    let ev = seq_dirs(&cut)[0].join(dsec::EVENTS);
    std::fs::write(&ev, b"garbage").unwrap();
    let out = ok(d.path(), &["--out", "cut", "--resume", "--no-stats"]);
    assert!(out.contains("0 generated, 6 already complete"), "{out}");
    assert_same(&d.path().join("full"), &cut);
    // A lost sample part regenerates that sample, then the sequence.
    let dir = &seq_dirs(&cut)[1];
    let part = std::fs::read_dir(dir.join("events/left/samples"))
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    std::fs::remove_file(part).unwrap();
    let out = ok(d.path(), &["--out", "cut", "--resume", "--no-stats"]);
    assert!(out.contains("1 generated, 5 already complete"), "{out}");
    assert_same(&d.path().join("full"), &cut);
}

#[test]
fn an_incomplete_sequence_has_no_sequence_files() {
    let d = setup(&recipe());
    let env = [("SNOWKEY_FAIL_SAMPLE", "zurich_synth_00_b_s000/000002")];
    fails(d.path(), &["--out", "f", "--no-stats"], &env);
    let seq = d.path().join("f/test/zurich_synth_00_b_s000");
    assert!(seq.join("meta/000001.json").is_file());
    for f in [dsec::EVENTS, dsec::TIMESTAMPS, dsec::RECORD] {
        assert!(!seq.join(f).exists(), "{f} of an incomplete sequence");
    }
    let out = ok(d.path(), &["--out", "f", "--resume", "--no-stats"]);
    assert!(out.contains("1 generated, 5 already complete"), "{out}");
    assert!(seq.join(dsec::EVENTS).is_file());
    // A later failure in the complete sequence (a damaged sample regenerated, failing)
    // removes its now stale sequence files; the other sequences keep theirs.
    let others: Vec<_> = seq_dirs(&d.path().join("f"))
        .into_iter()
        .filter(|p| p != &seq)
        .map(|p| (p.clone(), std::fs::read(p.join(dsec::EVENTS)).unwrap()))
        .collect();
    for e in std::fs::read_dir(seq.join("images/left/gt")).unwrap() {
        std::fs::write(e.unwrap().path(), b"damaged").unwrap();
    }
    fails(d.path(), &["--out", "f", "--resume", "--no-stats"], &env);
    for f in [dsec::EVENTS, dsec::TIMESTAMPS, dsec::RECORD] {
        assert!(
            !seq.join(f).exists(),
            "stale {f} of a sequence that is incomplete again"
        );
    }
    for (p, bytes) in others {
        assert!(
            std::fs::read(p.join(dsec::EVENTS)).unwrap() == bytes,
            "{}",
            p.display()
        );
    }
}

/// SIGKILL at seeded random moments of the whole run (staging, samples, manifest, splits,
/// stats, the sequence step), repeated, then `--resume`: always the uninterrupted dataset.
/// Slow (about 8 full runs): `make test-slow`.
#[test]
#[ignore = "slow: make test-slow"]
fn sigkill_at_random_moments_then_resume_equals_an_uninterrupted_run() {
    let d = setup(&recipe());
    let t = std::time::Instant::now();
    ok(d.path(), &["--out", "full/ds", "--jobs", "2"]);
    let full_time = t.elapsed();
    let phases = kill_and_resume_rounds(
        d.path(),
        &d.path().join("full/ds"),
        full_time,
        &["--jobs", "2"],
        4,
        3,
        16,
    );
    eprintln!("full run {full_time:?}; kills:\n{}", phases.join("\n"));
    assert!(phases.len() >= 4, "{phases:?}");
}
