//! Snowfall from physics (`--snowfall`): the flake population against the closed forms of
//! Gunn & Marshall and Locatelli & Hobbs, image size and speed against `f D / z` and
//! `f v / z`, presets ordered, the occlusion estimate against the simulation, determinism.

use snowkey::simulate::snow::physics::{
    fall_speed_m_s, flake_diameter_mm, Physics, Preset, DM_MAX_MM, DM_MIN_MM,
};
use snowkey::simulate::snow::{expected_occlusion, flakes};
use snowkey::simulate::{simulate_snow_to_events, SnowParams};
use snowkey::{Micros, SensorSize};

fn params(ph: Physics, w: u16, h: u16, ms: i64, seed: u64) -> SnowParams {
    SnowParams {
        size: SensorSize::new(w, h),
        duration: Micros::from_ms(ms),
        seed,
        physics: Some(ph),
        ..SnowParams::default()
    }
}

/// `∫ g(Dm) N0 exp(-Λ Dm) dDm` over the truncated range, by Simpson's rule (independent of
/// the sampler).
fn integral(ph: &Physics, g: impl Fn(f64) -> f64) -> f64 {
    let n = 20_000;
    let h = (DM_MAX_MM - DM_MIN_MM) / n as f64;
    let f = |dm: f64| g(dm) * ph.n0() * (-ph.lambda() * dm).exp();
    let mut s = f(DM_MIN_MM) + f(DM_MAX_MM);
    for i in 1..n {
        let x = DM_MIN_MM + i as f64 * h;
        s += if i % 2 == 1 { 4.0 } else { 2.0 } * f(x);
    }
    s * h / 3.0
}

#[test]
fn number_density_is_the_integral_of_the_size_distribution() {
    for r in [0.3, 1.0, 4.0, 10.0] {
        let ph = Physics {
            rate_mm_h: r,
            ..Physics::default()
        };
        let want = integral(&ph, |_| 1.0);
        assert!(
            (ph.number_density() - want).abs() < 1e-6 * want,
            "rate {r}: {} vs {want}",
            ph.number_density()
        );
    }
}

#[test]
fn flakes_in_view_is_density_times_frustum() {
    let ph = Physics::default();
    let p = params(ph, 320, 240, 10, 1);
    let f = ph.focal(320);
    // The frustum by hand: a slab at z is (W z / f) x (H z / f) metres.
    let v = 320.0 * 240.0 / (f * f) * (ph.screen_m.powi(3) - ph.near_m.powi(3)) / 3.0;
    assert!((ph.frustum_m3(320, 240) - v).abs() < 1e-12);
    let eff = p.effective();
    assert!((eff.density - ph.number_density() * v).abs() < 1e-9);
    assert_eq!(eff.depth, (ph.near_m, ph.screen_m));
}

#[test]
fn image_size_and_speed_at_a_known_distance() {
    // A thin slab at z = 1.2 m: every flake is at that distance.
    let z = 1.2;
    let ph = Physics {
        rate_mm_h: 2.0,
        near_m: z - 1e-9,
        screen_m: z,
        speed_scatter: 0.0,
        ..Physics::default()
    };
    let p = params(ph, 640, 480, 10, 3).effective();
    let p = SnowParams {
        physics: Some(ph),
        ..p
    };
    let f = ph.focal(640);
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(9);
    let n = 100_000;
    let (mut size, mut speed) = (0.0, 0.0);
    for _ in 0..n {
        let fl = flakes::draw_flake(&mut rng, &p, false);
        assert!((fl.depth - z).abs() < 1e-6);
        let d_px = 2.0 * fl.radius_px();
        let (_, vy) = flakes::velocity(&fl, 0.0);
        // Each flake: its speed is the fall speed of its own size (no scatter here).
        let d_mm = d_px * fl.depth / f * 1e3;
        assert!((vy - f * fall_speed_m_s(d_mm) / fl.depth).abs() < 1e-6 * vy);
        size += d_px;
        speed += vy;
    }
    let nd = ph.number_density();
    let want_size = integral(&ph, |dm| f * flake_diameter_mm(dm) * 1e-3 / z) / nd;
    let want_speed = integral(&ph, |dm| f * fall_speed_m_s(flake_diameter_mm(dm)) / z) / nd;
    let (size, speed) = (size / n as f64, speed / n as f64);
    assert!(
        (size - want_size).abs() < 0.01 * want_size,
        "{size} vs {want_size}"
    );
    assert!(
        (speed - want_speed).abs() < 0.01 * want_speed,
        "{speed} vs {want_speed}"
    );
}

#[test]
fn distances_in_view_and_entering() {
    let ph = Physics::default();
    let p = params(ph, 320, 240, 10, 4);
    let p = SnowParams {
        physics: Some(ph),
        ..p.effective()
    };
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(5);
    let n = 100_000;
    let mean = |entering: bool, rng: &mut rand_chacha::ChaCha8Rng| {
        (0..n)
            .map(|_| flakes::draw_flake(rng, &p, entering).depth)
            .sum::<f64>()
            / n as f64
    };
    let (a, b) = (ph.near_m, ph.screen_m);
    // In view, pdf ∝ z²: mean 3/4 (b⁴ - a⁴) / (b³ - a³); entering, pdf ∝ z: 2/3 (b³ - a³) / (b² - a²).
    let in_view = 0.75 * (b.powi(4) - a.powi(4)) / (b.powi(3) - a.powi(3));
    let entering = 2.0 / 3.0 * (b.powi(3) - a.powi(3)) / (b * b - a * a);
    let (m0, m1) = (mean(false, &mut rng), mean(true, &mut rng));
    assert!((m0 - in_view).abs() < 0.005 * in_view, "{m0} vs {in_view}");
    assert!(
        (m1 - entering).abs() < 0.005 * entering,
        "{m1} vs {entering}"
    );
}

/// Fraction of pixels with a snow event in `[t0 - 500, t1 + 500]` (the presence rule's
/// overlap window only: a lower bound of the mask).
fn occluded(ev: &snowkey::Events, size: SensorSize, t0: i64, t1: i64) -> f64 {
    let mut hit = vec![false; size.pixels()];
    for i in 0..ev.len() {
        let t = ev.t[i];
        if t >= t0 - 500 && t <= t1 + 500 {
            hit[size.index(ev.x[i], ev.y[i])] = true;
        }
    }
    hit.iter().filter(|&&h| h).count() as f64 / hit.len() as f64
}

#[test]
fn heavier_presets_occlude_more_and_give_more_events() {
    let mut last = (0.0, 0usize, 0.0);
    for preset in Preset::ALL {
        let ph = Physics {
            screen_m: 1.2,
            ..Physics::preset(preset)
        };
        let p = params(ph, 160, 120, 60, 11);
        let ev = simulate_snow_to_events(&p).unwrap();
        let occ: f64 = (0..5)
            .map(|k| occluded(&ev, p.size, 10_000 + k * 10_000, 15_000 + k * 10_000))
            .sum::<f64>()
            / 5.0;
        let est = expected_occlusion(&p, Micros(5000), Micros(500));
        assert!(
            occ > last.0 && ev.len() > last.1 && est > last.2,
            "{preset:?}: occluded {occ}, events {}, estimate {est} after {last:?}",
            ev.len()
        );
        // The estimate is an estimate, but of the right size.
        assert!(
            occ > 0.5 * est && occ < 1.6 * est,
            "{preset:?}: measured {occ} vs estimate {est}"
        );
        last = (occ, ev.len(), est);
    }
}

#[test]
fn same_seed_same_events_other_seed_other_snow() {
    let ph = Physics::preset(Preset::Heavy);
    let a = simulate_snow_to_events(&params(ph, 96, 64, 40, 2)).unwrap();
    let b = simulate_snow_to_events(&params(ph, 96, 64, 40, 2)).unwrap();
    let c = simulate_snow_to_events(&params(ph, 96, 64, 40, 3)).unwrap();
    assert!(!a.is_empty());
    assert_eq!(a, b);
    assert_ne!(a, c);
}

#[test]
fn bad_physics_names_the_flag() {
    let bad = |ph: Physics| {
        params(ph, 64, 64, 10, 0)
            .validate()
            .unwrap_err()
            .to_string()
    };
    let d = Physics::default();
    assert!(bad(Physics {
        rate_mm_h: -1.0,
        ..d
    })
    .starts_with("--snowfall: invalid value -1"));
    assert!(bad(Physics { screen_m: 0.1, ..d }).starts_with("--screen-m: invalid value 0.1"));
    assert!(bad(Physics {
        aperture_mm: 250.0,
        ..d
    })
    .starts_with("--aperture-mm: invalid value 250"));
}

/// The demo's test split alone (the same snowfall, augmentation and exposures as
/// `recipes/demo.toml`): its occluded pixels sit in the paper's 13-22 % band, as the stats
/// report states it.
#[test]
fn demo_test_split_occlusion_is_in_the_papers_band() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("recipes/demo.toml")).unwrap();
    let start = text.find("[splits.train]").unwrap();
    let end = text.find("[splits.test]").unwrap();
    let test_only = |key: &str, text: &str| -> String {
        // `KEY = { train = N, test = M }` -> `KEY = { test = M }`
        let line = text
            .lines()
            .find(|l| l.starts_with(&format!("{key} = {{ train =")))
            .unwrap_or_else(|| panic!("the demo recipe has a `{key} = {{ train = .. }}` line"));
        let test = &line[line.find("test =").expect("a test count")..];
        text.replace(line, &format!("{key} = {{ {}", test))
    };
    let reduced = format!("{}{}", &text[..start], &text[end..]);
    let reduced = test_only("clips", &test_only("scenes", &reduced));
    assert!(reduced.contains("scenes = { test = 1 }") && reduced.contains("clips = { test = 2 }"));
    // The background scene 3 frames long instead of 6: its first frames, the ones the two
    // 2-frame sequences are cut from, are the same; the snow, the augmentation and the
    // exposures are the demo's (the same samples and median as with 6 frames: 15.0036 %,
    // 2 of 4 inside the band; the scene is the slow half of this test).
    let reduced = reduced.replace("\nframes = 6\n", "\nframes = 3\n");
    assert!(
        reduced.contains("\nframes = 3\n"),
        "the demo's scene has `frames = 6`"
    );
    let dir = tempfile::tempdir().unwrap();
    let recipe = dir.path().join("demo_test.toml");
    std::fs::write(&recipe, reduced).unwrap();
    let out = dir.path().join("out");
    let st = std::process::Command::new(env!("CARGO_BIN_EXE_snowkey"))
        .arg("generate")
        .arg(&recipe)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let stats: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("stats/stats.json")).unwrap()).unwrap();
    let band = &stats["occluded_bands"][0];
    assert_eq!(band["name"], "DSEC-Snow (paper)");
    let median = band["overall"]["median_pct"].as_f64().unwrap();
    assert!((13.0..=22.0).contains(&median), "median {median} %");
    assert_eq!(band["overall"]["samples"], 4);
    // Every sample records the snowfall its clip was simulated with.
    let mut metas = 0;
    for seq in std::fs::read_dir(out.join("test")).unwrap() {
        for e in std::fs::read_dir(seq.unwrap().path().join("meta")).unwrap() {
            let m: serde_json::Value =
                serde_json::from_slice(&std::fs::read(e.unwrap().path()).unwrap()).unwrap();
            let r = m["snow"]["snowfall_mm_h"].as_f64().unwrap();
            assert!((0.3..=4.0).contains(&r), "{r}");
            metas += 1;
        }
    }
    assert_eq!(metas, 4);
    let report = std::fs::read_to_string(out.join("stats/report.md")).unwrap();
    assert!(report.contains("DSEC-Snow (paper) band 13–22 %: median"));
}
