//! A sample's memory follows a piece of output time, not its range (issue 20): `generate`
//! over a dense recorded snowfall (~1e5 events per ms, 640 x 480) composites a sample's
//! ~31 ms range in 1 ms pieces, so its peak RSS stays far below what holding the range's
//! events (placed snow, the compositor's copy, its output, the matte's copy: ~80 bytes
//! per event, ~250 MB here) would take.

use crate::pipeline_common::*;
use crate::rss_common::peak_rss_kb_in;
use std::ffi::OsStr;

use snowkey::io::{create_sink, Format};
use snowkey::{Events, SensorSize};
use std::path::Path;

const DENSE: &str = r#"version = 1
name = "dense"
seed = 5
[splits.train]
sequences = 1
frames_per_sequence = 1
[background]
source = "dsec"
root = "seqs"
[background.sequences]
train = ["zurich_synth_00_a"]
[snow]
source = "recordings"
[snow.recordings]
train = [{ path = "snow.h5", width = 640, height = 480 }]
[augment]
density = 1
speed = 1.0
[depth]
source = "dsec-disparity"
"#;

/// Events per µs of the recording, and its length (µs).
const PER_US: i64 = 100;
const LEN_US: i64 = 160_000;

/// A dense snowfall: every µs, `PER_US` events at scattered pixels, each pixel's events
/// alternating ON and OFF (so the matte's ON..OFF pairs form), written in 1 M batches.
fn write_dense(path: &Path) {
    let size = SensorSize::new(640, 480);
    let mut sink = create_sink(path, Some(Format::DsecH5), size).unwrap();
    let mut ev = Events::with_capacity(1 << 20);
    for t in 0..LEN_US {
        for k in 0..PER_US {
            let h = (t * PER_US + k).wrapping_mul(0x9E37_79B9_7F4A_7C15u64 as i64) as u64;
            let px = (h >> 20) % (640 * 480);
            ev.push(
                (px % 640) as u16,
                (px / 640) as u16,
                t,
                ((h >> 7) & 1) as u8,
            );
        }
        if ev.len() >= 1 << 20 {
            sink.write(&ev).unwrap();
            ev = Events::with_capacity(1 << 20);
        }
    }
    sink.write(&ev).unwrap();
    sink.finish().unwrap();
}

#[test]
fn a_dense_sample_peaks_far_below_its_range_of_events() {
    let d = setup(DENSE);
    write_dense(&d.path().join("snow.h5"));
    let args = [
        "generate",
        "r.toml",
        "--out",
        "o",
        "--no-stats",
        "--jobs",
        "1",
    ]
    .map(OsStr::new);
    let kb = peak_rss_kb_in(Some(d.path()), &args);
    let meta = metas(&d.path().join("o"));
    let m = meta.values().next().expect("one sample");
    let c = &m["counts"];
    let snow_window = c["snow_kept"].as_u64().unwrap() + c["snow_dropped"].as_u64().unwrap();
    // The range is the 10 ms window and 10 ms on each side: ~3x the window's snow.
    let range_events = 3 * snow_window;
    eprintln!("peak RSS {kb} kB; ~{range_events} snow events in the sample's range");
    assert!(range_events > 2_500_000, "{range_events}");
    assert!(
        kb < 200 * 1024,
        "peak RSS {kb} kB (holding the range's events would take ~{} kB)",
        range_events * 80 / 1024
    );
    if std::env::var_os("SNOWKEY_KEEP_TEST_DIR").is_some() {
        eprintln!("kept {}", d.keep().display());
    }
}
