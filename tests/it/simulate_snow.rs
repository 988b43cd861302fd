//! The snowfall simulator: determinism, streaming, and that the snow looks like snow.

use snowkey::simulate::{
    simulate_snow, simulate_snow_to_events, CameraParams, SimError, SnowParams,
};
use snowkey::{Events, Micros, SensorSize};

fn small(seed: u64) -> SnowParams {
    SnowParams {
        size: SensorSize::new(320, 240),
        duration: Micros(100_000),
        seed,
        density: 40.0,
        ..SnowParams::default()
    }
}

#[test]
fn same_seed_same_events_different_seed_different_events() {
    let a = simulate_snow_to_events(&small(1)).unwrap();
    assert!(a.len() > 10_000, "{}", a.len());
    assert_eq!(a, simulate_snow_to_events(&small(1)).unwrap());
    assert_ne!(a, simulate_snow_to_events(&small(2)).unwrap());
}

#[test]
fn output_is_sorted_inside_the_sensor_and_in_the_time_range() {
    let p = small(3);
    let e = simulate_snow_to_events(&p).unwrap();
    e.validate(p.size).unwrap();
    assert!(e.t[0] > p.start.0);
    assert!(*e.t.last().unwrap() <= (p.start + p.duration).0);
    let on = e.p.iter().filter(|&&v| v == 1).count() as f64 / e.len() as f64;
    assert!((0.3..0.7).contains(&on), "ON fraction {on}");
}

#[test]
fn batches_are_streamed_and_do_not_change_the_output() {
    let mut p = small(4);
    let whole = simulate_snow_to_events(&p).unwrap();
    for chunk in [1_000, 7_300, 1_000_000] {
        p.chunk = Micros(chunk);
        let mut batches: Vec<Events> = Vec::new();
        let summary = simulate_snow(&p, &mut |b| {
            batches.push(b);
            Ok(())
        })
        .unwrap();
        let mut joined = Events::new();
        for b in &batches {
            b.validate_sorted().unwrap();
            if let (Some(prev), Some(first)) = (joined.last_t(), b.first_t()) {
                assert!(prev <= first);
            }
            joined.extend_from(b);
        }
        assert_eq!(joined, whole, "chunk {chunk}");
        assert_eq!(summary.events, whole.len() as u64);
        assert_eq!(summary.on + summary.off, summary.events);
        if chunk == 1_000 {
            // 100 batches of at most 1 ms of events each.
            assert!(batches.len() > 50, "{}", batches.len());
            for b in &batches {
                assert!(b.last_t().unwrap().0 - b.first_t().unwrap().0 < 1_000);
            }
        }
    }
}

#[test]
fn a_sink_error_stops_the_run() {
    let mut calls = 0;
    let r = simulate_snow(&small(5), &mut |_| {
        calls += 1;
        Err(SimError::Sink("disk full".into()))
    });
    assert!(matches!(r, Err(SimError::Sink(_))));
    assert_eq!(calls, 1);
}

#[test]
fn invalid_parameters_name_their_flag() {
    let cases: Vec<(SnowParams, &str)> = vec![
        (
            SnowParams {
                density: -1.0,
                ..small(0)
            },
            "--density",
        ),
        (
            SnowParams {
                flake_size: (3.0, 1.0),
                ..small(0)
            },
            "--flake-size",
        ),
        (
            SnowParams {
                flake_size: (0.0, 1.0),
                ..small(0)
            },
            "--flake-size",
        ),
        (
            SnowParams {
                depth: (2.0, 1.0),
                ..small(0)
            },
            "--depth",
        ),
        (
            SnowParams {
                duration: Micros(-5),
                ..small(0)
            },
            "--duration-ms",
        ),
        (
            SnowParams {
                duration: Micros(0),
                ..small(0)
            },
            "--duration-ms",
        ),
        (
            SnowParams {
                step: Micros(0),
                ..small(0)
            },
            "--step-us",
        ),
        (
            SnowParams {
                size: SensorSize::new(0, 10),
                ..small(0)
            },
            "--width",
        ),
        (
            SnowParams {
                size: SensorSize::new(10, 0),
                ..small(0)
            },
            "--height",
        ),
        (
            SnowParams {
                speed: 0.0,
                ..small(0)
            },
            "--speed",
        ),
        (
            SnowParams {
                brightness: (0.5, 1.5),
                ..small(0)
            },
            "--brightness",
        ),
        (
            SnowParams {
                gust: f64::NAN,
                ..small(0)
            },
            "--gust",
        ),
        (
            SnowParams {
                camera: CameraParams {
                    refractory: Micros(-1),
                    ..CameraParams::default()
                },
                ..small(0)
            },
            "--refractory-us",
        ),
    ];
    for (p, flag) in cases {
        let e = simulate_snow_to_events(&p).err().unwrap().to_string();
        assert!(e.starts_with(flag), "{flag}: {e}");
    }
    // Zero density is valid: only sensor noise.
    let p = SnowParams {
        density: 0.0,
        ..small(0)
    };
    let e = simulate_snow_to_events(&p).unwrap();
    assert!(e.len() < 2_000, "{}", e.len());
}

#[test]
fn the_snowfall_is_steady_over_the_recording() {
    // Flakes start spread over the view and are replaced as they leave; the event rate of
    // the first and the last quarter of a recording agree.
    let p = SnowParams {
        size: SensorSize::new(240, 160),
        duration: Micros(2_000_000),
        density: 60.0,
        seed: 8,
        ..SnowParams::default()
    };
    let mut per_100ms = vec![0u64; 20];
    let summary = simulate_snow(&p, &mut |b| {
        for &t in &b.t {
            per_100ms[((t - 1) / 100_000) as usize] += 1;
        }
        Ok(())
    })
    .unwrap();
    assert!(summary.flakes_entered > 60, "{}", summary.flakes_entered);
    let first: u64 = per_100ms[..5].iter().sum();
    let last: u64 = per_100ms[15..].iter().sum();
    eprintln!("{per_100ms:?}");
    let ratio = last as f64 / first as f64;
    assert!((0.8..1.25).contains(&ratio), "last/first quarter {ratio}");
}
