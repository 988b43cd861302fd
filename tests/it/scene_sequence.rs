//! `simulate scene` end to end: the written folder is a DSEC sequence the project's readers
//! open, with the right counts and clocks; output is deterministic; night is darker.

use sha2::{Digest, Sha256};
use snowkey::io::dsec::{read_rectify_map, DsecEventFile, DsecSequence};
use snowkey::io::images::read_exr_z;
use snowkey::simulate::scene::{generate_sequence, SceneConfig, SceneError};
use snowkey::Micros;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A short sequence: 2 frames at 50 Hz (40 ms of events at 2 ms steps).
fn small(night: bool, seed: u64) -> SceneConfig {
    SceneConfig {
        frames: 2,
        fps: 50.0,
        exposure_us: 5000,
        dt_us: 2000,
        blur_samples: 1,
        night,
        seed,
        ..SceneConfig::default()
    }
}

fn generate(cfg: &SceneConfig, dest: &Path) -> snowkey::simulate::scene::SceneSummary {
    generate_sequence(cfg, dest, false, &mut |_| {}).expect("generate")
}

fn hashes(root: &Path) -> BTreeMap<PathBuf, String> {
    fn walk(root: &Path, dir: &Path, out: &mut BTreeMap<PathBuf, String>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                let h = hex::encode(Sha256::digest(std::fs::read(&p).unwrap()));
                out.insert(p.strip_prefix(root).unwrap().to_path_buf(), h);
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(root, root, &mut out);
    out
}

fn mean_png(path: &Path) -> f64 {
    let img = image::open(path).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (1440, 1080));
    img.as_raw().iter().map(|&v| v as f64).sum::<f64>() / img.as_raw().len() as f64
}

#[test]
fn sequence_opens_with_the_dsec_readers_with_the_right_counts_and_clocks() {
    let dir = tempfile::tempdir().unwrap();
    let dest = dir.path().join("zurich_sim_00_a");
    let cfg = small(false, 11);
    let s = generate(&cfg, &dest);
    let tl = cfg.timeline();
    let seq = DsecSequence::open(&dest).unwrap();
    assert_eq!(seq.frames.len(), 2);
    assert_eq!(
        seq.frame_timestamps,
        vec![Micros(tl.t0.0 + 10_000), Micros(tl.t0.0 + 30_000)]
    );
    assert_eq!(seq.exposures.len(), 2);
    for (e, m) in seq.exposures.iter().zip(&seq.frame_timestamps) {
        assert_eq!(e.end.0 - e.start.0, 5000);
        assert_eq!((e.start.0 + e.end.0) / 2, m.0);
    }
    assert!(seq.calibration_path.is_some());
    let ev = DsecEventFile::open(&seq.events_path).unwrap();
    assert_eq!(ev.t_offset(), tl.t0.0);
    assert_eq!(ev.len(), s.events);
    assert!(
        s.events > 10_000,
        "a moving street makes events: {}",
        s.events
    );
    let all = ev.read_range(0, ev.len()).unwrap();
    all.validate_sorted().unwrap();
    assert!(all.t[0] > tl.t0.0 && *all.t.last().unwrap() <= tl.t_end.0);
    assert!(all.x.iter().all(|&x| x < 640) && all.y.iter().all(|&y| y < 480));
    // events spread over the whole span, not only at the start
    let mid = tl.t0.0 + (tl.t_end.0 - tl.t0.0) / 2;
    let late = all.t.iter().filter(|&&t| t > mid).count();
    assert!(
        late as f64 > 0.25 * all.len() as f64,
        "{late} of {}",
        all.len()
    );
    // ON and OFF roughly balanced for a scene moving past the camera
    let on = all.p.iter().filter(|&&p| p == 1).count() as f64 / all.len() as f64;
    assert!((0.3..0.7).contains(&on), "ON fraction {on}");
    assert_eq!(
        s.on_events as usize,
        all.p.iter().filter(|&&p| p == 1).count()
    );
    // depth maps: one per frame, camRect0 size, sky at +inf, road in front finite
    for i in 0..2 {
        let d = read_exr_z(&dest.join(format!("depth/event/{i:06}.exr"))).unwrap();
        assert_eq!((d.width, d.height), (640, 480));
        assert!(d.data.iter().any(|z| z.is_infinite() && *z > 0.0), "no sky");
        let bottom = d.data[479 * 640 + 320];
        assert!(
            bottom.is_finite() && bottom > 1.0 && bottom < 10.0,
            "road depth {bottom}"
        );
        assert!(d.data.iter().all(|&z| z > 0.0));
    }
}

#[test]
fn rectify_map_moves_raw_events_into_the_frame() {
    let dir = tempfile::tempdir().unwrap();
    let dest = dir.path().join("s");
    generate(&small(false, 4), &dest);
    let seq = DsecSequence::open(&dest).unwrap();
    let map = read_rectify_map(seq.rectify_map_path.as_ref().unwrap()).unwrap();
    let ev = DsecEventFile::open(&seq.events_path).unwrap();
    let all = ev.read_range(0, ev.len()).unwrap();
    let (kept, dropped) = snowkey::io::dsec::rectify(&all, &map);
    assert!(
        dropped as f64 <= 0.05 * all.len() as f64,
        "{dropped} of {} dropped",
        all.len()
    );
    assert!(!kept.is_empty());
    // the map is a small deformation: the centre stays near the centre
    let [u, v] = map.map[240 * 640 + 320];
    assert!((u - 320.0).abs() < 20.0 && (v - 240.0).abs() < 20.0);
}

#[test]
fn same_seed_gives_byte_identical_folders_for_any_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    // 10 ms event-view steps (4 instead of 20 over the 40 ms): the same parallel
    // rendering and event code per step, 2.4x less work per run (4 runs here).
    let coarse = |seed| SceneConfig {
        dt_us: 10_000,
        ..small(true, seed)
    };
    let cfg = coarse(5);
    // Explicit pools: the default pool has one thread on a 1-CPU runner.
    let run = |threads: usize| {
        let out = dir.path().join(format!("t{threads}"));
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| generate(&cfg, &out));
        hashes(&out)
    };
    let ha = run(1);
    assert_eq!(ha.len(), 9, "{:?}", ha.keys());
    assert_eq!(run(2), ha, "2 threads");
    assert_eq!(run(3), ha, "3 threads");
    // another seed gives another street
    let c = dir.path().join("c");
    generate(&coarse(6), &c);
    let hc = hashes(&c);
    let frame = PathBuf::from("images/left/rectified/000000.png");
    assert_ne!(ha[&frame], hc[&frame]);
}

#[test]
fn night_frames_are_darker_than_day_frames() {
    let dir = tempfile::tempdir().unwrap();
    let (d, n) = (dir.path().join("day"), dir.path().join("night"));
    generate(&small(false, 2), &d);
    generate(&small(true, 2), &n);
    let f = "images/left/rectified/000001.png";
    let (md, mn) = (mean_png(&d.join(f)), mean_png(&n.join(f)));
    assert!(mn < 0.5 * md, "night {mn} vs day {md}");
    assert!(
        mn > 1.0,
        "night is not black: lamps, windows, headlights ({mn})"
    );
}

#[test]
fn refuses_to_overwrite_a_non_empty_folder_without_force() {
    let dir = tempfile::tempdir().unwrap();
    let dest = dir.path().join("seq");
    std::fs::create_dir(&dest).unwrap();
    std::fs::write(dest.join("keep.txt"), "mine").unwrap();
    let cfg = SceneConfig {
        frames: 1,
        ..small(false, 1)
    };
    let err = generate_sequence(&cfg, &dest, false, &mut |_| {}).unwrap_err();
    assert!(matches!(err, SceneError::Exists { .. }));
    assert!(err.to_string().contains("--force"), "{err}");
    assert!(err.to_string().contains("seq"), "{err}");
    assert_eq!(
        std::fs::read_to_string(dest.join("keep.txt")).unwrap(),
        "mine"
    );
    generate_sequence(&cfg, &dest, true, &mut |_| {}).unwrap();
    assert!(!dest.join("keep.txt").exists());
    assert!(dest.join("events/left/events.h5").is_file());
    // nothing but the sequence is left in the parent (no temporary folders)
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, vec![std::ffi::OsString::from("seq")]);
}

#[test]
fn bad_parameters_name_the_flag_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let dest = dir.path().join("seq");
    for (cfg, flag) in [
        (
            SceneConfig {
                frames: 0,
                ..small(false, 1)
            },
            "--frames",
        ),
        (
            SceneConfig {
                fps: -1.0,
                ..small(false, 1)
            },
            "--fps",
        ),
        (
            SceneConfig {
                exposure_us: 30_000,
                ..small(false, 1)
            },
            "--exposure-us",
        ),
        (
            SceneConfig {
                dt_us: 0,
                ..small(false, 1)
            },
            "--dt-us",
        ),
        (
            SceneConfig {
                speed_mps: f64::NAN,
                ..small(false, 1)
            },
            "--speed-mps",
        ),
    ] {
        let err = generate_sequence(&cfg, &dest, false, &mut |_| {}).unwrap_err();
        assert!(err.to_string().starts_with(flag), "{err}");
        assert!(!dest.exists());
    }
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}
