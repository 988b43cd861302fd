//! Helpers shared by the DSEC integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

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
