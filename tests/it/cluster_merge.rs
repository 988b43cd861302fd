//! Shards on a cluster: `--shard auto` from SLURM variables, one shared `--cache`, and
//! `snowkey merge` (hard links) giving the single run's bytes; bad input named.

use crate::pipeline_common::*;
use std::os::unix::fs::MetadataExt;
use std::path::Path;

fn slurm(id: usize) -> Vec<(&'static str, String)> {
    vec![
        ("SLURM_ARRAY_JOB_ID", "77".into()),
        ("SLURM_ARRAY_TASK_ID", (id + 1).to_string()),
        ("SLURM_ARRAY_TASK_MIN", "1".into()),
        ("SLURM_ARRAY_TASK_MAX", "3".into()),
        ("SLURM_ARRAY_TASK_STEP", "1".into()),
        ("SLURM_ARRAY_TASK_COUNT", "3".into()),
    ]
}

fn good(dir: &Path, args: &[&str], env: &[(&str, &str)]) -> String {
    let (ok, out, err) = snowkey(dir, args, env);
    assert!(ok, "snowkey {args:?} failed: {err}");
    out
}

fn bad(dir: &Path, args: &[&str], env: &[(&str, &str)]) -> String {
    let (ok, _, err) = snowkey(dir, args, env);
    assert!(!ok, "snowkey {args:?} should fail");
    err
}

#[test]
fn auto_shards_with_one_cache_merge_by_hard_links_into_the_single_run() {
    let d = setup(RECIPE);
    let p = d.path();
    good(
        p,
        &[
            "generate",
            "r.toml",
            "--out",
            "full/ds",
            "--jobs",
            "2",
            "--no-stats",
        ],
        &[],
    );
    for i in 0..3 {
        let env = slurm(i);
        let env: Vec<(&str, &str)> = env.iter().map(|(k, v)| (*k, v.as_str())).collect();
        let out = format!("s{i}/ds");
        let args = [
            "generate", "r.toml", "--out", &out, "--shard", "auto", "--cache", "cache", "--jobs",
            "2",
        ];
        let stdout = good(p, &args, &env);
        assert!(
            stdout.contains(&format!("shard {i}/3 (from SLURM_ARRAY_TASK_ID={}", i + 1)),
            "{stdout}"
        );
        let m = std::fs::read_to_string(p.join(&out).join(format!("manifest.shard-{i}-of-3.json")))
            .unwrap();
        assert!(m.contains("\"shard_from\": \"SLURM_ARRAY_TASK_ID="), "{m}");
        // The shared cache holds the clips: no `.snowkey/cache` in the shard folder.
        assert!(!p.join(&out).join(".snowkey/cache").exists());
    }
    // Two simulated clips (train, test) in the shared cache, whoever made them.
    let clips = std::fs::read_dir(p.join("cache").join(snowkey::VERSION).join("clips"))
        .unwrap()
        .count();
    assert_eq!(clips, 2);
    let shards = ["s0/ds", "s1/ds", "s2/ds"];
    let before: Vec<_> = shards.iter().map(|s| tree(&p.join(s))).collect();
    // Bad merges first: each names the problem, writes nothing, leaves the shards alone.
    let e = bad(p, &["merge", "m/ds", "s0/ds", "s2/ds"], &[]);
    assert!(e.contains("shards 1 of 3 are missing"), "{e}");
    let e = bad(
        p,
        &["merge", "m/ds", "s0/ds", "s1/ds", "s2/ds", "s1/ds"],
        &[],
    );
    assert!(e.contains("is also in"), "{e}");
    let e = bad(p, &["merge", "m/ds", "s0/ds", "nowhere"], &[]);
    assert!(e.contains("nowhere: is not a folder"), "{e}");
    let e = bad(p, &["merge", "m/ds", "s0/ds", "full/ds"], &[]);
    assert!(
        e.contains("full/ds: holds no manifest.shard-I-of-N.json"),
        "{e}"
    );
    // A shard of another recipe, and a shard of another count (shard 1's files with an
    // edited manifest).
    let edited = |dir: &str, name: &str, from: &str, to: &str| {
        let dst = p.join(dir);
        std::fs::create_dir_all(&dst).unwrap();
        std::fs::copy(p.join("s1/ds/recipe.toml"), dst.join("recipe.toml")).unwrap();
        let m = std::fs::read_to_string(p.join("s1/ds/manifest.shard-1-of-3.json")).unwrap();
        assert!(m.contains(from));
        std::fs::write(dst.join(name), m.replacen(from, to, 1)).unwrap();
    };
    let h = snowkey::recipe::load(&p.join("r.toml")).unwrap().hash;
    edited("o", "manifest.shard-1-of-3.json", &h, &"0".repeat(64));
    let e = bad(p, &["merge", "m/ds", "s0/ds", "o", "s2/ds"], &[]);
    assert!(
        e.contains("manifest.shard-1-of-3.json: is of another recipe"),
        "{e}"
    );
    edited(
        "h",
        "manifest.shard-1-of-2.json",
        "\"count\": 3",
        "\"count\": 2",
    );
    let e = bad(p, &["merge", "m/ds", "s0/ds", "h", "s1/ds", "s2/ds"], &[]);
    assert!(e.contains("shard count"), "{e}");
    // A destination that holds something.
    std::fs::create_dir_all(p.join("busy")).unwrap();
    std::fs::write(p.join("busy/x"), b"x").unwrap();
    let e = bad(p, &["merge", "busy", "s0/ds", "s1/ds", "s2/ds"], &[]);
    assert!(e.contains("busy: exists and is not empty"), "{e}");
    assert!(!p.join("m").exists(), "a failed merge wrote something");
    let after: Vec<_> = shards.iter().map(|s| tree(&p.join(s))).collect();
    assert!(before == after, "a failed merge touched the shards");

    let out = good(
        p,
        &["merge", "m/ds", "--no-stats", "s0/ds", "s1/ds", "s2/ds"],
        &[],
    );
    assert!(out.contains("merged 3 shards (6 samples)"), "{out}");
    assert!(out.contains("0 copied"), "{out}");
    assert_same(&p.join("full/ds"), &p.join("m/ds"));
    // Hard links: the sample files are the shards' inodes.
    let meta = tree(&p.join("m/ds"))
        .into_keys()
        .find(|k| k.contains("/meta/"))
        .unwrap();
    assert_eq!(
        std::fs::metadata(p.join("m/ds").join(&meta))
            .unwrap()
            .nlink(),
        2
    );
    let after: Vec<_> = shards.iter().map(|s| tree(&p.join(s))).collect();
    assert!(before == after, "merge changed a shard");
    // --move: renames, the merged bytes are the same.
    let out = good(
        p,
        &[
            "merge",
            "mv/ds",
            "--move",
            "--no-stats",
            "s0/ds",
            "s1/ds",
            "s2/ds",
        ],
        &[],
    );
    assert!(out.contains("moved"), "{out}");
    assert!(
        tree(&p.join("m/ds")) == tree(&p.join("mv/ds")),
        "--move gave other bytes"
    );
    assert_eq!(
        samples_in(&p.join("s1/ds")),
        0,
        "--move left files in the shard"
    );
}

#[test]
fn shard_auto_and_cache_refuse_bad_input_by_name() {
    let d = setup(RECIPE);
    let p = d.path();
    let gen = ["generate", "r.toml", "--out", "x", "--shard", "auto"];
    let e = bad(p, &gen, &[]);
    assert!(
        e.contains("SLURM_ARRAY_TASK_ID") && e.contains("JOB_COMPLETION_INDEX"),
        "{e}"
    );
    let e = bad(p, &gen, &[("SLURM_JOB_ID", "12")]);
    assert!(e.contains("SLURM job 12 is not a job array"), "{e}");
    let e = bad(p, &gen, &[("JOB_COMPLETION_INDEX", "2")]);
    assert!(e.contains("SNOWKEY_SHARD_COUNT"), "{e}");
    let e = bad(
        p,
        &["generate", "r.toml", "--out", "x", "--shard", "auto/2"],
        &[("JOB_COMPLETION_INDEX", "2")],
    );
    assert!(e.contains("JOB_COMPLETION_INDEX=2"), "{e}");
    let e = bad(
        p,
        &["generate", "r.toml", "--out", "x", "--shard", "4/4"],
        &[],
    );
    assert!(e.contains("need 0 <= I < N"), "{e}");
    assert!(!p.join("x").exists());
    // A cache of another format is refused, never read.
    std::fs::create_dir_all(p.join("old")).unwrap();
    std::fs::write(p.join("old/CACHE.json"), r#"{"snowkey_cache_format": 99}"#).unwrap();
    let e = bad(
        p,
        &["generate", "r.toml", "--out", "y", "--cache", "old"],
        &[],
    );
    assert!(
        e.contains("old: is a cache of another snowkey (cache format 99"),
        "{e}"
    );
    // A folder that is not a cache at all.
    std::fs::create_dir_all(p.join("stuff")).unwrap();
    std::fs::write(p.join("stuff/a.txt"), b"mine").unwrap();
    let e = bad(
        p,
        &["generate", "r.toml", "--out", "y", "--cache", "stuff"],
        &[],
    );
    assert!(
        e.contains("stuff: is not empty and has no CACHE.json"),
        "{e}"
    );
    assert_eq!(std::fs::read(p.join("stuff/a.txt")).unwrap(), b"mine");
    // Entries of another snowkey version sit in their own folder and are ignored.
    let other = p.join("c/0.0.0-other/clips");
    std::fs::create_dir_all(&other).unwrap();
    std::fs::write(p.join("c/CACHE.json"), r#"{"snowkey_cache_format": 1}"#).unwrap();
    good(
        p,
        &[
            "generate",
            "r.toml",
            "--out",
            "z",
            "--cache",
            "c",
            "--no-stats",
        ],
        &[],
    );
    assert_eq!(std::fs::read_dir(&other).unwrap().count(), 0);
    let out = good(
        p,
        &[
            "generate",
            "r.toml",
            "--out",
            "z2",
            "--cache",
            "c",
            "--no-stats",
        ],
        &[],
    );
    assert!(out.contains("snow clips 2 reused, 0 made"), "{out}");
}
