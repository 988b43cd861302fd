//! The decoders reproduce the openeb-decoded fixtures exactly (all four arrays) and the
//! figures of their `.expected.json`.

use snowkey::io::{open_events, read_all, Format, OpenOptions};
use snowkey::{Events, SensorSize};
use std::path::PathBuf;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join(std::env::var("SNOWKEY_FIXTURES").unwrap_or_else(|_| "../shared/fixtures".into()))
        .join("prophesee")
        .join(name)
}

fn fixtures_dir_ok() -> bool {
    let p = fixture("");
    if !p.exists() {
        // The fixtures live beside the repository on the project machine.
        panic!("fixtures not found at {}", p.display());
    }
    true
}

fn expected(stem: &str) -> (Events, serde_json::Value) {
    let (npz, size) = read_all(
        &fixture(&format!("{stem}.expected.npz")),
        &OpenOptions::default(),
    )
    .expect("read expected npz with snowkey's npz reader");
    assert_eq!(size, None);
    let json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(fixture(&format!("{stem}.expected.json"))).unwrap(),
    )
    .unwrap();
    (npz, json)
}

fn check_figures(e: &Events, j: &serde_json::Value) {
    let n = |k: &str| j[k].as_i64().unwrap_or_else(|| panic!("{k}"));
    assert_eq!(e.len() as i64, n("events"));
    assert_eq!(e.x.iter().map(|&v| v as i64).sum::<i64>(), n("sum_x"));
    assert_eq!(e.y.iter().map(|&v| v as i64).sum::<i64>(), n("sum_y"));
    assert_eq!(e.t.iter().sum::<i64>(), n("sum_t"));
    assert_eq!(e.p.iter().map(|&v| v as i64).sum::<i64>(), n("sum_p"));
    assert_eq!(e.t[0], n("t_first"));
    assert_eq!(*e.t.last().unwrap(), n("t_last"));
    assert_eq!(*e.x.iter().max().unwrap() as i64, n("x_max"));
    assert_eq!(*e.y.iter().max().unwrap() as i64, n("y_max"));
    let mono = e.t.windows(2).all(|w| w[0] <= w[1]);
    assert_eq!(mono, j["monotonic"].as_bool().unwrap());
}

fn check(stem: &str, format: Format, size: SensorSize) {
    assert!(fixtures_dir_ok());
    let (want, json) = expected(stem);
    let raw = fixture(&format!("{stem}.raw"));
    // Streaming in odd-sized batches must give the same result as one read.
    let mut src = open_events(&raw, &OpenOptions::default()).unwrap();
    assert_eq!(src.sensor_size(), Some(size));
    let mut got = Events::new();
    while let Some(b) = src.next_batch(7919).unwrap() {
        assert!(b.len() <= 7919);
        got.extend_from(&b);
    }
    let report = src.report();
    assert_eq!(report.dropped_outside, 0);
    assert_eq!(report.truncated_bytes, 0);
    assert!(
        report.notes.iter().any(|n| n.contains("inferred")),
        "{report:?}"
    );
    assert_eq!(got.len(), want.len());
    for (i, ((a, b), name)) in [
        (got.x.clone(), want.x.clone()),
        (got.y.clone(), want.y.clone()),
    ]
    .into_iter()
    .zip(["x", "y"])
    .enumerate()
    {
        let _ = i;
        assert!(a == b, "{stem}: array {name} differs");
    }
    assert!(got.t == want.t, "{stem}: array t differs");
    assert!(got.p == want.p, "{stem}: array p differs");
    check_figures(&got, &json);
    let opts = OpenOptions {
        format: Some(format),
        ..Default::default()
    };
    let (again, s) = read_all(&raw, &opts).unwrap();
    assert_eq!(s, Some(size));
    assert_eq!(again, want);
}

#[test]
fn evt3_fixture_matches_openeb_decoding() {
    check("evk3_gen41_evt3", Format::Evt3, SensorSize::new(1280, 720));
}

#[test]
fn evt2_fixture_matches_openeb_decoding() {
    check("fx3_gen3_evt2", Format::Evt2, SensorSize::new(640, 480));
}
