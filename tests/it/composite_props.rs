//! Property tests of the compositor (spec/compositing.md §4–§6).


use crate::composite_common::*;
use proptest::prelude::*;
use snowkey::composite::{
    composite, Blend, CompositeParams, Composited, Compositor, Frame, Polarity,
};
use snowkey::{Events, SensorSize};

const W: u16 = 5;
const H: u16 = 4;

/// Sorted stream from (dt, x, y, p) steps; dt = 0 gives equal timestamps.
fn stream() -> impl Strategy<Value = Events> {
    prop::collection::vec((0i64..400, 0..W, 0..H, 0u8..2), 0..150).prop_map(|v| {
        let mut t = -2000;
        let mut ev = Events::new();
        for (dt, x, y, p) in v {
            t += dt;
            ev.push(x, y, t, p);
        }
        ev
    })
}

fn params() -> impl Strategy<Value = CompositeParams> {
    (
        0.0..0.5f64,
        1i64..700,
        1i64..9000,
        0.0..=1.0f64,
        any::<bool>(),
        any::<bool>(),
        0i64..1500,
    )
        .prop_map(|(c, w, m, a, add, phys, r)| CompositeParams {
            contrast: c,
            overlap_window_us: w,
            max_occlusion_us: m,
            alpha: a,
            blend: if add { Blend::Additive } else { Blend::Over },
            polarity: if phys {
                Polarity::Physical
            } else {
                Polarity::Recorded
            },
            refractory_us: r,
            thinning: None,
        })
}

fn frame() -> impl Strategy<Value = Frame> {
    let n = (W as usize) * (H as usize);
    (
        prop::collection::vec(0.0..=1.0f64, n),
        prop::collection::vec(0.0..=1.0f64, n),
    )
        .prop_map(|(l, b)| Frame {
            size: SensorSize::new(W, H),
            luminance: l,
            brightness: b,
            keep_probability: None,
        })
}

/// Split `out` back into its sources (labels), checking the §6 order on the way.
fn check_order(out: &Composited) -> Result<(), TestCaseError> {
    for i in 1..out.len() {
        let (t0, t1) = (out.events.t[i - 1], out.events.t[i]);
        prop_assert!(t0 <= t1, "not sorted at {}", i);
        if t0 == t1 {
            prop_assert!(
                out.labels[i - 1] <= out.labels[i],
                "snow before background at {}",
                i
            );
        }
    }
    Ok(())
}

/// The kept events of one source, in output order.
fn of_label(out: &Composited, l: u8) -> Events {
    let mut e = Events::new();
    for i in 0..out.len() {
        if out.labels[i] == l {
            e.push(
                out.events.x[i],
                out.events.y[i],
                out.events.t[i],
                out.events.p[i],
            );
        }
    }
    e
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn overlap_rule_and_order(bg in stream(), snow in stream(), f in frame(), p in params()) {
        let out = composite(&bg, &snow, &f, &p).unwrap();
        check_order(&out)?;
        let size = f.size;
        let iv = all_intervals(&snow, size, p.overlap_window_us, p.max_occlusion_us);
        // Kept background = input minus exactly the events inside P(x, y), in input order.
        let mut expect = Events::new();
        for i in 0..bg.len() {
            let occluded = inside(&iv[size.index(bg.x[i], bg.y[i])], bg.t[i]);
            if !occluded {
                expect.push(bg.x[i], bg.y[i], bg.t[i], bg.p[i]);
            }
        }
        prop_assert_eq!(of_label(&out, 0), expect.clone());
        prop_assert_eq!(out.counts.background_kept as usize, expect.len());
        prop_assert_eq!(out.counts.background_dropped as usize, bg.len() - expect.len());
        // Kept snow passes the contrast rule (polarity as the option says).
        let ks = of_label(&out, 1);
        for i in 0..ks.len() {
            let px = size.index(ks.x[i], ks.y[i]);
            let (keep, _) = ref_keep_snow(f.luminance[px], f.brightness[px], &p);
            prop_assert!(keep, "kept snow at pixel {} fails the contrast rule", px);
        }
        prop_assert_eq!(
            (out.counts.snow_kept + out.counts.snow_dropped) as usize,
            snow.len()
        );
    }

    #[test]
    fn streaming_with_random_batches_equals_in_memory(
        bg in stream(), snow in stream(), f in frame(), p in params(),
        cuts in prop::collection::vec((1usize..40, 1usize..40, any::<bool>()), 1..60),
    ) {
        let want = composite(&bg, &snow, &f, &p).unwrap();
        let mut c = Compositor::new(&f, &p, 0).unwrap();
        let mut out = Composited::default();
        let (mut ib, mut is) = (0, 0);
        for (nb, ns, process) in cuts.iter().cycle().take(400) {
            if ib >= bg.len() && is >= snow.len() {
                break;
            }
            let nb = (*nb).min(bg.len() - ib);
            let ns = (*ns).min(snow.len() - is);
            c.push_snow(&snow.slice(is..is + ns)).unwrap();
            c.push_background(&bg.slice(ib..ib + nb)).unwrap();
            ib += nb;
            is += ns;
            if *process {
                c.process(&mut out);
            }
        }
        if ib < bg.len() {
            c.push_background(&bg.slice(ib..bg.len())).unwrap();
        }
        if is < snow.len() {
            c.push_snow(&snow.slice(is..snow.len())).unwrap();
        }
        c.finish(&mut out);
        prop_assert_eq!(out, want);
    }
}

#[test]
fn unsorted_batches_are_rejected() {
    let size = SensorSize::new(W, H);
    let f = Frame::uniform_brightness(size, vec![0.2; size.pixels()], 0.9);
    let mut c = Compositor::new(&f, &CompositeParams::default(), 0).unwrap();
    let a = Events::from_arrays(vec![0, 1], vec![0, 0], vec![10, 20], vec![1, 0]).unwrap();
    let b = Events::from_arrays(vec![0], vec![0], vec![15], vec![1]).unwrap();
    c.push_snow(&a).unwrap();
    let e = c.push_snow(&b).unwrap_err().to_string();
    assert!(
        e.contains("snow") && e.contains("index 2") || e.contains("event 2"),
        "{e}"
    );
    let out = Events::from_arrays(vec![9], vec![0], vec![0], vec![1]).unwrap();
    let e = c.push_background(&out).unwrap_err().to_string();
    assert!(e.contains("background") && e.contains("outside"), "{e}");
}

/// Snow batches are checked piece by piece (4096 events) as they are appended: a time that
/// goes back, or an event outside the sensor, at or around a piece boundary is reported
/// with its index in the whole snow stream, as a check of the whole batch would.
#[test]
fn snow_errors_name_the_global_index_at_piece_boundaries() {
    let size = SensorSize::new(W, H);
    let f = Frame::uniform_brightness(size, vec![0.2; size.pixels()], 0.9);
    let n = 3 * 4096 + 17;
    for bad in [4095usize, 4096, 4097, 8192, n - 1] {
        for what in ["time", "sensor"] {
            let mut c = Compositor::new(&f, &CompositeParams::default(), 0).unwrap();
            let mut x: Vec<u16> = (0..n).map(|i| (i % W as usize) as u16).collect();
            let mut t: Vec<i64> = (0..n as i64).map(|i| 100 + i).collect();
            if what == "time" {
                t[bad] = t[bad - 1] - 1;
            } else {
                x[bad] = W;
            }
            let ev = Events {
                x,
                y: vec![0; n],
                t,
                p: vec![1; n],
            };
            // A first batch of 5 events: the indices are global across batches.
            let first =
                Events::from_arrays(vec![0; 5], vec![0; 5], vec![0; 5], vec![1; 5]).unwrap();
            c.push_snow(&first).unwrap();
            let e = c.push_snow(&ev).unwrap_err().to_string();
            let want = format!("event {}", bad + 5);
            assert!(
                e.contains("snow") && e.contains(&want),
                "{what} at {bad}: {e}"
            );
        }
    }
}
