//! Property tests of the snow augmentation (spec/compositing.md §3).

use nalgebra::Vector3;
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use snowkey::augment::{
    apply, apply_layer, base_placement, place, place_into, placement, time_map, time_scale_f,
    AugmentBounds, Keep, LayerAugment, LayerMerge, Similarity, SnowAugment,
};
use snowkey::{Events, SensorSize};

const SRC: SensorSize = SensorSize::new(1280, 720);
const DST: SensorSize = SensorSize::new(640, 480);

fn sim() -> impl Strategy<Value = Similarity> {
    (-0.5..0.5f64, 0.7..1.4f64, -40.0..40.0f64, -40.0..40.0f64).prop_map(|(r, s, tx, ty)| {
        Similarity {
            rotation_rad: r,
            scale: s,
            tx,
            ty,
        }
    })
}

/// Up to `n` time-sorted events from `t0` on, consecutive times `0..max_dt` µs apart.
fn stream(max_dt: i64, n: usize, t0: i64) -> impl Strategy<Value = Events> {
    prop::collection::vec((0..max_dt, 0..SRC.width, 0..SRC.height, 0u8..2), 0..n).prop_map(
        move |v| {
            let mut t = t0;
            let mut ev = Events::new();
            for (dt, x, y, p) in v {
                t += dt;
                ev.push(x, y, t, p);
            }
            ev
        },
    )
}

fn source_stream() -> impl Strategy<Value = Events> {
    stream(300, 200, 0)
}

fn augment() -> impl Strategy<Value = SnowAugment> {
    (
        0.25..4.0f64,
        any::<bool>(),
        prop::collection::vec((0i64..20_000, sim()), 1..4),
    )
        .prop_map(|(speed, flip, l)| SnowAugment {
            speed,
            flip,
            layers: l
                .into_iter()
                .map(|(offset_us, jitter)| LayerAugment { offset_us, jitter })
                .collect(),
        })
}

/// Events with many equal times (dt of 0..3 µs), as in a dense snowfall.
fn dense_stream() -> impl Strategy<Value = Events> {
    stream(3, 400, 12_345)
}

proptest! {
    /// `apply_layer` is the per-event map of §3 (flip, placement, time map), event by event,
    /// whatever it shares between events (the time map of equal source times).
    #[test]
    fn apply_layer_is_the_per_event_map(ev in dense_stream(), aug in augment()) {
        for l in 0..aug.layers.len() {
            let got = apply_layer(&ev, SRC, DST, &aug, l, 1_000_000);
            let h = placement(SRC, DST, &aug.layers[l].jitter);
            let mut want = Events::new();
            for i in 0..ev.len() {
                let x = if aug.flip { SRC.width - 1 - ev.x[i] } else { ev.x[i] };
                if let Some((u, v)) = place(&h, x as f64, ev.y[i] as f64, DST) {
                    let t = time_map(ev.t[i], aug.layers[l].offset_us, aug.speed, 1_000_000);
                    want.push(u, v, t, ev.p[i]);
                }
            }
            prop_assert_eq!(got, want);
        }
    }

    /// `Keep::Off` appends exactly the non-ON events of the full placement, in order, and
    /// counts the events inside the target as `Keep::All` does (ONs included).
    #[test]
    fn placing_without_the_ons_drops_exactly_the_ons(ev in dense_stream(), aug in augment()) {
        for l in 0..aug.layers.len() {
            let all = apply_layer(&ev, SRC, DST, &aug, l, 1_000_000);
            let mut offs = Events::new();
            let inside =
                place_into(&ev, 0..ev.len(), SRC, DST, &aug, l, 1_000_000, Keep::Off, &mut offs);
            prop_assert_eq!(inside, all.len());
            let mut want = all.clone();
            want.retain_by_index(|i| all.p[i] != 1);
            prop_assert_eq!(offs, want);
        }
    }

    #[test]
    fn speed_then_inverse_is_identity_before_rounding(
        t in -1e12..1e12f64, o in -1e9..1e9f64, s in 0.01..100.0f64,
    ) {
        let u = time_scale_f(t, o, s);
        let back = time_scale_f(u, 0.0, 1.0 / s) + o;
        prop_assert!((back - t).abs() <= 1e-9 * t.abs().max(1.0) + 1e-6, "{} -> {}", t, back);
    }

    #[test]
    fn time_map_rounds_half_up_and_is_monotone(
        t in 0i64..1_000_000, d in 0i64..1000, o in 0i64..100_000, s in 0.1..10.0f64,
        seq in -1_000_000i64..1_000_000,
    ) {
        let a = time_map(t, o, s, seq);
        let v = (t - o) as f64 / s;
        prop_assert_eq!(a, seq + (v + 0.5).floor() as i64);
        prop_assert!(time_map(t + d, o, s, seq) >= a);
    }

    /// `s > 1` is faster snow (§3): the same events in a clip `s` times shorter, so the
    /// clip's duration is `D / s` up to the rounding of its two ends, each gap between
    /// events shrinks (or grows for `s < 1`) by the same factor, and no event is lost.
    #[test]
    fn speed_divides_the_clip_duration(
        ev in source_stream().prop_filter("a clip", |e| e.len() >= 2), s in 0.25..4.0f64,
        t_seq in -1_000_000i64..1_000_000,
    ) {
        let one = |speed| SnowAugment { speed, ..SnowAugment::identity() };
        let out = apply(&ev, SRC, SRC, &one(s), t_seq);
        prop_assert_eq!(out.len(), ev.len());
        let d = (ev.t[ev.len() - 1] - ev.t[0]) as f64;
        let got = (out.t[out.len() - 1] - out.t[0]) as f64;
        prop_assert!((got - d / s).abs() <= 1.0, "duration {} at speed {}: {}", d, s, got);
        if s > 1.0 && d * (1.0 - 1.0 / s) > 1.0 {
            prop_assert!(got < d, "faster snow must shorten the clip");
        }
        // Starts at T_seq + round(t_first / s) and keeps every event's place and polarity.
        prop_assert_eq!(out.t[0], t_seq + (ev.t[0] as f64 / s + 0.5).floor() as i64);
        let mut src: Vec<_> = (0..ev.len()).map(|i| (ev.x[i], ev.y[i], ev.p[i])).collect();
        let mut dst: Vec<_> = (0..out.len()).map(|i| (out.x[i], out.y[i], out.p[i])).collect();
        src.sort();
        dst.sort();
        prop_assert_eq!(src, dst);
    }

    /// A flip mirrors a streak (§3): a flake crossing the sensor with velocity (vx, vy) in
    /// px/ms crosses the flipped clip with (-vx, vy), measured by a least-squares fit of x
    /// and y against t, and each event lands on the mirrored column of the same row.
    #[test]
    fn flip_mirrors_the_streak_direction(
        vx in -2.0..2.0f64, vy in -1.0..1.0f64, x0 in 400.0..880.0f64, y0 in 200.0..520.0f64,
        n in 50usize..200,
    ) {
        let mut ev = Events::new();
        for i in 0..n {
            let t = (i as i64) * 997;
            let ms = t as f64 / 1000.0;
            ev.push((x0 + vx * ms).round() as u16, (y0 + vy * ms).round() as u16, t, (i % 2) as u8);
        }
        let flipped = SnowAugment { flip: true, ..SnowAugment::identity() };
        let out = apply(&ev, SRC, SRC, &flipped, 0);
        prop_assert_eq!(out.len(), n);
        let slope = |v: &[u16], t: &[i64]| {
            let m = t.len() as f64;
            let (mt, mv) = (
                t.iter().map(|&a| a as f64 / 1000.0).sum::<f64>() / m,
                v.iter().map(|&a| a as f64).sum::<f64>() / m,
            );
            let cov: f64 = t.iter().zip(v).map(|(&a, &b)| (a as f64 / 1000.0 - mt) * (b as f64 - mv)).sum();
            let var: f64 = t.iter().map(|&a| (a as f64 / 1000.0 - mt).powi(2)).sum();
            cov / var
        };
        // Rounding the source to whole pixels moves a fitted slope by at most
        // 0.5 sum|t - mean| / sum (t - mean)^2.
        let m = n as f64;
        let mt = ev.t.iter().map(|&a| a as f64 / 1000.0).sum::<f64>() / m;
        let tol = 0.5 * ev.t.iter().map(|&a| (a as f64 / 1000.0 - mt).abs()).sum::<f64>()
            / ev.t.iter().map(|&a| (a as f64 / 1000.0 - mt).powi(2)).sum::<f64>();
        let (sx, sy) = (slope(&out.x, &out.t), slope(&out.y, &out.t));
        prop_assert!((sx + vx).abs() <= tol, "x velocity {} after flipping {}", sx, vx);
        prop_assert!((sy - vy).abs() <= tol, "y velocity {} (was {})", sy, vy);
        if vx.abs() > 2.0 * tol {
            prop_assert!(sx.signum() == -vx.signum(), "the streak must turn round");
        }
        for i in 0..n {
            prop_assert_eq!(out.x[i], SRC.width - 1 - ev.x[i]);
            prop_assert_eq!((out.y[i], out.t[i]), (ev.y[i], ev.t[i]));
        }
    }

    #[test]
    fn placement_maps_corners_where_the_homography_says(j in sim()) {
        let h = placement(SRC, DST, &j);
        let (cxs, cys) = ((SRC.width as f64 - 1.0) / 2.0, (SRC.height as f64 - 1.0) / 2.0);
        let (cxt, cyt) = ((DST.width as f64 - 1.0) / 2.0, (DST.height as f64 - 1.0) / 2.0);
        let k = (640.0f64 / 1280.0).max(480.0 / 720.0);
        let (sn, cs) = j.rotation_rad.sin_cos();
        for (x, y) in [(0.0, 0.0), (1279.0, 0.0), (0.0, 719.0), (1279.0, 719.0), (cxs, cys)] {
            // Written out by hand: base fill-crop scale, then the similarity about the centre.
            let (bu, bv) = (k * (x - cxs) + cxt, k * (y - cys) + cyt);
            let (du, dv) = (bu - cxt, bv - cyt);
            let u = cxt + j.tx + j.scale * (cs * du - sn * dv);
            let v = cyt + j.ty + j.scale * (sn * du + cs * dv);
            let q = h * Vector3::new(x, y, 1.0);
            prop_assert!((q.x / q.z - u).abs() < 1e-9 && (q.y / q.z - v).abs() < 1e-9);
            let (ru, rv) = ((u + 0.5).floor(), (v + 0.5).floor());
            let inside = ru >= 0.0 && rv >= 0.0 && ru < 640.0 && rv < 480.0;
            let want = inside.then_some((ru as u16, rv as u16));
            prop_assert_eq!(place(&h, x, y, DST), want);
        }
    }

    #[test]
    fn layers_stream_in_batches_like_in_memory(
        ev in source_stream(), aug in augment(), cuts in prop::collection::vec(1usize..50, 1..20),
    ) {
        let want = apply(&ev, SRC, DST, &aug, 1_000_000);
        let k = aug.layers.len();
        let mut m = LayerMerge::new(k);
        let mut got = Events::new();
        let mut pos = vec![0usize; k];
        let mut c = cuts.iter().cycle();
        while pos.iter().any(|&p| p < ev.len()) {
            #[allow(clippy::needless_range_loop)]
            for l in 0..k {
                let n = (*c.next().unwrap()).min(ev.len() - pos[l]);
                let b = apply_layer(&ev.slice(pos[l]..pos[l] + n), SRC, DST, &aug, l, 1_000_000);
                m.push(l, &b);
                pos[l] += n;
                if pos[l] == ev.len() {
                    m.finish(l);
                }
            }
            got.extend_from(&m.pop_ready());
        }
        got.extend_from(&m.pop_ready());
        prop_assert_eq!(m.buffered(), 0);
        prop_assert_eq!(got, want);
    }
}

#[test]
fn base_placement_fills_the_target() {
    let b = base_placement(SRC, DST);
    // k = max(0.5, 0.667) = 2/3: the height fills, the width is cropped.
    let c = b * Vector3::new(639.5, 359.5, 1.0);
    assert!((c.x - 319.5).abs() < 1e-12 && (c.y - 239.5).abs() < 1e-12);
    let top = b * Vector3::new(639.5, 0.0, 1.0);
    let bottom = b * Vector3::new(639.5, 719.0, 1.0);
    assert!((bottom.y - top.y - 479.3333333333333).abs() < 1e-9);
}

#[test]
fn layers_merge_ties_by_layer_then_source_order() {
    // Two identical layers: every event appears twice, layer 0 first.
    let ev = Events::from_arrays(
        vec![10, 20, 30],
        vec![5, 5, 5],
        vec![0, 0, 7],
        vec![1, 0, 1],
    )
    .unwrap();
    let l = LayerAugment {
        offset_us: 0,
        jitter: Similarity::default(),
    };
    let aug = SnowAugment {
        speed: 1.0,
        flip: false,
        layers: vec![l, l],
    };
    let s = SensorSize::new(64, 48);
    let out = apply(&ev, s, s, &aug, 0);
    assert_eq!(out.t, vec![0, 0, 0, 0, 7, 7]);
    assert_eq!(out.x, vec![10, 20, 10, 20, 30, 30]);
}

#[test]
fn draw_is_seeded_and_serialisable() {
    let b = AugmentBounds {
        speed: (0.5, 2.0),
        flip_probability: 0.5,
        density: (1, 4),
        offset_us: (0, 1_000_000),
        rotation_deg: 10.0,
        scale: (0.9, 1.1),
        translate_px: 20.0,
    };
    let a = SnowAugment::draw(&b, &mut ChaCha8Rng::seed_from_u64(3)).unwrap();
    let a2 = SnowAugment::draw(&b, &mut ChaCha8Rng::seed_from_u64(3)).unwrap();
    assert_eq!(a, a2);
    assert!((1..=4).contains(&a.layers.len()));
    assert!(a.speed >= 0.5 && a.speed <= 2.0);
    for l in &a.layers {
        assert!(l.jitter.rotation_rad.abs() <= 10f64.to_radians());
        assert!(l.jitter.tx.abs() <= 20.0 && (0.9..=1.1).contains(&l.jitter.scale));
    }
    let json = serde_json::to_string(&a).unwrap();
    let back: SnowAugment = serde_json::from_str(&json).unwrap();
    // serde_json parses floats to within an ulp.
    assert_eq!((back.flip, back.layers.len()), (a.flip, a.layers.len()));
    assert!((back.speed - a.speed).abs() < 1e-12);
    for (l, m) in back.layers.iter().zip(&a.layers) {
        assert_eq!(l.offset_us, m.offset_us);
        assert!((l.jitter.tx - m.jitter.tx).abs() < 1e-9);
    }
    let bad = AugmentBounds {
        speed: (0.0, 1.0),
        ..Default::default()
    };
    let e = SnowAugment::draw(&bad, &mut ChaCha8Rng::seed_from_u64(3)).unwrap_err();
    assert!(e.to_string().contains("augment.speed"), "{e}");
}

#[test]
fn identity_augment_keeps_events_and_drops_outside() {
    let s = SensorSize::new(64, 48);
    let ev = Events::from_arrays(
        vec![0, 63, 70],
        vec![0, 47, 1],
        vec![1, 2, 3],
        vec![1, 0, 1],
    )
    .unwrap();
    let out = apply(&ev, s, s, &SnowAugment::identity(), 100);
    assert_eq!(out.x, vec![0, 63]);
    assert_eq!(out.t, vec![101, 102]);
    let flipped = SnowAugment {
        flip: true,
        ..SnowAugment::identity()
    };
    assert_eq!(apply(&ev, s, s, &flipped, 0).x, vec![63, 0]);
}
