//! Inputs that go bad where only a sample can see it (docs/dataset.md, failure isolation):
//! a corrupt or vanished file found during `generate` fails that sample alone, with an
//! error naming the file; the output holds exactly the finished samples, byte for byte
//! those of a clean run; `--resume` after a repair gives the clean dataset. In the DSEC
//! layout, such a failure in a complete sequence removes its stale sequence files. And
//! `validate` refuses what `generate` refuses before any work.

use crate::pipeline_common::*;
use snowkey::dataset::dsec;
use std::path::Path;

/// Damage the bytes after the PNG signature and IHDR (the header still reads; decoding
/// the image data fails).
fn corrupt_png(p: &Path) {
    let mut b = std::fs::read(p).unwrap();
    let n = b.len();
    for v in &mut b[100..n - 20] {
        *v ^= 0x5a;
    }
    std::fs::remove_file(p).unwrap();
    std::fs::write(p, b).unwrap();
}

/// A file that vanished after the folder was listed: a name that leads nowhere.
fn vanish(p: &Path) {
    std::fs::remove_file(p).unwrap();
    std::os::unix::fs::symlink(p.with_extension("gone"), p).unwrap();
}

fn manifest(root: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(root.join("manifest.json")).unwrap()).unwrap()
}

#[test]
fn a_corrupt_or_vanished_input_fails_only_its_sample_and_names_the_file() {
    let clean = setup(RECIPE);
    ok(clean.path(), &["--out", "o", "--no-stats"]);
    let full = tree(&clean.path().join("o"));
    let d = setup_with_copies(RECIPE, &["zurich_synth_00_a", "zurich_synth_00_b"]);
    // Sample test/.../000002 reads disparity 000002 of `b`; train/..._s001/000004 reads
    // disparity 000004 of `a`. Both are listed (and counted) when the plan is made.
    let bad = d
        .path()
        .join("seqs/zurich_synth_00_b/disparity/image/000002.png");
    let gone = d
        .path()
        .join("seqs/zurich_synth_00_a/disparity/image/000004.png");
    corrupt_png(&bad);
    vanish(&gone);
    let err = fails(d.path(), &["--out", "o", "--no-stats", "--jobs", "2"], &[]);
    for (sample, file, cause) in [
        (
            "test/zurich_synth_00_b_s000/000002",
            "seqs/zurich_synth_00_b/disparity/image/000002.png",
            "decode",
        ),
        (
            "train/zurich_synth_00_a_s001/000004",
            "seqs/zurich_synth_00_a/disparity/image/000004.png",
            "No such file",
        ),
    ] {
        // `failed: SAMPLE: FILE: cause`: the cause starts with the file.
        let line = err
            .lines()
            .find(|l| l.contains(sample))
            .unwrap_or_else(|| panic!("{sample} not reported: {err}"));
        let msg = line.split_once(&format!("{sample}: ")).unwrap().1;
        assert!(
            msg.starts_with(file) && msg.contains(cause),
            "{sample}: {line}"
        );
    }
    assert!(err.contains("2 of 6 samples failed"), "{err}");
    let o = d.path().join("o");
    let m = manifest(&o);
    let mut failed: Vec<String> = m["failures"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            format!(
                "{}/{}",
                f["sequence"].as_str().unwrap(),
                f["name"].as_str().unwrap()
            )
        })
        .collect();
    failed.sort();
    assert_eq!(
        failed,
        [
            "zurich_synth_00_a_s001/000004",
            "zurich_synth_00_b_s000/000002"
        ]
    );
    // OUT holds the finished samples, byte for byte the clean run's, and nothing of the
    // failed ones (no partial file, no scratch).
    let got = tree(&o);
    for (k, v) in &got {
        if k == "manifest.json" {
            continue;
        }
        let of_failed = |seq: &str, name: &str| k.contains(seq) && k.contains(name);
        assert!(
            !of_failed("zurich_synth_00_b_s000/", "000002")
                && !of_failed("zurich_synth_00_a_s001/", "000004"),
            "a file of a failed sample: {k}"
        );
        assert!(full.get(k) == Some(v), "{k} differs from the clean run");
    }
    let finished: Vec<&String> = full
        .keys()
        .filter(|k| k.contains("/meta/"))
        .filter(|k| !k.ends_with("_b_s000/meta/000002.json"))
        .filter(|k| !k.ends_with("_a_s001/meta/000004.json"))
        .collect();
    assert_eq!(finished.len(), 4);
    for k in finished {
        assert!(got.contains_key(k), "finished sample {k} missing");
    }
    assert!(temporaries(&o).is_empty(), "{:?}", temporaries(&o));
    assert!(!o.join(".snowkey/tmp").join("shard-0-of-1").exists());
    // Repaired inputs: --resume completes the clean dataset.
    for p in [&bad, &gone] {
        std::fs::remove_file(p).unwrap();
        let rel = p.strip_prefix(d.path().join("seqs")).unwrap();
        let rel: std::path::PathBuf = rel.components().skip(1).collect();
        std::fs::copy(fixture_seq().join(rel), p).unwrap();
    }
    let out = ok(d.path(), &["--out", "o", "--no-stats", "--resume"]);
    assert!(out.contains("2 generated, 4 already complete"), "{out}");
    assert!(
        tree(&o) == full,
        "resumed dataset differs from the clean run"
    );
}

/// DSEC layout: the sequence `test/zurich_synth_00_b_s000` is complete (sequence files
/// written); one of its samples is damaged in OUT and its input goes bad, so the
/// regenerated sample fails for real: the sequence's stale files go, the others stay.
#[test]
fn a_bad_input_in_a_complete_dsec_sequence_removes_its_stale_sequence_files() {
    let text = format!("{RECIPE}[output]\nlayout = \"dsec\"\n");
    let d = setup_with_copies(&text, &["zurich_synth_00_b"]);
    ok(d.path(), &["--out", "f", "--no-stats"]);
    let f = d.path().join("f");
    let seq = f.join("test/zurich_synth_00_b_s000");
    for n in [dsec::EVENTS, dsec::TIMESTAMPS, dsec::RECORD] {
        assert!(seq.join(n).is_file(), "{n}");
    }
    let others: Vec<(std::path::PathBuf, Vec<u8>)> = ["s000", "s001"]
        .iter()
        .map(|s| {
            f.join(format!("train/zurich_synth_00_a_{s}"))
                .join(dsec::EVENTS)
        })
        .map(|p| (p.clone(), std::fs::read(&p).unwrap()))
        .collect();
    std::fs::write(seq.join("images/left/gt/000002.png"), b"damaged").unwrap();
    corrupt_png(
        &d.path()
            .join("seqs/zurich_synth_00_b/disparity/image/000002.png"),
    );
    let err = fails(d.path(), &["--out", "f", "--no-stats", "--resume"], &[]);
    assert!(
        err.contains("seqs/zurich_synth_00_b/disparity/image/000002.png: "),
        "{err}"
    );
    for n in [dsec::EVENTS, dsec::TIMESTAMPS, dsec::RECORD] {
        assert!(!seq.join(n).exists(), "stale {n} kept");
    }
    assert!(seq.join("meta/000001.json").is_file());
    for (p, bytes) in others {
        assert!(std::fs::read(&p).unwrap() == bytes, "{}", p.display());
    }
}

/// Bug: `validate` accepted a DSEC sequence whose `disparity/timestamps.txt` lists more
/// maps than `disparity/` holds (depth "dsec-disparity"), which `generate` then refused
/// when making its plan. Both refuse it now, naming the file, and `generate` writes nothing.
#[test]
fn validate_refuses_a_missing_disparity_map_as_generate_does() {
    let d = setup_with_copies(RECIPE, &["zurich_synth_00_b"]);
    std::fs::remove_file(
        d.path()
            .join("seqs/zurich_synth_00_b/disparity/image/000002.png"),
    )
    .unwrap();
    let ts = "seqs/zurich_synth_00_b/disparity/timestamps.txt";
    let (good, _, err) = snowkey(d.path(), &["validate", "r.toml"], &[]);
    assert!(!good, "validate accepted a missing disparity map");
    assert!(
        err.contains(ts) && err.contains("3 timestamps for 2 disparity maps"),
        "{err}"
    );
    let err = fails(d.path(), &["--out", "o"], &[]);
    assert!(
        err.contains(ts) && err.contains("3 timestamps for 2 disparity maps"),
        "{err}"
    );
    assert!(!d.path().join("o").exists());
}
