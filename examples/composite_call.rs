//! The Rust side of the Python call-overhead figure (`scripts/python_bench.py`,
//! docs/performance.md): `snowkey::composite::composite` timed in-process on DSEC windows.
//!
//! `cargo run --release --example composite_call -- FILE.h5 BG_T0 BG_T1 SNOW_T0 SNOW_T1 REPS`
//! reads background events `[BG_T0, BG_T1)` and snow events `[SNOW_T0, SNOW_T1)` (shifted by
//! `BG_T0 - SNOW_T0`), composites them `REPS` times on a uniform luminance 0.3 and snow
//! brightness 0.8 with the default parameters (as `snowkey.composite`'s defaults) and prints
//! `events BG SNOW OUT median_us M min_us N`.

use snowkey::composite::{composite, CompositeParams, Frame};
use snowkey::io::dsec::DsecEventFile;
use snowkey::{Events, Micros};
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a: Vec<String> = std::env::args().skip(1).collect();
    if a.len() != 6 {
        return Err("usage: composite_call FILE.h5 BG_T0 BG_T1 SNOW_T0 SNOW_T1 REPS".into());
    }
    let n = |i: usize| -> Result<i64, Box<dyn std::error::Error>> {
        a[i].parse::<i64>()
            .map_err(|e| format!("argument {}: {e}", a[i]).into())
    };
    let (b0, b1, s0, s1, reps) = (n(1)?, n(2)?, n(3)?, n(4)?, n(5)?.max(1) as usize);
    let f = DsecEventFile::open(&a[0])?;
    let bg = f.read_window(Micros(b0), Micros(b1))?;
    let raw = f.read_window(Micros(s0), Micros(s1))?;
    let mut snow = Events::with_capacity(raw.len());
    for i in 0..raw.len() {
        snow.push(raw.x[i], raw.y[i], raw.t[i] - s0 + b0, raw.p[i]);
    }
    let size = f.sensor_size();
    let px = size.width as usize * size.height as usize;
    let frame = Frame::uniform_brightness(size, vec![0.3; px], 0.8);
    let params = CompositeParams::default();
    let mut times = Vec::with_capacity(reps);
    let mut out_len = 0;
    for _ in 0..reps {
        let t = Instant::now();
        let out = composite(&bg, &snow, &frame, &params)?;
        times.push(t.elapsed().as_secs_f64() * 1e6);
        out_len = out.events.len();
    }
    times.sort_by(|x, y| x.total_cmp(y));
    println!(
        "events {} {} {} median_us {:.1} min_us {:.1}",
        bg.len(),
        snow.len(),
        out_len,
        times[reps / 2],
        times[0]
    );
    Ok(())
}
