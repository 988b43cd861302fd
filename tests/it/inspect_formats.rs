//! `snowkey inspect` on non-HDF5 event files goes through the format dispatch.

use crate::dsec_common::{inspect_fails, inspect_json};
use std::path::PathBuf;

fn prophesee(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join(std::env::var("SNOWKEY_FIXTURES").unwrap_or_else(|_| "../shared/fixtures".into()))
        .join("prophesee")
        .join(name)
}

fn expected(name: &str) -> serde_json::Value {
    let p = prophesee(&format!("{name}.expected.json"));
    serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap()
}

#[test]
fn inspect_raw_fixtures_match_expected_figures() {
    for (name, w, h) in [("evk3_gen41_evt3", 1280, 720), ("fx3_gen3_evt2", 640, 480)] {
        let got = inspect_json(&prophesee(&format!("{name}.raw")));
        let exp = expected(name);
        for key in ["events", "t_first", "t_last"] {
            assert_eq!(got[key], exp[key], "{name}: {key}");
        }
        assert_eq!(got["width"], w);
        assert_eq!(got["height"], h);
    }
}

#[test]
fn inspect_unknown_file_fails_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("junk.bin");
    std::fs::write(&p, [0u8, 159, 146, 150, 1, 2, 3]).unwrap();
    inspect_fails(&p);
}
