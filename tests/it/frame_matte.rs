//! The coverage matte is the compositor's presence code, encoded exactly as §5 says.

use snowkey::composite::presence::{covered_us, PresenceParams};
use snowkey::events::{Events, Micros, SensorSize};
use snowkey::render;

fn snow_events() -> Events {
    let mut e = Events::new();
    // A flake passing pixel (1, 0): ON at 1000, OFF at 4000; a lone event at (2, 1).
    e.push(1, 0, 1000, 1);
    e.push(2, 1, 2500, 1);
    e.push(1, 0, 4000, 0);
    e
}

#[test]
fn matte_equals_presence_coverage() {
    let size = SensorSize::new(4, 3);
    let snow = snow_events();
    let p = PresenceParams::default();
    let (t0, t1) = (Micros(0), Micros(6000));
    let m = render::coverage_matte(&snow, size, t0, t1, p).unwrap();
    let want = covered_us(&snow, size, t0, t1, p);
    assert_eq!(m.covered_us, want);
    let t = 6000u64;
    let enc: Vec<u16> = want
        .iter()
        .map(|&c| ((2 * c as u64 * 65535 + t) / (2 * t)) as u16)
        .collect();
    assert_eq!(m.to_u16(), enc);
    let mask: Vec<u8> = want.iter().map(|&c| if c > 0 { 255 } else { 0 }).collect();
    assert_eq!(m.mask(0.0), mask);
    // Independent values (§4): pixel (1, 0) is covered over [500, 4500] (ON..OFF plus
    // the +-500 µs windows), pixel (2, 1) over [2000, 3000].
    assert_eq!(m.covered_us[1], 4000);
    assert_eq!(m.covered_us[4 + 2], 1000);
    assert_eq!(m.covered_us.iter().filter(|&&c| c > 0).count(), 2);
    assert_eq!(m.to_u16()[1], ((2 * 4000 * 65535 + 6000) / 12000) as u16);
}

#[test]
fn empty_exposure_is_an_error() {
    let e = render::coverage_matte(
        &snow_events(),
        SensorSize::new(4, 3),
        Micros(10),
        Micros(10),
        PresenceParams::default(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("t1 > t0"), "{e}");
}

#[test]
fn slicing_to_the_exposure_is_exact() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    let size = SensorSize::new(6, 5);
    let mut e = Events::new();
    let mut t = 0i64;
    for _ in 0..20_000 {
        t += rng.random_range(0..40);
        e.push(
            rng.random_range(0..6),
            rng.random_range(0..5),
            t,
            rng.random_range(0..2),
        );
    }
    let p = PresenceParams {
        overlap_window: Micros(300),
        max_occlusion: Micros(2_000),
    };
    for (t0, t1) in [
        (100_000, 130_000),
        (0, 5),
        (t - 10, t + 3000),
        (250_000, 250_001),
    ] {
        let m = render::coverage_matte(&e, size, Micros(t0), Micros(t1), p).unwrap();
        assert_eq!(
            m.covered_us,
            covered_us(&e, size, Micros(t0), Micros(t1), p),
            "[{t0}, {t1}]"
        );
    }
}
