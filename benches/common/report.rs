//! Criterion with its HTML report and plots on any machine. Criterion draws its plots
//! through plotters, which in this build has no system-font backend (only `ab_glyph`,
//! enabled by snowkey's own plots): it knows only the fonts registered with it, so the
//! first plot panicked with `FontUnavailable`, installed fonts or not (issue 20). Register
//! snowkey's bundled DejaVu as `sans-serif` first.
//!
//! `SNOWKEY_BENCH_SCALE` (default 1; `make bench-smoke` sets 0.05) scales every bench's
//! inputs for quick runs: a scale below 1 is a smoke run, in which the groups also leave
//! sample size and measurement time to the command line and the extra CPU-time summaries
//! run briefly. Every bench still goes through criterion's analysis and reports.

#![allow(dead_code)]

use criterion::measurement::Measurement;
use criterion::{BenchmarkGroup, Criterion};
use std::time::Duration;

/// `Criterion::default()` once the bundled font is registered.
pub fn criterion() -> Criterion {
    snowkey::stats::plots::ensure_font().expect("registering the bundled DejaVu font");
    Criterion::default()
}

/// `SNOWKEY_BENCH_SCALE`, in (0, 1]; 1 when unset. Anything else is refused (a typo must
/// not silently run the full benches in CI, nor a scale above 1 change their meaning).
pub fn scale() -> f64 {
    match std::env::var("SNOWKEY_BENCH_SCALE") {
        Err(_) => 1.0,
        Ok(s) => match s.parse::<f64>() {
            Ok(v) if v > 0.0 && v <= 1.0 => v,
            _ => panic!("SNOWKEY_BENCH_SCALE={s:?}: expected a number in (0, 1]"),
        },
    }
}

/// A smoke run (`SNOWKEY_BENCH_SCALE` below 1).
pub fn smoke() -> bool {
    scale() < 1.0
}

/// `n` scaled by [`scale`], at least `min` (and never more than `n`).
pub fn scaled(n: usize, min: usize) -> usize {
    ((n as f64 * scale()) as usize).max(min.min(n))
}

/// The group's sample size and measurement time for a full run; in a smoke run they stay
/// the command line's (`--sample-size`, `--measurement-time`), which group settings would
/// otherwise override.
pub fn full_run<M: Measurement>(g: &mut BenchmarkGroup<'_, M>, samples: usize, secs: u64) {
    if !smoke() {
        g.sample_size(samples)
            .measurement_time(Duration::from_secs(secs));
    }
}

/// The `snowkey` binary of the same build: `target/<profile>/snowkey`, next to the `deps/`
/// folder this bench runs from (the benches are a crate of their own, so Cargo does not
/// build the root package's binary for them; `make bench` and `make bench-smoke` do).
pub fn snowkey_bin() -> std::path::PathBuf {
    let exe = std::env::current_exe().expect("the bench's own path");
    let bin = exe
        .parent()
        .and_then(|deps| deps.parent())
        .map(|profile| profile.join("snowkey"))
        .expect("the bench runs from target/<profile>/deps");
    assert!(
        bin.is_file(),
        "{}: missing; build it first (`cargo build --release --bin snowkey`, as `make bench` does)",
        bin.display()
    );
    bin
}
