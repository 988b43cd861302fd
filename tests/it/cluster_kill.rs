//! `kill -9` at several moments, then `--resume`: no temporary is left under the output or
//! in the cache, and the result is the uninterrupted run's bytes. The kills come a random
//! (seeded) delay after the child reports a phase: sample writing and stats here; scene
//! preparation, and shards racing on one cache, in the slow tests (`make test-slow`).

use crate::pipeline_common::*;
use rand::{Rng, SeedableRng};
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

/// Start `snowkey generate r.toml ARGS`, wait for a stderr line containing `marker`, sleep
/// `delay`, SIGKILL. Returns whether the child was still running when killed.
fn kill_after(dir: &Path, args: &[&str], marker: &str, delay: Duration) -> bool {
    let mut c = Command::new(assert_cmd::cargo::cargo_bin("snowkey"));
    c.current_dir(dir)
        .args(["generate", "r.toml"])
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    for k in SCHEDULER_VARS {
        c.env_remove(k);
    }
    let mut child = c.spawn().unwrap();
    let err = child.stderr.take().unwrap();
    let mut lines = BufReader::new(err).lines();
    let mut seen = false;
    for l in lines.by_ref() {
        if l.unwrap_or_default().contains(marker) {
            seen = true;
            break;
        }
    }
    std::thread::sleep(delay);
    let running = child.try_wait().unwrap().is_none();
    child.kill().unwrap_or(()); // SIGKILL on unix
    std::thread::spawn(move || for _ in lines {});
    child.wait().unwrap();
    assert!(seen || !running, "the child never printed `{marker}`");
    running
}

fn resume_to_end(dir: &Path, out: &str) {
    let (good, stdout, err) = run(dir, &["--out", out, "--resume", "--jobs", "2"], &[]);
    assert!(good, "resume failed: {err}");
    assert!(stdout.contains("planned"), "{stdout}");
}

fn assert_clean(root: &Path) {
    let t = temporaries(root);
    assert!(
        t.is_empty(),
        "temporaries left under {}: {t:?}",
        root.display()
    );
    let tmp = root
        .join(".snowkey/cache")
        .join(snowkey::VERSION)
        .join("tmp");
    if let Ok(rd) = std::fs::read_dir(&tmp) {
        let left: Vec<_> = rd.flatten().map(|e| e.file_name()).collect();
        assert!(
            left.is_empty(),
            "dead owners' folders left in the cache: {left:?}"
        );
    }
}

#[test]
fn kill_9_while_writing_samples_and_stats_then_resume_gives_the_same_bytes() {
    let d = setup(RECIPE);
    let p = d.path();
    let full = reference_run(); // `--jobs 2`, uninterrupted
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(15);
    let mut kills = 0;
    // Killed twice into one folder (samples, then stats), resumed once at the end; then a
    // fresh folder killed in the middle of the samples.
    for (out, marker) in [
        ("a/ds", "progress 1/6"),
        ("a/ds", "writing stats"),
        ("b/ds", "progress 3/6"),
    ] {
        let delay = Duration::from_millis(rng.random_range(0..300));
        let args = ["--out", out, "--jobs", "2", "--resume"];
        kills += kill_after(p, &args, marker, delay) as usize;
    }
    assert!(kills >= 2, "only {kills} of 3 kills hit a running process");
    for out in ["a/ds", "b/ds"] {
        resume_to_end(p, out);
        assert_clean(&p.join(out));
        assert_same(full, &p.join(out));
    }
}

const SYNTH: &str = include_str!("../data/cluster/recipe.toml");
/// Slow (~2-4 min on 2 cores): synthetic scenes cost tens of seconds each.
#[test]
#[ignore]
fn kill_9_during_scene_preparation_then_resume_gives_the_same_bytes() {
    let d = setup(SYNTH);
    let p = d.path();
    ok(p, &["--out", "full/ds", "--jobs", "2", "--no-stats"]);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(16);
    for _ in 0..2 {
        let delay = Duration::from_millis(rng.random_range(500..4000));
        let args = ["--out", "k/ds", "--jobs", "2", "--resume", "--no-stats"];
        assert!(
            kill_after(p, &args, "preparing synthetic scene", delay),
            "the scene finished before the kill"
        );
        // The killed run's scene is in its temporary folder, never in the cache's scenes.
        let scenes = p
            .join("k/ds/.snowkey/cache")
            .join(snowkey::VERSION)
            .join("scenes");
        for e in std::fs::read_dir(&scenes).into_iter().flatten().flatten() {
            assert!(e.path().join("events/left/events.h5").is_file());
        }
    }
    let (good, out, err) = run(p, &["--out", "k/ds", "--resume", "--no-stats"], &[]);
    assert!(good, "{err}");
    assert!(out.contains("removed temporaries of a killed run"), "{out}");
    assert_clean(&p.join("k/ds"));
    assert_same(&p.join("full/ds"), &p.join("k/ds"));
}

/// Slow: two shards start at once on one cold cache (they race on the scenes), a third
/// runs after them; every scene is made exactly once (the second shard waits on the
/// entry's lock) and the merged result is the single run's.
#[test]
#[ignore]
fn shards_racing_on_one_cache_all_succeed_with_the_same_bytes() {
    let d = setup(SYNTH);
    let p = d.path();
    ok(p, &["--out", "full/ds", "--jobs", "2", "--no-stats"]);
    let spawn = |i: usize| {
        let mut c = Command::new(assert_cmd::cargo::cargo_bin("snowkey"));
        c.current_dir(p)
            .args([
                "generate",
                "r.toml",
                "--jobs",
                "1",
                "--no-stats",
                "--cache",
                "cache",
            ])
            .args(["--out", &format!("s{i}/ds"), "--shard", &format!("{i}/3")])
            .stdout(Stdio::piped())
            .stderr(Stdio::null());
        c.spawn().unwrap()
    };
    let made = |stdout: &str| -> u64 {
        let l = stdout.lines().find(|l| l.starts_with("cache ")).unwrap();
        let s = l.split("scenes ").nth(1).unwrap();
        s.split(", ")
            .nth(1)
            .unwrap()
            .split(' ')
            .next()
            .unwrap()
            .parse()
            .unwrap()
    };
    let (a, b) = (spawn(0), spawn(1));
    let mut total = 0;
    for ch in [a, b] {
        let o = ch.wait_with_output().unwrap();
        assert!(o.status.success());
        total += made(&String::from_utf8_lossy(&o.stdout));
    }
    let o = spawn(2).wait_with_output().unwrap();
    assert!(o.status.success());
    let third = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(third.contains("scenes 1 reused, 0 made"), "{third}");
    assert_eq!(
        total, 2,
        "two scenes, each made once across the racing shards"
    );
    assert!(temporaries(&p.join("cache")).is_empty());
    let e = snowkey(
        p,
        &["merge", "m/ds", "s0/ds", "s1/ds", "s2/ds", "--no-stats"],
        &[],
    );
    assert!(e.0, "{}", e.2);
    assert_same(&p.join("full/ds"), &p.join("m/ds"));
}
