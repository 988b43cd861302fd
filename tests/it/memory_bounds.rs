//! Bounded memory, measured (peak RSS of the child process): a DSEC `events.h5` far larger
//! than any window is read window by window (`inspect`, `composite`'s background), and the
//! compositor's look-ahead stays `max(w, m)` of snow however long the stream
//! (docs/cli.md, composite and inspect; docs/dsec-io.md). Each long input holds 6 times the
//! events of the short one; a whole read of it would be 12 M x 13 B = 156 MB. (composite
//! runs with `--batch 131072`: at the default 2^20 its batches alone take ~120 MB.)

use crate::rss_common::peak_rss_kb;
use snowkey::events::Events;
use snowkey::io::dsec::{DsecWriteOptions, DsecWriter};
use std::ffi::OsStr;
use std::path::{Path, PathBuf};

const W: u16 = 640;
const H: u16 = 480;

/// `n` events at `rate` per µs (times strictly sorted), pixels from a seeded LCG, written
/// to a DSEC `events.h5` in 1 M-event parts (the test itself stays small).
fn write_stream(p: &Path, n: usize, us_per_event: i64, seed: u64, t0: i64) -> PathBuf {
    let mut w = DsecWriter::create(p, DsecWriteOptions::default()).unwrap();
    let mut s = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    let mut t = t0;
    let mut left = n;
    while left > 0 {
        let k = left.min(1 << 20);
        let mut ev = Events::with_capacity(k);
        for _ in 0..k {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let r = s >> 33;
            t += us_per_event;
            ev.push(
                (r % W as u64) as u16,
                ((r / W as u64) % H as u64) as u16,
                t,
                ((r >> 20) & 1) as u8,
            );
        }
        w.write(&ev, None).unwrap();
        left -= k;
    }
    w.finish().unwrap();
    p.to_path_buf()
}

fn os(s: &str) -> &OsStr {
    OsStr::new(s)
}

#[test]
fn dsec_windows_and_the_composite_look_ahead_stay_bounded_on_long_streams() {
    let d = tempfile::tempdir().unwrap();
    let lum = d.path().join("lum.png");
    snowkey::io::images::write_grey8_raw(&lum, W as usize, H as usize, &vec![128; 640 * 480])
        .unwrap();
    // Background: 1 event/µs; snow: one every 2 µs over the same span.
    let (n_small, n_big) = (2_000_000, 12_000_000);
    let mut peaks = Vec::new();
    for (tag, n) in [("small", n_small), ("big", n_big)] {
        let bg = write_stream(&d.path().join(format!("bg_{tag}.h5")), n, 1, 1, 1_000_000);
        let snow = write_stream(
            &d.path().join(format!("snow_{tag}.h5")),
            n / 2,
            2,
            2,
            1_000_000,
        );
        let insp = peak_rss_kb(&[os("inspect"), bg.as_os_str(), os("--json")]);
        let out = d.path().join(format!("merged_{tag}.h5"));
        let comp = peak_rss_kb(&[
            os("composite"),
            os("--background"),
            bg.as_os_str(),
            os("--snow"),
            snow.as_os_str(),
            os("--luminance"),
            lum.as_os_str(),
            os("--brightness-value"),
            os("0.9"),
            os("--batch"),
            os("131072"),
            os("--out"),
            out.as_os_str(),
        ]);
        // The run did the work: every background and snow event was decided.
        let f = snowkey::io::dsec::DsecEventFile::open(&out).unwrap();
        assert!(
            f.len() > (n / 4) as u64,
            "{tag}: {} events written",
            f.len()
        );
        peaks.push((insp, comp));
        for p in [bg, snow, out] {
            std::fs::remove_file(p).unwrap();
        }
    }
    eprintln!(
        "peak RSS kB (inspect, composite): {n_small} events {:?}, {n_big} events {:?}",
        peaks[0], peaks[1]
    );
    let whole_kb = n_big as u64 * 13 / 1024;
    for (what, small, big) in [
        ("inspect", peaks[0].0, peaks[1].0),
        ("composite", peaks[0].1, peaks[1].1),
    ] {
        assert!(
            big < whole_kb / 2,
            "{what}: {big} kB (a whole read of the background is {whole_kb} kB)"
        );
        assert!(
            big < small + 30 * 1024,
            "{what}: {small} kB -> {big} kB with 6x the events"
        );
    }
}
