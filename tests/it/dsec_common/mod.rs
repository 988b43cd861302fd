//! Helpers shared by the DSEC integration tests.
#![allow(dead_code)]

use assert_cmd::Command;
use std::path::{Path, PathBuf};

/// `../shared/fixtures` next to the repository (or `SNOWKEY_FIXTURES`).
pub fn fixtures() -> PathBuf {
    if let Ok(p) = std::env::var("SNOWKEY_FIXTURES") {
        return PathBuf::from(p);
    }
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    for cand in [
        root.join("../shared/fixtures"),
        root.join("../../shared/fixtures"),
        PathBuf::from("/work/shared/fixtures"),
    ] {
        if cand.is_dir() {
            return cand.canonicalize().unwrap_or(cand);
        }
    }
    panic!("fixtures not found: set SNOWKEY_FIXTURES to the shared fixtures folder")
}

pub fn fixture_seq() -> PathBuf {
    fixtures().join("dsec/zurich_synth_00_a")
}

pub fn expected() -> serde_json::Value {
    let p = fixtures().join("dsec/zurich_synth_00_a.expected.json");
    serde_json::from_str(&std::fs::read_to_string(p).expect("expected json")).expect("json")
}

/// `snowkey inspect --json PATH`: success required; the one JSON object it prints.
pub fn inspect_json(path: &Path) -> serde_json::Value {
    let out = Command::cargo_bin("snowkey")
        .unwrap()
        .args(["inspect", "--json"])
        .arg(path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("one JSON object")
}

/// `snowkey inspect --json PATH` on bad input: exit code 1, nothing on stdout, no panic,
/// and (docs/cli.md, docs/dsec-io.md) an error that starts with the file; its stderr.
pub fn inspect_fails(path: &Path) -> String {
    let out = Command::cargo_bin("snowkey")
        .unwrap()
        .args(["inspect", "--json"])
        .arg(path)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(1), "stderr: {err}");
    assert!(out.stdout.is_empty(), "no partial output on stdout");
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        err.starts_with(&format!("error: {}", path.display())),
        "error starts with the file: {err}"
    );
    err
}
