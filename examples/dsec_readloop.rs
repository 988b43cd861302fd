//! Read a DSEC file window by window (for `scripts/dsec_rss.sh` and profiling).
//!
//! `cargo run --release --example dsec_readloop -- FILE.h5 [WINDOW_MS]`: reads consecutive
//! `[t, t + WINDOW_MS)` windows over the whole file, checks they tile it, and prints the
//! event count, the sums of x, y, p, t and the elapsed time.

use snowkey::io::dsec::DsecEventFile;
use snowkey::Micros;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = args
        .first()
        .ok_or("usage: dsec_readloop FILE.h5 [WINDOW_MS]")?;
    let w_ms: i64 = args.get(1).map_or(Ok(50), |s| s.parse())?;
    let start = std::time::Instant::now();
    let f = DsecEventFile::open(path)?;
    let (Some(first), Some(last)) = (f.first_t(), f.last_t()) else {
        println!("events 0");
        return Ok(());
    };
    let (mut n, mut sx, mut sy, mut sp, mut st) = (0u64, 0u64, 0u64, 0u64, 0i128);
    let mut t0 = first.0;
    let mut windows = 0u64;
    while t0 <= last.0 {
        let ev = f.read_window(Micros(t0), Micros(t0 + w_ms * 1000))?;
        n += ev.len() as u64;
        sx += ev.x.iter().map(|&v| v as u64).sum::<u64>();
        sy += ev.y.iter().map(|&v| v as u64).sum::<u64>();
        sp += ev.p.iter().map(|&v| v as u64).sum::<u64>();
        st += ev.t.iter().map(|&v| v as i128).sum::<i128>();
        t0 += w_ms * 1000;
        windows += 1;
    }
    if n != f.len() {
        return Err(format!("windows hold {n} events, the file {}", f.len()).into());
    }
    let el = start.elapsed().as_secs_f64();
    println!(
        "events {n} windows {windows} sum_x {sx} sum_y {sy} sum_p {sp} sum_t {st} seconds {el:.3} \
         mev_per_s {:.2}",
        n as f64 / el / 1e6
    );
    Ok(())
}
