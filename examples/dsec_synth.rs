//! Write a synthetic DSEC-layout `events.h5` with snowkey's streaming writer.
//!
//! `cargo run --release --example dsec_synth -- OUT.h5 EVENTS [RATE_HZ] [T_OFFSET] [--labels]`
//!
//! Event `i` (a formula numpy can recompute exactly, for the interop tests):
//! `h = splitmix64(i)` (`z = i * 0x9E3779B97F4A7C15; z = (z ^ z >> 30) * 0xBF58476D1CE4E5B9;
//! z = (z ^ z >> 27) * 0x94D049BB133111EB; h = z ^ z >> 31`, all mod 2^64), `x = (h >> 20) % 640`, `y = (h >> 40) % 480`,
//! `p = h >> 63`, `label = (h >> 10) & 1`, `t = T_OFFSET + 1234 + i * 1e6 / RATE_HZ`
//! (integer division). Used by `scripts/dsec_rss.sh`, the DSEC bench and
//! `py/tests/test_dsec_interop.py`.

use snowkey::io::dsec::{DsecWriteOptions, DsecWriter};
use snowkey::Events;

const BATCH: u64 = 1 << 16;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let labels = args.iter().any(|a| a == "--labels");
    let pos: Vec<&String> = args.iter().filter(|a| !a.starts_with("--")).collect();
    if pos.len() < 2 {
        return Err("usage: dsec_synth OUT.h5 EVENTS [RATE_HZ] [T_OFFSET] [--labels]".into());
    }
    let out = pos[0];
    let n: u64 = pos[1].parse()?;
    let rate: u64 = pos.get(2).map_or(Ok(1_500_000), |s| s.parse())?;
    let t_offset: i64 = pos.get(3).map_or(Ok(52_248_000_000), |s| s.parse())?;
    let opts = DsecWriteOptions {
        t_offset: Some(t_offset),
        with_label: labels,
        ..Default::default()
    };
    let mut w = DsecWriter::create(out, opts)?;
    let mut ev = Events::with_capacity(BATCH as usize);
    let mut lab = Vec::with_capacity(BATCH as usize);
    let mut i = 0u64;
    while i < n {
        ev.clear();
        lab.clear();
        for k in i..(i + BATCH).min(n) {
            let h = splitmix64(k);
            let t = t_offset + 1234 + (k as u128 * 1_000_000 / rate as u128) as i64;
            ev.push(
                ((h >> 20) % 640) as u16,
                ((h >> 40) % 480) as u16,
                t,
                (h >> 63) as u8,
            );
            lab.push(((h >> 10) & 1) as u8);
        }
        w.write(&ev, labels.then_some(&lab[..]))?;
        i = (i + BATCH).min(n);
    }
    w.finish()?;
    Ok(())
}

fn splitmix64(i: u64) -> u64 {
    let mut z = i.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}
