//! Helpers of the `generate` tests: a fixture recipe over the shared DSEC fixture, running
//! the binary, and comparing output trees byte for byte.
#![allow(dead_code)]

use assert_cmd::Command;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The shared DSEC fixture: `SNOWKEY_FIXTURES`, else `../shared/fixtures` next to the
/// repository, else two levels up (a worktree under `wt/`), as the Makefile looks.
pub fn fixture_seq() -> PathBuf {
    let repo = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let mut roots: Vec<PathBuf> = std::env::var("SNOWKEY_FIXTURES")
        .map(|v| vec![repo.join(v)])
        .unwrap_or_default();
    roots.extend([
        repo.join("../shared/fixtures"),
        repo.join("../../shared/fixtures"),
    ]);
    roots
        .iter()
        .map(|r| r.join("dsec/zurich_synth_00_a"))
        .find(|p| p.is_dir())
        .unwrap_or_else(|| panic!("DSEC fixture not found under {roots:?}; set SNOWKEY_FIXTURES"))
}

/// The fixture recipe (tests/data/fixture_recipe.toml, shared with the Python suite's
/// `conftest.fixture_recipe`): the DSEC fixture as train and test background, simulated
/// snow, disparity depth, 6 samples.
pub const RECIPE: &str = include_str!("../../data/fixture_recipe.toml");

/// The demo's path on a tiny recipe: synthetic backgrounds (the scene generator, one
/// 1-frame scene per split at 100 Hz: a few seconds), `[lighting] mode = "night"` followed
/// by the scenes (`lighting = "lighting"`), known depth; [`RECIPE`]'s simulated snow.
pub fn synthetic_night_recipe() -> String {
    let snow = &RECIPE[RECIPE.find("[snow]").unwrap()..RECIPE.find("[augment]").unwrap()];
    format!(
        r#"version = 1
name = "synthetic-night"
seed = 5
[splits.train]
sequences = 1
frames_per_sequence = 1
[splits.test]
sequences = 1
frames_per_sequence = 1
[background]
source = "synthetic"
[background.synthetic]
scenes = {{ train = 1, test = 1 }}
frames = 1
fps = 100.0
exposure_us = 5000
lighting = "lighting"
{snow}[haze]
A = {{ uniform = {{ min = 0.7, max = 1.0 }} }}
beta = {{ uniform = {{ min = 0.6, max = 1.8 }} }}
z_far_m = 100.0
[lighting]
mode = "night"
night_A = {{ uniform = {{ min = 0.1, max = 0.3 }} }}
[depth]
source = "known"
"#
    )
}

/// A tempdir with the recipe and two DSEC-named symlinks to the fixture.
pub fn setup(text: &str) -> tempfile::TempDir {
    let d = tempfile::tempdir().unwrap();
    std::fs::create_dir(d.path().join("seqs")).unwrap();
    for n in ["zurich_synth_00_a", "zurich_synth_00_b"] {
        std::os::unix::fs::symlink(fixture_seq(), d.path().join("seqs").join(n)).unwrap();
    }
    std::fs::write(d.path().join("r.toml"), text).unwrap();
    d
}

/// `setup`, with the sequences of `copies` writable copies of the fixture instead of
/// symlinks (files the test may damage or remove).
pub fn setup_with_copies(text: &str, copies: &[&str]) -> tempfile::TempDir {
    let d = setup(text);
    for n in copies {
        let dst = d.path().join("seqs").join(n);
        std::fs::remove_file(&dst).unwrap();
        copy_tree(&fixture_seq(), &dst);
    }
    d
}

/// Copy the folder `from` to `to` (created), files writable.
pub fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let p = e.unwrap().path();
        let t = to.join(p.file_name().unwrap());
        if p.is_dir() {
            copy_tree(&p, &t);
        } else {
            std::fs::write(&t, std::fs::read(&p).unwrap()).unwrap();
        }
    }
}

/// Run `snowkey generate r.toml ARGS` in `dir` with extra env; (success, stdout, stderr).
pub fn run(dir: &Path, args: &[&str], env: &[(&str, &str)]) -> (bool, String, String) {
    let mut c = Command::cargo_bin("snowkey").unwrap();
    c.current_dir(dir).args(["generate", "r.toml"]).args(args);
    for (k, v) in env {
        c.env(k, v);
    }
    let o = c.output().unwrap();
    let s = |b: &[u8]| String::from_utf8_lossy(b).into_owned();
    (o.status.success(), s(&o.stdout), s(&o.stderr))
}

/// Run and require success; returns stdout.
pub fn ok(dir: &Path, args: &[&str]) -> String {
    let (good, out, err) = run(dir, args, &[]);
    assert!(good, "generate {args:?} failed: {err}");
    out
}

/// Run and require failure; returns stderr.
pub fn fails(dir: &Path, args: &[&str], env: &[(&str, &str)]) -> String {
    let (good, _, err) = run(dir, args, env);
    assert!(!good, "generate {args:?} should fail");
    err
}

/// Every file under `root` (except the working state in `.snowkey/`) with its bytes.
pub fn tree(root: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            let rel = p.strip_prefix(root).unwrap().to_string_lossy().into_owned();
            if rel.starts_with(".snowkey") {
                continue;
            }
            if p.is_dir() {
                stack.push(p);
            } else {
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

/// Byte-identical trees. The one allowed difference: `stats/` reports name the dataset
/// folder as it was given (`j1/ds` vs `j2/ds`), so there the given path is blanked first.
pub fn assert_same(a: &Path, b: &Path) {
    let norm = |root: &Path| {
        let mut t = tree(root);
        let given = root
            .strip_prefix(root.parent().unwrap().parent().unwrap())
            .unwrap();
        let given = given.to_string_lossy().into_owned();
        for (k, v) in t.iter_mut() {
            if k.starts_with("stats/") {
                if let Ok(text) = String::from_utf8(v.clone()) {
                    *v = text.replace(&given, "<dataset>").into_bytes();
                }
            }
        }
        t
    };
    let (ta, tb) = (norm(a), norm(b));
    let ka: Vec<_> = ta.keys().collect();
    let kb: Vec<_> = tb.keys().collect();
    assert_eq!(ka, kb, "file lists differ");
    for (k, v) in &ta {
        assert!(
            v == &tb[k],
            "{k} differs between {} and {}",
            a.display(),
            b.display()
        );
    }
}

pub fn samples_in(root: &Path) -> usize {
    tree(root).keys().filter(|k| k.contains("/meta/")).count()
}

/// The uninterrupted run of [`RECIPE`] (`generate r.toml --out full/ds --jobs 2`, stats
/// included) in a [`setup`] folder, generated once per test process under
/// `CARGO_TARGET_TMPDIR` and only read: the reference the jobs, shard, crash and kill tests
/// compare their runs to (any `--jobs` gives the same bytes, which those tests check).
/// Returns the dataset folder (`.../full/ds`, the depth [`assert_same`] expects).
pub fn reference_run() -> &'static Path {
    use std::sync::OnceLock;
    static MADE: OnceLock<PathBuf> = OnceLock::new();
    MADE.get_or_init(|| {
        let exe = std::env::current_exe().unwrap();
        let bin = exe.file_stem().unwrap().to_string_lossy().into_owned();
        let root = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("reference-{bin}"));
        if root.exists() {
            std::fs::remove_dir_all(&root).unwrap();
        }
        std::fs::create_dir_all(root.join("seqs")).unwrap();
        for n in ["zurich_synth_00_a", "zurich_synth_00_b"] {
            std::os::unix::fs::symlink(fixture_seq(), root.join("seqs").join(n)).unwrap();
        }
        std::fs::write(root.join("r.toml"), RECIPE).unwrap();
        ok(&root, &["--out", "full/ds", "--jobs", "2"]);
        root.join("full/ds")
    })
}

/// A sequence from `snowkey simulate scene` (3 frames, 20 ms event steps, no motion blur:
/// quick), generated once per test process under `CARGO_TARGET_TMPDIR`; `night`: `--night`.
pub fn scene(name: &str, night: bool, seed: u64) -> PathBuf {
    use std::sync::{Mutex, OnceLock};
    static MADE: OnceLock<Mutex<BTreeMap<String, PathBuf>>> = OnceLock::new();
    let mut made = MADE
        .get_or_init(Default::default)
        .lock()
        .unwrap_or_else(|e| e.into_inner());
    if let Some(p) = made.get(name) {
        return p.clone();
    }
    let exe = std::env::current_exe().unwrap();
    let bin = exe.file_stem().unwrap().to_string_lossy().into_owned();
    let root = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("scenes-{bin}"));
    std::fs::create_dir_all(&root).unwrap();
    let mut c = Command::cargo_bin("snowkey").unwrap();
    c.args(["simulate", "scene", "--out"]).arg(&root);
    c.args(["--name", name, "--frames", "3", "--dt-us", "20000"]);
    c.args([
        "--blur-samples",
        "1",
        "--seed",
        &seed.to_string(),
        "--force",
    ]);
    if night {
        c.arg("--night");
    }
    let o = c.output().unwrap();
    assert!(
        o.status.success(),
        "simulate scene {name}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let p = root.join(name);
    made.insert(name.to_string(), p.clone());
    p
}

/// `DIR/seqs/NAME`: a copy of a generated scene with the DSEC fixture's disparity maps
/// added, so that a recipe with `depth = "dsec-disparity"` can use it as a DSEC background.
pub fn add_scene_background(dir: &Path, scene: &Path, name: &str) {
    let dst = dir.join("seqs").join(name);
    copy_tree(scene, &dst);
    copy_tree(&fixture_seq().join("disparity"), &dst.join("disparity"));
}

/// The meta JSON of every sample under `root`, keyed by its path.
pub fn metas(root: &Path) -> BTreeMap<String, serde_json::Value> {
    tree(root)
        .into_iter()
        .filter(|(k, _)| k.contains("/meta/") && k.ends_with(".json"))
        .map(|(k, v)| (k, serde_json::from_slice(&v).unwrap()))
        .collect()
}

/// How a run started by [`run_until_killed`] ended.
#[derive(Debug)]
pub enum Ended {
    /// It exited by itself before the deadline (success or not).
    Exited(std::process::ExitStatus),
    /// SIGKILLed at the deadline; the last stderr line it had printed (its phase:
    /// `writing manifest`, `writing sequence files`, ...), if any.
    Killed(Option<String>),
}

/// Start `snowkey generate r.toml ARGS` in `dir` and SIGKILL it after `after` unless it
/// exits first. Shared by the kill tests (staging, samples, manifest, splits, stats, the
/// DSEC sequence step; scene preparation in the cluster tests).
pub fn run_until_killed(dir: &Path, args: &[&str], after: std::time::Duration) -> Ended {
    use std::io::BufRead;
    use std::sync::{Arc, Mutex};
    let mut child = std::process::Command::new(assert_cmd::cargo::cargo_bin("snowkey"))
        .current_dir(dir)
        .args(["generate", "r.toml"])
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let last = Arc::new(Mutex::new(None::<String>));
    let reader = {
        let last = last.clone();
        let err = child.stderr.take().unwrap();
        std::thread::spawn(move || {
            for line in std::io::BufReader::new(err).lines().map_while(Result::ok) {
                *last.lock().unwrap() = Some(line);
            }
        })
    };
    let deadline = std::time::Instant::now() + after;
    loop {
        if let Some(st) = child.try_wait().unwrap() {
            reader.join().unwrap();
            return Ended::Exited(st);
        }
        if std::time::Instant::now() >= deadline {
            let phase = last.lock().unwrap().clone();
            child.kill().unwrap(); // SIGKILL on Unix
            child.wait().unwrap();
            reader.join().unwrap();
            return Ended::Killed(phase);
        }
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
}

/// Kill `generate` at seeded random moments of its run, `rounds` times from an empty
/// folder and up to `kills_per_round` times per round (each later attempt with
/// `--resume`), then `--resume` to the end: each result must equal `full`, the output of an
/// uninterrupted run that took `full_time`. `base` holds the other arguments. Returns the
/// phases the kills hit (the last stderr line before each kill).
pub fn kill_and_resume_rounds(
    dir: &Path,
    full: &Path,
    full_time: std::time::Duration,
    base: &[&str],
    rounds: usize,
    kills_per_round: usize,
    seed: u64,
) -> Vec<String> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut phases = Vec::new();
    for round in 0..rounds {
        // Same depth as `full` (`x/ds`): stats/ name the folder as given.
        let out = format!("killed{round}/ds");
        for attempt in 0..kills_per_round {
            let mut args = vec!["--out", out.as_str()];
            if attempt > 0 {
                args.push("--resume");
            }
            args.extend_from_slice(base);
            let after = full_time.mul_f64(rng.random_range(0.02..1.05));
            match run_until_killed(dir, &args, after) {
                Ended::Exited(st) => {
                    assert!(st.success(), "round {round}: generate {args:?} failed");
                    break;
                }
                Ended::Killed(phase) => phases.push(format!(
                    "round {round} kill {attempt} at {:.0} ms: {}",
                    after.as_secs_f64() * 1e3,
                    phase.unwrap_or_else(|| "(nothing printed yet)".into())
                )),
            }
        }
        let mut args = vec!["--out", out.as_str(), "--resume"];
        args.extend_from_slice(base);
        ok(dir, &args);
        assert_same(full, &dir.join(&out));
    }
    phases
}

/// Scheduler variables a test clears so the host's environment cannot leak in.
pub const SCHEDULER_VARS: [&str; 8] = [
    "SLURM_JOB_ID",
    "SLURM_ARRAY_TASK_ID",
    "SLURM_ARRAY_TASK_MIN",
    "SLURM_ARRAY_TASK_MAX",
    "SLURM_ARRAY_TASK_STEP",
    "SLURM_ARRAY_TASK_COUNT",
    "JOB_COMPLETION_INDEX",
    "SNOWKEY_SHARD_COUNT",
];

/// Run `snowkey ARGS` (any subcommand) in `dir` with only `env` of the scheduler
/// variables set; (success, stdout, stderr).
pub fn snowkey(dir: &Path, args: &[&str], env: &[(&str, &str)]) -> (bool, String, String) {
    let mut c = Command::cargo_bin("snowkey").unwrap();
    c.current_dir(dir).args(args);
    for k in SCHEDULER_VARS {
        c.env_remove(k);
    }
    for (k, v) in env {
        c.env(k, v);
    }
    let o = c.output().unwrap();
    let s = |b: &[u8]| String::from_utf8_lossy(b).into_owned();
    (o.status.success(), s(&o.stdout), s(&o.stderr))
}

/// Every temporary of snowkey's atomic writers left under `root` (relative paths).
pub fn temporaries(root: &Path) -> Vec<String> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in rd.flatten() {
            let p = e.path();
            let name = e.file_name().to_string_lossy().into_owned();
            if snowkey::pipeline::cache::is_temporary(&name) {
                out.push(p.strip_prefix(root).unwrap().display().to_string());
            } else if p.is_dir() {
                stack.push(p);
            }
        }
    }
    out
}
