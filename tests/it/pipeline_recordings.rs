//! Snow recordings are read by time range, never whole (spec/dataset.md "Bounded memory"):
//! the ranges a sample reads from a RAW (streaming decoder) or a DSEC `events.h5`
//! (`ms_to_idx`) are exactly the events a whole-file read would give in those ranges, and
//! a recipe over a RAW recording and over the same events as `events.h5` gives the same
//! samples.

use crate::pipeline_common::*;

use snowkey::io::{create_sink, read_all, Format, OpenOptions};
use snowkey::pipeline::clip::ClipEvents;
use snowkey::{Events, Micros, SensorSize};
use std::path::Path;

fn snowfall(ms: i64) -> Events {
    let p = snowkey::simulate::SnowParams {
        size: SensorSize::new(320, 240),
        duration: Micros(ms * 1000),
        density: 30.0,
        seed: 9,
        ..Default::default()
    };
    snowkey::simulate::simulate_snow_to_events(&p).unwrap()
}

fn write(path: &Path, format: Format, ev: &Events) {
    let mut s = create_sink(path, Some(format), SensorSize::new(320, 240)).unwrap();
    // Several batches, as a recorder would write them.
    for c in ev.t.chunks(7919).scan(0, |i, c| {
        let r = *i..*i + c.len();
        *i += c.len();
        Some(r)
    }) {
        s.write(&ev.slice(c)).unwrap();
    }
    s.finish().unwrap();
}

#[test]
fn ranges_of_raw_and_dsec_recordings_equal_a_whole_read() {
    let d = tempfile::tempdir().unwrap();
    let ev = snowfall(400);
    assert!(ev.len() > 20_000, "{} events", ev.len());
    for (name, f) in [("s.raw", Format::Evt3), ("s.h5", Format::DsecH5)] {
        let p = d.path().join(name);
        write(&p, f, &ev);
        let (whole, _) = read_all(&p, &OpenOptions::default()).unwrap();
        let first = whole.first_t().unwrap();
        // RAW declares its geometry; a DSEC file declares none (640 x 480 by default).
        let declared = if f == Format::Evt3 { 320 } else { 640 };
        let clip = ClipEvents::recording(&p, None, Some(Micros(5_000)), None).unwrap();
        assert_eq!(clip.size.width, declared);
        assert_eq!(clip.start, first + Micros(5_000));
        assert_eq!(clip.end, whole.last_t().unwrap() + Micros(1));
        let ranges = [
            (Micros(0), Micros(9_000)), // starts before the clip
            (first + Micros(120_000), first + Micros(131_500)),
            (first + Micros(40_000), first + Micros(90_001)), // out of order
            (first + Micros(300_000), first + Micros(300_000)), // empty
            (first + Micros(390_000), first + Micros(900_000)), // past the end
        ];
        let got = clip.read_ranges(&ranges).unwrap();
        for (&(a, b), g) in ranges.iter().zip(&got) {
            let want = whole.window(a.max(clip.start), b.min(clip.end));
            assert_eq!(g, &want, "{name}: range [{}, {})", a.0, b.0);
        }
        assert!(got[1].len() > 100 && got[4].len() > 100);
        // With end_ms given, only the first batch is decoded at open.
        let cut = ClipEvents::recording(&p, None, None, Some(Micros(100_000))).unwrap();
        assert_eq!((cut.start, cut.end), (first, first + Micros(100_000)));
    }
}

const RECORDED: &str = r#"version = 1
name = "recorded"
seed = 3
[splits.train]
sequences = 1
frames_per_sequence = 2
[splits.test]
sequences = 1
frames_per_sequence = 1
[background]
source = "dsec"
root = "seqs"
[background.sequences]
train = ["zurich_synth_00_a"]
test = ["zurich_synth_00_b"]
[snow]
source = "recordings"
[snow.recordings]
train = [{ path = "snow.EXT", end_ms = 300, width = 320, height = 240 }]
test = [{ path = "snow.EXT", start_ms = 300, width = 320, height = 240 }]
[augment]
density = { choice = { values = [2] } }
[depth]
source = "dsec-disparity"
"#;

#[test]
fn a_raw_and_an_h5_recording_of_the_same_snow_give_the_same_samples() {
    let d = setup(&RECORDED.replace("EXT", "raw"));
    let ev = snowfall(700);
    write(&d.path().join("snow.raw"), Format::Evt3, &ev);
    write(&d.path().join("snow.h5"), Format::DsecH5, &ev);
    ok(d.path(), &["--out", "raw", "--no-stats", "--jobs", "2"]);
    std::fs::write(d.path().join("r.toml"), RECORDED.replace("EXT", "h5")).unwrap();
    ok(d.path(), &["--out", "h5", "--no-stats", "--jobs", "1"]);
    let (a, b) = (tree(&d.path().join("raw")), tree(&d.path().join("h5")));
    let data: Vec<_> = a
        .keys()
        .filter(|k| k.ends_with(".png") || k.ends_with(".h5") || k.ends_with(".npy"))
        .collect();
    assert!(data.len() >= 3 * 5, "{data:?}");
    for k in data {
        assert!(
            a[k] == b[k],
            "{k} differs between the RAW and the h5 recording"
        );
    }
}
