//! `snowkey simulate scene` from the command line (docs/simulate-scene.md): the flags reach
//! the generator, the folder follows the documented clock and layout as `inspect` and the
//! DSEC readers see it, an existing folder needs `--force`, and a bad flag or name is an
//! error naming it that writes nothing.

use assert_cmd::Command;
use snowkey::io::dsec::DsecEventFile;
use snowkey::simulate::scene::{generate_sequence, SceneConfig};
use std::path::Path;

use crate::pipeline_common::tree;

/// 2 frames at 50 Hz, 5 ms exposure, 2 ms render steps: a second or two.
const ARGS: [&str; 14] = [
    "--frames",
    "2",
    "--fps",
    "50",
    "--exposure-us",
    "5000",
    "--dt-us",
    "10000", // 4 event-view steps over the 40 ms (not the default 1000): 2.4x cheaper than 2000
    "--blur-samples",
    "1",
    "--seed",
    "11",
    "--t0-us",
    "7000000",
];

/// `simulate scene --out ROOT --name sim_a ARGS` with the flags of `extra` replacing (or
/// adding to) those of `ARGS`.
fn scene(root: &Path, extra: &[&str]) -> std::process::Output {
    let mut args: Vec<&str> = vec!["--name", "sim_a"];
    args.extend(ARGS);
    for kv in extra.chunks(2) {
        match args.iter().position(|a| *a == kv[0]) {
            Some(i) if kv.len() == 2 => args[i + 1] = kv[1],
            _ => args.extend(kv),
        }
    }
    Command::cargo_bin("snowkey")
        .unwrap()
        .args(["simulate", "scene", "--out"])
        .arg(root)
        .args(args)
        .output()
        .unwrap()
}

fn lines(p: &Path) -> Vec<String> {
    std::fs::read_to_string(p)
        .unwrap()
        .lines()
        .map(str::to_string)
        .collect()
}

#[test]
fn simulate_scene_writes_the_documented_sequence_and_needs_force_to_replace_it() {
    let d = tempfile::tempdir().unwrap();
    let root = d.path().join("root");
    let o = scene(&root, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let seq = root.join("sim_a");
    // The documented clock: P = 20000, E = 5000, t0 = 7 000 000: mid_i = t0 + P/2 + i P,
    // exposure [mid - E/2, mid + E/2), events in (t0, mid_last + max(P - P/2, 10 ms)].
    assert_eq!(
        lines(&seq.join("images/timestamps.txt")),
        ["7010000", "7030000"]
    );
    let exp = lines(&seq.join("images/left/exposure_timestamps.txt"));
    assert!(exp[0].starts_with('#'), "{exp:?}");
    let exp: Vec<Vec<i64>> = exp[1..]
        .iter()
        .map(|l| l.split(',').map(|v| v.trim().parse().unwrap()).collect())
        .collect();
    assert_eq!(exp, [[7_007_500, 7_012_500], [7_027_500, 7_032_500]]);
    let f = DsecEventFile::open(seq.join("events/left/events.h5")).unwrap();
    assert_eq!(f.t_offset(), 7_000_000);
    let ev = f.read_range(0, f.len()).unwrap();
    assert!(ev.len() > 1000, "{} events", ev.len());
    assert!(ev.t[0] > 7_000_000 && *ev.t.last().unwrap() <= 7_040_000);
    for n in ["000000", "000001"] {
        let img = image::open(seq.join(format!("images/left/rectified/{n}.png"))).unwrap();
        assert_eq!((img.width(), img.height()), (1440, 1080));
        let z = snowkey::io::images::read_exr_z(&seq.join(format!("depth/event/{n}.exr"))).unwrap();
        assert_eq!((z.width, z.height), (640, 480));
    }
    // `inspect` reads it as a DSEC sequence with the same figures.
    let j = crate::dsec_common::inspect_json(&seq);
    assert_eq!(j["format"], "dsec-sequence", "{j}");
    assert_eq!(j["events"], ev.len() as u64);
    assert_eq!(j["t_first"], ev.t[0]);
    assert_eq!(j["t_offset"], 7_000_000);
    // Every flag reached the generator: the library with the same settings writes the same
    // bytes (the defaults of the other flags are SceneConfig's, docs/simulate-scene.md).
    let lib = d.path().join("lib/sim_a");
    let cfg = SceneConfig {
        frames: 2,
        fps: 50.0,
        exposure_us: 5000,
        dt_us: 10_000,
        blur_samples: 1,
        seed: 11,
        t0_us: 7_000_000,
        ..SceneConfig::default()
    };
    generate_sequence(&cfg, &lib, false, &mut |_| {}).unwrap();
    let cli = tree(&seq);
    assert!(cli == tree(&lib), "CLI and library folders differ");
    // Another seed is another street.
    let o = scene(&d.path().join("other"), &["--seed", "12"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let other = tree(&d.path().join("other/sim_a"));
    assert_ne!(
        other["images/left/rectified/000000.png"],
        cli["images/left/rectified/000000.png"]
    );
    // The folder exists: refused without --force, untouched; --force replaces it.
    std::fs::write(seq.join("mine.txt"), "x").unwrap();
    let before = tree(&seq);
    let o = scene(&root, &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains(&seq.display().to_string()) && err.contains("--force"),
        "{err}"
    );
    assert!(before == tree(&seq), "a refused run changed the folder");
    let o = scene(&root, &["--force"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(tree(&seq) == cli, "--force did not give the same sequence");
    let names: Vec<_> = std::fs::read_dir(&root)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, ["sim_a"], "temporaries left in the root");
}

#[test]
fn simulate_scene_bad_flags_and_names_are_errors_naming_them_with_nothing_written() {
    let d = tempfile::tempdir().unwrap();
    let root = d.path().join("root");
    for (extra, flag) in [
        (&["--fps", "0"][..], "--fps"),
        (&["--exposure-us", "30000"][..], "--exposure-us"),
        (&["--dt-us", "10"][..], "--dt-us"),
        (&["--frames", "0"][..], "--frames"),
        (&["--speed-mps", "41"][..], "--speed-mps"),
        (&["--name", "../up"][..], "--name"),
        (&["--name", ".."][..], "--name"),
    ] {
        let o = scene(&root, extra);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{extra:?}: {err}");
        assert!(err.contains(flag), "{extra:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
        let left = std::fs::read_dir(&root).map(|r| r.count()).unwrap_or(0);
        assert_eq!(left, 0, "{extra:?} wrote something");
    }
    assert!(!d.path().join("up").exists());
}
