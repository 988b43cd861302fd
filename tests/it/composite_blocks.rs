//! Streams longer than one merge block ([`BLOCK`] background events), and the reusable
//! entry point [`composite_into`]: identical to the slow reference and to [`composite`].

use crate::composite_common::*;
use rand::Rng;
use snowkey::composite::{
    composite, composite_into, CompositeError, CompositeParams, Composited, Compositor, BLOCK,
};
use snowkey::events::EventsError;
use snowkey::{Events, SensorSize};

/// Long random streams on a small sensor (dense snow, so the per-pixel interval lists of
/// the reference stay short enough): several blocks of background.
fn long_case(seed: u64) -> (Events, Events, snowkey::composite::Frame, CompositeParams) {
    let mut r = rng(seed);
    let size = SensorSize::new(r.random_range(2..9), r.random_range(2..7));
    let thinning = r.random_bool(0.3);
    let frame = random_frame(&mut r, size, thinning);
    let mut params = random_params(&mut r, thinning);
    params.max_occlusion_us = r.random_range(1..2_000);
    let span = 2_000_000;
    let n_bg = r.random_range(2 * BLOCK..4 * BLOCK);
    let bg = random_stream(&mut r, size, n_bg, span);
    let n_snow = r.random_range(1_000..6_000);
    let snow = random_stream(&mut r, size, n_snow, span);
    (bg, snow, frame, params)
}

#[test]
fn several_blocks_match_reference_and_streaming() {
    for seed in 0..6 {
        let (bg, snow, frame, params) = long_case(500 + seed);
        let got = composite(&bg, &snow, &frame, &params).unwrap();
        let (ev, labels, counts) = reference(&bg, &snow, &frame, &params);
        assert_eq!(got.counts, counts, "seed {seed}: counts");
        assert_eq!(got.labels, labels, "seed {seed}: labels");
        assert_eq!(got.events, ev, "seed {seed}: events");
        assert!(
            counts.background_dropped > 0,
            "seed {seed}: nothing occluded"
        );
        // Streaming in batches of 1,000..20,000 events gives the same output.
        let mut r = rng(seed);
        let mut c = Compositor::new(&frame, &params, 0).unwrap();
        let mut out = Composited::default();
        let (mut ib, mut is) = (0, 0);
        while ib < bg.len() || is < snow.len() {
            if is < snow.len() && (ib == bg.len() || r.random_bool(0.3)) {
                let k = r.random_range(1..=(snow.len() - is).min(2_000));
                c.push_snow(&snow.slice(is..is + k)).unwrap();
                is += k;
            } else {
                let k = r.random_range(1_000..=20_000).min(bg.len() - ib);
                c.push_background(&bg.slice(ib..ib + k)).unwrap();
                ib += k;
            }
            c.process(&mut out);
        }
        c.finish(&mut out);
        assert_eq!(out, got, "seed {seed}: streaming differs");
    }
}

#[test]
fn reused_compositor_gives_the_same_output() {
    let (bg, snow, frame, params) = long_case(77);
    let mut c = Compositor::new(&frame, &params, 0).unwrap();
    let mut out = Composited::default();
    // A first, different run leaves state behind that reset must clear.
    let half = snow.slice(0..snow.len() / 2);
    composite_into(&mut c, &bg.slice(0..BLOCK + 3), &half, &mut out).unwrap();
    let first = out.clone();
    assert_eq!(
        first,
        composite(&bg.slice(0..BLOCK + 3), &half, &frame, &params).unwrap()
    );
    composite_into(&mut c, &bg, &snow, &mut out).unwrap();
    assert_eq!(out, composite(&bg, &snow, &frame, &params).unwrap());
    composite_into(&mut c, &Events::new(), &Events::new(), &mut out).unwrap();
    assert!(out.is_empty());
    assert_eq!(out.counts, Default::default());
}

#[test]
fn errors_in_a_later_block_name_the_global_index() {
    let (mut bg, snow, frame, params) = long_case(3);
    let i = 2 * BLOCK + 17;
    bg.t[i] = bg.t[i - 1] - 1;
    match composite(&bg, &snow, &frame, &params) {
        Err(CompositeError::Stream {
            stream: "background",
            source: EventsError::Unsorted { index, .. },
        }) => assert_eq!(index, i),
        other => panic!("expected an unsorted error, got {other:?}"),
    }
    let (mut bg, snow, frame, params) = long_case(4);
    let j = BLOCK; // first event of the second block: checked against the first block's end
    bg.t[j] = bg.t[j - 1] - 1;
    assert!(matches!(
        composite(&bg, &snow, &frame, &params),
        Err(CompositeError::Stream {
            source: EventsError::Unsorted { index, .. },
            ..
        }) if index == j
    ));
    let (mut bg, snow, frame, params) = long_case(5);
    let k = 2 * BLOCK - 1; // last event of the second block
    bg.x[k] = frame.size.width;
    assert!(matches!(
        composite(&bg, &snow, &frame, &params),
        Err(CompositeError::Stream {
            source: EventsError::OutOfSensor { index, .. },
            ..
        }) if index == k
    ));
}

/// Streams spanning far more than 2^30 µs (the relative-time origin of the per-pixel
/// state moves several times), with gaps and extreme windows: identical to the reference.
#[test]
fn long_time_spans_match_reference() {
    for seed in 0..40 {
        let mut r = rng(9000 + seed);
        let size = SensorSize::new(r.random_range(1..4), r.random_range(1..3));
        let frame = random_frame(&mut r, size, false);
        let mut params = random_params(&mut r, false);
        if r.random_bool(0.5) {
            params.overlap_window_us = 1 << 29;
            params.max_occlusion_us = r.random_range(1..=1 << 29);
        }
        // Clusters of events around a few far-apart times (up to ~2^33 µs, with gaps).
        let mut stream = |n: usize| {
            let mut t: Vec<i64> = (0..n)
                .map(|_| r.random_range(0..8i64) * (1 << 30) + r.random_range(-3_000..3_000))
                .collect();
            t.sort();
            let mut ev = Events::with_capacity(n);
            for ti in t {
                let (x, y) = (
                    r.random_range(0..size.width),
                    r.random_range(0..size.height),
                );
                ev.push(x, y, ti, r.random_range(0..2));
            }
            ev
        };
        let bg = stream(300);
        let snow = stream(60);
        let got = composite(&bg, &snow, &frame, &params).unwrap();
        let (ev, labels, counts) = reference(&bg, &snow, &frame, &params);
        assert_eq!(got.counts, counts, "seed {seed}: counts");
        assert_eq!(got.labels, labels, "seed {seed}: labels");
        assert_eq!(got.events, ev, "seed {seed}: events");
    }
}

/// Non-temporal stores of the output times (used for large in-memory outputs) give the
/// same output as ordinary stores, on the streaming and the in-memory paths.
#[test]
fn streaming_stores_give_the_same_output() {
    for seed in 0..3 {
        let (bg, snow, frame, params) = long_case(700 + seed);
        let want = composite(&bg, &snow, &frame, &params).unwrap();
        for in_memory in [true, false] {
            let mut c = Compositor::new(&frame, &params, snow.len()).unwrap();
            c.set_streaming_stores(true);
            let mut out = Composited::default();
            c.push_snow(&snow).unwrap();
            if in_memory {
                c.finish_snow();
                c.run_background(&bg, true, &mut out).unwrap();
            } else {
                for k in (0..bg.len()).step_by(7_777) {
                    let b = bg.slice(k..(k + 7_777).min(bg.len()));
                    c.push_background(&b).unwrap();
                    c.process(&mut out);
                }
                c.finish_snow();
            }
            c.finish(&mut out);
            assert_eq!(out.events, want.events, "seed {seed} in_memory {in_memory}");
            assert_eq!(out.labels, want.labels, "seed {seed}");
            assert_eq!(out.counts, want.counts, "seed {seed}");
        }
    }
}
