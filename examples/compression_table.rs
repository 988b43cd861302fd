//! The compression table of `docs/performance.md`: write the same events with the DSEC
//! writer at each `--compression` choice and print speed and bytes per event.
//!
//! `cargo run --release --example compression_table -- EVENTS_FILE [MAX_EVENTS] [CHOICES]`
//!
//! EVENTS_FILE: any format snowkey reads (the first MAX_EVENTS, default 2e7, are kept in
//! memory). CHOICES: comma-separated `--compression` values (default: zstd:1..5, lz4,
//! none). Each choice is written twice, alternating, and the faster run is reported: wall
//! time and CPU time (user + system, all threads) of the write alone, file bytes per event.

use snowkey::io::dsec::{DsecWriteOptions, DsecWriter};
use snowkey::io::{open_events, Compression, OpenOptions};
use snowkey::Events;
use std::time::Instant;

fn cpu_seconds() -> f64 {
    // SAFETY: getrusage fills the struct it is given.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) };
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    tv(u.ru_utime) + tv(u.ru_stime)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let input = args
        .first()
        .ok_or("usage: compression_table EVENTS_FILE [MAX] [CHOICES]")?;
    let max: usize = args.get(1).map_or(Ok(20_000_000), |s| s.parse())?;
    let choices: Vec<Compression> = args
        .get(2)
        .map_or("zstd:1,zstd:2,zstd:3,zstd:5,lz4,none", |s| s.as_str())
        .split(',')
        .map(str::parse)
        .collect::<Result<_, _>>()?;
    let mut src = open_events(input.as_ref(), &OpenOptions::default())?;
    let mut ev = Events::new();
    while let Some(b) = src.next_batch(1 << 20)? {
        ev.extend_from(&b);
        if ev.len() >= max {
            break;
        }
    }
    let ev = ev.slice(0..ev.len().min(max));
    let dir = tempfile::tempdir_in(".")?;
    let threads = rayon::current_num_threads();
    println!(
        "{input}: {} events, {threads} threads\n\n| compression | M events/s (wall) | M events/s per CPU second | bytes/event |\n|---|---|---|---|",
        ev.len()
    );
    let mut best = vec![(f64::MAX, f64::MAX, 0u64); choices.len()];
    for _round in 0..2 {
        for (k, &c) in choices.iter().enumerate() {
            let p = dir.path().join("out.h5");
            let (w0, c0) = (Instant::now(), cpu_seconds());
            let opts = DsecWriteOptions {
                compression: c,
                ..Default::default()
            };
            let mut w = DsecWriter::create(&p, opts)?;
            for a in (0..ev.len()).step_by(1 << 20) {
                w.write(&ev.slice(a..(a + (1 << 20)).min(ev.len())), None)?;
            }
            w.finish()?;
            let (wall, cpu) = (w0.elapsed().as_secs_f64(), cpu_seconds() - c0);
            let bytes = std::fs::metadata(&p)?.len();
            let b = &mut best[k];
            *b = (b.0.min(wall), b.1.min(cpu), bytes);
        }
    }
    let n = ev.len().max(1) as f64;
    for (c, (wall, cpu, bytes)) in choices.iter().zip(best) {
        println!(
            "| {c} | {:.1} | {:.1} | {:.2} |",
            n / wall / 1e6,
            n / cpu / 1e6,
            bytes as f64 / n
        );
    }
    Ok(())
}
