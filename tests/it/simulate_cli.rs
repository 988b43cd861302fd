//! `snowkey simulate snow` end to end: files written, read back identical to the library's
//! events, bad flags rejected with the flag's name and no output left behind.

use assert_cmd::Command;
use snowkey::io::dsec::DsecEventFile;
use snowkey::io::{create_sink, read_all, Format, OpenOptions};
use snowkey::simulate::{simulate_snow_to_events, SnowParams};
use snowkey::{Micros, SensorSize};

fn snowkey() -> Command {
    Command::cargo_bin("snowkey").unwrap()
}

const ARGS: [&str; 10] = [
    "--width",
    "320",
    "--height",
    "200",
    "--duration-ms",
    "40",
    "--seed",
    "7",
    "--density",
    "30",
];

fn params() -> SnowParams {
    SnowParams {
        size: SensorSize::new(320, 200),
        duration: Micros(40_000),
        seed: 7,
        density: 30.0,
        ..SnowParams::default()
    }
}

#[test]
fn snow_to_dsec_h5_reads_back_identical() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("snow.h5");
    let a = snowkey()
        .args(["simulate", "snow", "--out"])
        .arg(&out)
        .args(ARGS)
        .assert()
        .success();
    let stderr = String::from_utf8_lossy(&a.get_output().stderr).to_string();
    assert!(stderr.contains("events"), "{stderr}");
    let expected = simulate_snow_to_events(&params()).unwrap();
    let f = DsecEventFile::open(&out).unwrap();
    assert_eq!(f.len(), expected.len() as u64);
    let back = f.read_range(0, f.len()).unwrap();
    assert_eq!(back, expected);
    assert_eq!(f.t_offset(), 0);
}

#[test]
fn bad_flags_name_the_flag_and_leave_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bad.h5");
    for (flag, value) in [
        ("--density", "-2"),
        ("--flake-size", "4:1"),
        ("--duration-ms", "-10"),
        ("--duration-ms", "0"),
        ("--depth", "0:2"),
        ("--step-us", "0"),
        ("--width", "0"),
        ("--contrast-on", "0"),
    ] {
        let a = snowkey()
            .args(["simulate", "snow", "--out"])
            .arg(&out)
            .args([flag, value])
            .assert()
            .failure();
        let stderr = String::from_utf8_lossy(&a.get_output().stderr).to_string();
        assert!(stderr.contains(flag), "{flag} {value}: {stderr}");
    }
    for name in ["x.bin", "x"] {
        snowkey()
            .args(["simulate", "snow", "--out"])
            .arg(dir.path().join(name))
            .assert()
            .failure();
    }
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

#[test]
fn snow_to_evt3_raw_decodes_identical() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("snow.raw");
    snowkey()
        .args(["simulate", "snow", "--out"])
        .arg(&out)
        .args(ARGS)
        .assert()
        .success();
    let expected = simulate_snow_to_events(&params()).unwrap();
    let (back, size) = read_all(&out, &OpenOptions::default()).unwrap();
    assert_eq!(size, Some(SensorSize::new(320, 200)));
    assert_eq!(back.len(), expected.len());
    assert_eq!(back, expected);
}

#[test]
fn evt3_round_trip_across_the_24_bit_time_rollover_and_full_sensor() {
    // Start just before 2^24 µs so that the EVT3 TIME_HIGH counter wraps mid-recording.
    let p = SnowParams {
        start: Micros((1 << 24) - 60_000),
        duration: Micros(120_000),
        seed: 3,
        density: 60.0,
        ..SnowParams::default()
    };
    let expected = simulate_snow_to_events(&p).unwrap();
    assert!(expected.t[0] < 1 << 24 && *expected.t.last().unwrap() > 1 << 24);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("roll.raw");
    let mut sink = create_sink(&out, Some(Format::Evt3), p.size).unwrap();
    snowkey::simulate::simulate_snow(&p, &mut |b| Ok(sink.write(&b)?)).unwrap();
    sink.finish().unwrap();
    let (back, size) = read_all(&out, &OpenOptions::default()).unwrap();
    assert_eq!(size, Some(p.size));
    assert_eq!(back, expected);
}
