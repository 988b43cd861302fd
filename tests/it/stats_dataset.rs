//! `stats::compute` / `write_report` on fabricated datasets in both layouts.

use crate::stats_fixture;
use snowkey::stats::{self, Layout};

#[test]
fn evsnow_stats_match_what_was_written() {
    let dir = tempfile::tempdir().unwrap();
    let fx = stats_fixture::build_evsnow(dir.path(), 2);
    let st = stats::compute(dir.path()).unwrap();
    assert_eq!(st.layout, Layout::Evsnow);
    assert_eq!(st.samples.len(), fx.len());
    assert_eq!(st.overall.samples, 6);
    assert_eq!(st.overall.sequences, 3);
    assert_eq!(st.splits["train"].samples, 4);
    assert_eq!(st.splits["test"].samples, 2);
    let n = (stats_fixture::W * stats_fixture::H) as u64;
    for f in &fx {
        let s = st
            .samples
            .iter()
            .find(|s| {
                (s.split.as_str(), s.sequence.as_str(), s.name.as_str())
                    == (f.split.as_str(), f.sequence.as_str(), f.name.as_str())
            })
            .unwrap();
        assert_eq!(s.occluded_pixels, Some(f.occluded));
        assert!((s.occluded_pct.unwrap() - 100.0 * f.occluded as f64 / n as f64).abs() < 1e-12);
        assert_eq!(s.background_kept, Some(f.background_events));
        assert_eq!(s.snow_kept, Some(f.snow_events));
        assert_eq!(s.events_total, Some(f.background_events + f.snow_events));
        assert_eq!(s.window_us, Some(10_000));
        let rate = (f.background_events + f.snow_events) as f64 / 0.01;
        assert!((s.event_rate_hz.unwrap() - rate).abs() < 1e-6);
        // PSNR by the EVSnow rule (docs/eval.md), from the PNGs on disk:
        // 20 log10(max(GT) / sqrt(MSE)), MSE over all channels of every row but the
        // bottom 70 (EVSnow's evaluate.py crops them).
        let dir = dir.path().join(&f.split).join(&f.sequence);
        let png = |sub: &str| {
            image::open(dir.join(sub).join(format!("{}.png", f.name)))
                .unwrap()
                .into_rgb8()
                .into_raw()
        };
        let rows = (stats_fixture::H - 70) as usize * stats_fixture::W as usize * 3;
        let (snowy, gt) = (png("masked_images"), png("gt_images"));
        let (snowy, gt) = (&snowy[..rows], &gt[..rows]);
        let mse = snowy
            .iter()
            .zip(gt)
            .map(|(&a, &b)| (a as f64 - b as f64).powi(2))
            .sum::<f64>()
            / gt.len() as f64;
        let peak = *gt.iter().max().unwrap() as f64;
        let want = 20.0 * (peak / mse.sqrt()).log10();
        assert!(
            (s.psnr.unwrap() - want).abs() < 1e-9,
            "{} vs {want}",
            s.psnr.unwrap()
        );
        let ssim = s.ssim.unwrap();
        assert!(ssim > 0.0 && ssim < 1.0, "ssim {ssim}");
        assert!(s.haze_a.is_some() && s.snow_speed.is_some() && s.lighting.is_some());
    }
    // Histogram: one count per sample with a mask, in the bin the integer rule gives.
    let hist_total: u64 = st.overall.occluded_histogram.iter().sum();
    assert_eq!(hist_total, 6);
    let mut want = vec![0u64; st.overall.occluded_histogram.len()];
    assert_eq!(want.len(), 50);
    for f in &fx {
        want[((f.occluded * 50 / n) as usize).min(49)] += 1;
    }
    assert_eq!(st.overall.occluded_histogram, want);
    assert_eq!(st.overall.lighting.values().sum::<u64>(), 6);
    assert_eq!(st.overall.lighting.get("night"), Some(&2));
    let dropped: f64 = fx.iter().enumerate().map(|(k, _)| 10.0 + k as f64).sum();
    assert_eq!(st.overall.events.background_dropped.sum, dropped);
}

#[test]
fn dsec_like_layout_gives_the_same_event_counts() {
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    stats_fixture::build_evsnow(a.path(), 2);
    stats_fixture::build_dsec_like(b.path(), 2);
    let sa = stats::compute(a.path()).unwrap();
    let sb = stats::compute(b.path()).unwrap();
    assert_eq!(sb.layout, Layout::DsecLike);
    assert_eq!(sa.samples.len(), sb.samples.len());
    for (x, y) in sa.samples.iter().zip(&sb.samples) {
        assert_eq!(x.name, y.name);
        assert_eq!(x.background_kept, y.background_kept);
        assert_eq!(x.snow_kept, y.snow_kept);
        assert_eq!(x.occluded_pixels, y.occluded_pixels);
        assert_eq!(x.psnr, y.psnr);
        assert_eq!(y.window_us, Some(10_000));
        assert_eq!(y.haze_a, None);
    }
}

#[test]
fn report_is_written_with_every_file() {
    let dir = tempfile::tempdir().unwrap();
    stats_fixture::build_evsnow(dir.path(), 1);
    let st = stats::compute(dir.path()).unwrap();
    let out = dir.path().join("stats");
    let files = stats::write_report(&st, &out).unwrap();
    for f in [
        "stats.json",
        "samples.csv",
        "summary.csv",
        "histogram.csv",
        "report.md",
        "report.html",
        "contact_sheet.png",
        "plots/occluded_histogram.png",
        "plots/events_by_source.png",
        "plots/snow_bg_ratio.png",
        "plots/haze.png",
        "plots/speed_density.png",
        "plots/day_night.png",
        "plots/psnr_ssim.png",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
        assert!(files.contains(&out.join(f)));
    }
    let csv = std::fs::read_to_string(out.join("samples.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + st.samples.len());
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("stats.json")).unwrap()).unwrap();
    assert_eq!(v["overall"]["samples"], 3);
    // Rewriting replaces the folder (stats/ itself is not read as a split).
    let st2 = stats::compute(dir.path()).unwrap();
    stats::write_report(&st2, &out).unwrap();
    assert_eq!(st2.samples.len(), 3);
    let leftovers: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with(".stats"))
        .collect();
    assert!(leftovers.is_empty());
}

#[test]
fn a_folder_in_neither_layout_lists_every_problem() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(dir.path().join("train/seq_x/images")).unwrap();
    std::fs::create_dir_all(dir.path().join("test/seq_y/masked_images")).unwrap();
    std::fs::create_dir_all(dir.path().join("test/seq_y/gt_images")).unwrap();
    image::RgbImage::new(8, 8)
        .save(dir.path().join("test/seq_y/masked_images/000001.png"))
        .unwrap();
    image::RgbImage::new(8, 8)
        .save(dir.path().join("test/seq_y/gt_images/000002.png"))
        .unwrap();
    let e = stats::compute(dir.path()).unwrap_err().to_string();
    assert!(e.contains("seq_x: neither"), "{e}");
    assert!(e.contains("gt_images: missing 000001.png"), "{e}");
    assert!(e.contains("masked_images: missing 000002.png"), "{e}");
    let empty = tempfile::tempdir().unwrap();
    let e = stats::compute(empty.path()).unwrap_err().to_string();
    assert!(e.contains("holds no samples"), "{e}");
}

#[test]
fn corrupt_inputs_are_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    stats_fixture::build_evsnow(dir.path(), 1);
    let meta = dir.path().join("train/seq_a/meta/000000.json");
    std::fs::write(&meta, "{\"haze\": {\"A\": \"high\"}}").unwrap();
    let e = stats::compute(dir.path()).unwrap_err().to_string();
    assert!(e.contains("000000.json") && e.contains("haze.A"), "{e}");
    std::fs::write(&meta, "{}").unwrap();
    let h5 = dir.path().join("train/seq_b/events/events_000000.h5");
    std::fs::write(&h5, b"not hdf5").unwrap();
    let e = stats::compute(dir.path()).unwrap_err().to_string();
    assert!(e.contains("events_000000.h5"), "{e}");
    std::fs::remove_file(&h5).unwrap();
    let png = dir.path().join("test/seq_c/gt_images/000000.png");
    std::fs::write(&png, b"\x89PNG\r\n\x1a\ntruncated").unwrap();
    let e = stats::compute(dir.path()).unwrap_err().to_string();
    assert!(e.contains("gt_images/000000.png"), "{e}");
}
