//! Writes a fixture dataset to $SNOWKEY_FIXTURE_OUT when set (for Python tests and manual
//! runs); otherwise checks that building the fixture twice gives identical files.

use crate::stats_fixture;

#[test]
fn fixture_is_deterministic_and_can_be_exported() {
    if let Ok(out) = std::env::var("SNOWKEY_FIXTURE_OUT") {
        let n: usize = std::env::var("SNOWKEY_FIXTURE_N")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(2);
        let p = std::path::Path::new(&out);
        stats_fixture::build_evsnow(&p.join("evsnow"), n);
        stats_fixture::build_dsec_like(&p.join("dsec"), n);
        return;
    }
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    stats_fixture::build_evsnow(a.path(), 1);
    stats_fixture::build_evsnow(b.path(), 1);
    let rel = "train/seq_a/masked_images/000000.png";
    assert_eq!(
        std::fs::read(a.path().join(rel)).unwrap(),
        std::fs::read(b.path().join(rel)).unwrap()
    );
}
