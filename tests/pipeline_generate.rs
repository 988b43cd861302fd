//! `snowkey generate` guarantees (spec/dataset.md): byte-identical output for any --jobs and
//! any sharding, atomic + resumable samples after a kill, isolated failures, and refusal of
//! an output folder holding another recipe's dataset.

use assert_cmd::Command;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn fixture_seq() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join(std::env::var("SNOWKEY_FIXTURES").unwrap_or_else(|_| "../shared/fixtures".into()))
        .join("dsec/zurich_synth_00_a")
}

const RECIPE: &str = r#"version = 1
name = "fixture"
seed = 3
[splits.train]
sequences = 2
frames_per_sequence = 2
[splits.test]
sequences = 1
frames_per_sequence = 2
[background]
source = "dsec"
root = "seqs"
[background.sequences]
train = ["zurich_synth_00_a"]
test = ["zurich_synth_00_b"]
[snow]
source = "simulated"
[snow.simulator]
clips = { train = 1, test = 1 }
width = 320
height = 240
duration_ms = 300
flakes = 40.0
[augment]
density = { choice = { values = [1, 2] } }
speed = { uniform = { min = 0.8, max = 1.2 } }
rotation_deg = { uniform = { min = -5.0, max = 5.0 } }
[depth]
source = "dsec-disparity"
"#;

/// A tempdir with the recipe and two DSEC-named symlinks to the fixture.
fn setup(text: &str) -> tempfile::TempDir {
    let d = tempfile::tempdir().unwrap();
    std::fs::create_dir(d.path().join("seqs")).unwrap();
    for n in ["zurich_synth_00_a", "zurich_synth_00_b"] {
        std::os::unix::fs::symlink(fixture_seq(), d.path().join("seqs").join(n)).unwrap();
    }
    std::fs::write(d.path().join("r.toml"), text).unwrap();
    d
}

/// Run `snowkey generate r.toml ARGS` in `dir` with extra env; (success, stdout, stderr).
fn run(dir: &Path, args: &[&str], env: &[(&str, &str)]) -> (bool, String, String) {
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
fn ok(dir: &Path, args: &[&str]) -> String {
    let (good, out, err) = run(dir, args, &[]);
    assert!(good, "generate {args:?} failed: {err}");
    out
}

/// Run and require failure; returns stderr.
fn fails(dir: &Path, args: &[&str], env: &[(&str, &str)]) -> String {
    let (good, _, err) = run(dir, args, env);
    assert!(!good, "generate {args:?} should fail");
    err
}

/// Every file under `root` (except the working state in `.snowkey/`) with its bytes.
fn tree(root: &Path) -> BTreeMap<String, Vec<u8>> {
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
fn assert_same(a: &Path, b: &Path) {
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

fn samples_in(root: &Path) -> usize {
    tree(root).keys().filter(|k| k.contains("/meta/")).count()
}

#[test]
fn jobs_1_and_2_and_two_shards_give_identical_datasets() {
    let d = setup(RECIPE);
    ok(d.path(), &["--out", "j1/ds", "--jobs", "1"]);
    ok(d.path(), &["--out", "j2/ds", "--jobs", "2"]);
    assert_eq!(samples_in(&d.path().join("j1/ds")), 6);
    assert_same(&d.path().join("j1/ds"), &d.path().join("j2/ds"));
    // Two shards in their own folders, copied together, then merged.
    ok(
        d.path(),
        &["--out", "s0/ds", "--shard", "0/2", "--jobs", "1"],
    );
    ok(
        d.path(),
        &["--out", "s1/ds", "--shard", "1/2", "--jobs", "2"],
    );
    let (t0, t1) = (tree(&d.path().join("s0/ds")), tree(&d.path().join("s1/ds")));
    let samples0: Vec<_> = t0.keys().filter(|k| k.contains("/meta/")).collect();
    let samples1: Vec<_> = t1.keys().filter(|k| k.contains("/meta/")).collect();
    assert!(!samples0.is_empty() && !samples1.is_empty());
    assert!(
        samples0.iter().all(|k| !samples1.contains(k)),
        "shards overlap"
    );
    let merged = d.path().join("merged/ds");
    for (src, t) in [("s0", &t0), ("s1", &t1)] {
        for (k, v) in t {
            let p = merged.join(k);
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            if let Ok(old) = std::fs::read(&p) {
                assert_eq!(&old, v, "{k} of {src} conflicts with the other shard");
            }
            std::fs::write(p, v).unwrap();
        }
    }
    ok(d.path(), &["--out", "merged/ds", "--merge-manifests"]);
    for f in ["manifest.shard-0-of-2.json", "manifest.shard-1-of-2.json"] {
        std::fs::remove_file(merged.join(f)).unwrap();
    }
    assert_same(&d.path().join("j1/ds"), &merged);
}

#[test]
fn killed_run_resumes_to_the_uninterrupted_result() {
    let d = setup(RECIPE);
    ok(d.path(), &["--out", "full/ds", "--jobs", "1"]);
    // Abort in the middle of committing the 4th sample, as a kill would.
    fails(
        d.path(),
        &["--out", "cut/ds", "--jobs", "1"],
        &[("SNOWKEY_CRASH_AT", "3")],
    );
    let cut = d.path().join("cut/ds");
    assert!(!cut.join("manifest.json").exists());
    let t = tree(&cut);
    let metas = t.keys().filter(|k| k.contains("/meta/")).count();
    assert_eq!(metas, 3, "three samples completed before the crash");
    // The crashed sample left files without meta: a partial sample, not counted as done.
    let images = t.keys().filter(|k| k.contains("/masked_images/")).count();
    assert!(
        images > metas,
        "the crash should leave a partial sample behind"
    );
    let out = ok(d.path(), &["--out", "cut/ds", "--resume", "--jobs", "2"]);
    assert!(out.contains("3 generated, 3 already complete"), "{out}");
    assert_same(&d.path().join("full/ds"), &cut);
    // Resuming a complete dataset does nothing and changes nothing.
    let out = ok(d.path(), &["--out", "cut/ds", "--resume"]);
    assert!(out.contains("0 generated, 6 already complete"), "{out}");
    assert_same(&d.path().join("full/ds"), &cut);
    // A tampered sample is regenerated by --resume.
    let victim = tree(&cut)
        .keys()
        .find(|k| k.contains("/gt_images/"))
        .unwrap()
        .clone();
    std::fs::write(cut.join(&victim), b"garbage").unwrap();
    let out = ok(d.path(), &["--out", "cut/ds", "--resume"]);
    assert!(out.contains("1 generated, 5 already complete"), "{out}");
    assert_same(&d.path().join("full/ds"), &cut);
}

#[test]
fn a_failing_sample_is_isolated_and_reported() {
    let d = setup(RECIPE);
    let env = [("SNOWKEY_FAIL_SAMPLE", "zurich_synth_00_b_s000/000002")];
    let err = fails(d.path(), &["--out", "f", "--jobs", "2", "--no-stats"], &env);
    assert!(
        err.contains("zurich_synth_00_b_s000/000002") && err.contains("injected failure"),
        "{err}"
    );
    let f = d.path().join("f");
    assert_eq!(samples_in(&f), 5, "the other samples completed");
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(f.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["failures"].as_array().unwrap().len(), 1);
    assert_eq!(m["samples"].as_array().unwrap().len(), 5);
    // --resume retries only the failed one; --keep-going exits 0 despite failures.
    let (good, _, _) = run(
        d.path(),
        &["--out", "f", "--resume", "--no-stats", "--keep-going"],
        &env,
    );
    assert!(good, "--keep-going exits 0 although the sample fails again");
    let out = ok(d.path(), &["--out", "f", "--resume", "--no-stats"]);
    assert!(out.contains("1 generated, 5 already complete"), "{out}");
}

#[test]
fn an_output_folder_of_another_recipe_is_refused_before_any_work() {
    let d = setup(RECIPE);
    ok(d.path(), &["--out", "o", "--no-stats"]);
    let other = RECIPE.replace("seed = 3", "seed = 4");
    std::fs::write(d.path().join("r.toml"), other).unwrap();
    let before = tree(&d.path().join("o"));
    let err = fails(d.path(), &["--out", "o"], &[]);
    assert!(
        err.contains("another recipe") && err.contains("--force"),
        "{err}"
    );
    assert!(before == tree(&d.path().join("o")), "nothing may change");
    // A folder with unrelated content is refused too.
    std::fs::create_dir(d.path().join("misc")).unwrap();
    std::fs::write(d.path().join("misc/notes.txt"), "mine").unwrap();
    let err = fails(d.path(), &["--out", "misc"], &[]);
    assert!(err.contains("holds no snowkey dataset"), "{err}");
    // --force replaces the old dataset.
    ok(
        d.path(),
        &["--out", "o", "--force", "--no-stats", "--jobs", "2"],
    );
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.path().join("o/manifest.json")).unwrap()).unwrap();
    assert_eq!(m["samples"].as_array().unwrap().len(), 6);
}

#[test]
fn dry_run_prints_the_plan_and_writes_nothing() {
    let d = setup(RECIPE);
    let out = ok(d.path(), &["--out", "dry", "--dry-run"]);
    assert!(
        out.contains("3 sequences, 6 samples") && out.contains("zurich_synth_00_a_s001"),
        "{out}"
    );
    assert!(!d.path().join("dry").exists());
}

#[test]
fn too_few_frames_fails_at_plan_time() {
    let d = setup(&RECIPE.replace(
        "frames_per_sequence = 2\n[splits.test]",
        "frames_per_sequence = 9\n[splits.test]",
    ));
    let err = fails(d.path(), &["--out", "x"], &[]);
    assert!(err.contains("has 5 frames"), "{err}");
    assert!(!d.path().join("x").exists(), "no output on a plan error");
}
