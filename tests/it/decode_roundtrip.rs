//! EVT 3.0 / EVT 2.0 / DAT writers: decoding their output gives back the same events.

use snowkey::io::prophesee::synth::{synthetic_stream, SynthOptions};
use snowkey::io::prophesee::{encode_evt3, EncodeError, Evt3Decoder, Evt3Encoder, Evt3Writer};
use snowkey::io::{create_sink, open_events, read_all, Format, OpenOptions};
use snowkey::{Events, SensorSize};

fn decode_evt3(bytes: &[u8], size: SensorSize, block: usize) -> Events {
    let h = snowkey::io::prophesee::RawHeader::parse(bytes).unwrap();
    let mut d = Evt3Decoder::new(size);
    let mut out = Events::new();
    // Feed in blocks of an even size so that state must carry across calls.
    for c in bytes[h.data_offset..].chunks(block) {
        d.decode(c, &mut out);
    }
    out
}

#[test]
fn evt3_write_then_decode_is_identical() {
    let size = SensorSize::new(1280, 720);
    for (seed, opts) in [
        (1, SynthOptions::default()),
        (
            2,
            SynthOptions {
                t0: 40_000_000_000, // ~11 h: many 2^24 µs rollovers before the first event
                gap_probability: 0.01,
                long_gap_us: 60_000_000, // gaps longer than the 16.8 s TIME_HIGH period
                ..Default::default()
            },
        ),
    ] {
        let ev = synthetic_stream(200_000, seed, &opts);
        let bytes = encode_evt3(&ev, size).unwrap();
        // Vectors make the stream smaller than one word per event.
        assert!(bytes.len() < ev.len() * 2, "{} bytes", bytes.len());
        let got = decode_evt3(&bytes, size, 4096);
        assert_eq!(got.len(), ev.len());
        assert!(got == ev, "seed {seed}: decoded events differ");
    }
}

#[test]
fn evt3_writer_streams_batches_like_one_call() {
    let size = SensorSize::new(640, 480);
    let opts = SynthOptions {
        size,
        ..Default::default()
    };
    let ev = synthetic_stream(50_000, 3, &opts);
    let mut w = Evt3Writer::new(Vec::new(), size).unwrap();
    for a in (0..ev.len()).step_by(777) {
        w.write(&ev.slice(a..(a + 777).min(ev.len()))).unwrap();
    }
    assert_eq!(w.count(), ev.len() as u64);
    let bytes = w.finish().unwrap();
    assert_eq!(decode_evt3(&bytes, size, 1 << 20), ev);
}

#[test]
fn evt3_encoder_rejects_bad_events() {
    let size = SensorSize::new(640, 480);
    let mut enc = Evt3Encoder::new(size).unwrap();
    let mut out = Vec::new();
    let ev = |x, y, t, p| Events::from_arrays(vec![x], vec![y], vec![t], vec![p]).unwrap();
    assert!(matches!(
        enc.encode(&ev(640, 0, 0, 0), &mut out),
        Err(EncodeError::Outside { .. })
    ));
    assert!(matches!(
        enc.encode(&ev(1, 1, -5, 0), &mut out),
        Err(EncodeError::NegativeTime { .. })
    ));
    assert!(matches!(
        enc.encode(&ev(1, 1, 5, 2), &mut out),
        Err(EncodeError::Polarity { .. })
    ));
    enc.encode(&ev(1, 1, 100, 1), &mut out).unwrap();
    assert!(matches!(
        enc.encode(&ev(1, 1, 99, 1), &mut out),
        Err(EncodeError::Unsorted { .. })
    ));
    assert!(Evt3Encoder::new(SensorSize::new(4096, 10)).is_err());
}

#[test]
fn file_sinks_round_trip_through_open_events() {
    let dir = tempfile::tempdir().unwrap();
    let size = SensorSize::new(640, 480);
    let opts = SynthOptions {
        size,
        t0: 123_456,
        ..Default::default()
    };
    let ev = synthetic_stream(30_000, 4, &opts);
    let mut written = 0;
    for (name, fmt) in [
        ("a.raw", Format::Evt3),
        ("b.raw", Format::Evt2),
        ("c.dat", Format::Dat),
        ("d.csv", Format::Csv),
        ("e.npy", Format::Npy),
        ("f.npz", Format::Npz),
        ("g.h5", Format::DsecH5),
        ("h.h5", Format::EvsnowH5),
    ] {
        let path = dir.path().join(name);
        let mut sink = create_sink(&path, Some(fmt), size).unwrap();
        for a in (0..ev.len()).step_by(10_000) {
            sink.write(&ev.slice(a..(a + 10_000).min(ev.len())))
                .unwrap();
        }
        sink.finish().unwrap();
        let (got, s) = read_all(&path, &OpenOptions::default()).unwrap();
        assert!(got == ev, "{name}: events differ after the round trip");
        if matches!(fmt, Format::Evt3 | Format::Evt2 | Format::Dat) {
            assert_eq!(s, Some(size), "{name}");
        }
        // Only the outputs so far remain: no temporary file beside them.
        written += 1;
        let n = std::fs::read_dir(dir.path()).unwrap().count();
        assert_eq!(n, written, "{name}: a temporary file was left behind");
    }
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.ends_with(".tmp")), "{names:?}");
    assert_eq!(names.len(), 8);
}

#[test]
fn dropped_sink_leaves_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.raw");
    {
        let mut sink = create_sink(&path, None, SensorSize::new(10, 10)).unwrap();
        let ev = Events::from_arrays(vec![1], vec![1], vec![1], vec![1]).unwrap();
        sink.write(&ev).unwrap();
    }
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    assert!(open_events(&path, &OpenOptions::default()).is_err());
}

/// HDF5 event files record no sensor size: a source's size grows to cover events beyond
/// the 640 x 480 default, so no event is ever outside the size it reports (fuzz finding).
#[test]
fn hdf5_sources_grow_their_size_to_fit_the_data() {
    let dir = tempfile::tempdir().unwrap();
    let ev = Events {
        x: vec![3, 639, 700],
        y: vec![0, 20344, 5],
        t: vec![10, 20, 30],
        p: vec![1, 0, 1],
    };
    for (name, fmt) in [("a.h5", Format::DsecH5), ("b.h5", Format::EvsnowH5)] {
        let path = dir.path().join(name);
        let opts = OpenOptions {
            format: Some(fmt),
            ..Default::default()
        };
        let mut sink = create_sink(&path, Some(fmt), SensorSize::new(640, 480)).unwrap();
        sink.write(&ev).unwrap();
        sink.finish().unwrap();
        let mut src = open_events(&path, &opts).unwrap();
        let mut got = Events::new();
        while let Some(b) = src.next_batch(2).unwrap() {
            got.extend_from(&b);
        }
        assert!(got == ev, "{name}");
        let size = src.sensor_size().unwrap();
        assert_eq!((size.width, size.height), (701, 20345), "{name}");
        assert!(got.validate_inside(size).is_ok(), "{name}");
    }
}

/// A coordinate of 65535 fits no `u16` sensor size: reading it is an error naming the
/// dataset, not an event outside the reported size (fuzz finding).
#[test]
fn hdf5_coordinate_65535_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let ev = Events {
        x: vec![3, 65535],
        y: vec![0, 5],
        t: vec![10, 20],
        p: vec![1, 0],
    };
    for (name, fmt, object) in [
        ("a.h5", Format::DsecH5, "events/x"),
        ("b.h5", Format::EvsnowH5, "`x`"),
    ] {
        let path = dir.path().join(name);
        let mut sink = create_sink(&path, Some(fmt), SensorSize::new(640, 480)).unwrap();
        sink.write(&ev).unwrap();
        sink.finish().unwrap();
        let opts = OpenOptions {
            format: Some(fmt),
            ..Default::default()
        };
        let e = read_all(&path, &opts).unwrap_err().to_string();
        assert!(e.contains(object) && e.contains("65535"), "{name}: {e}");
    }
}
