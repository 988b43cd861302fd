//! Fabricates tiny datasets in the EVSnow and the DSEC-like layouts for tests and
//! benchmarks: snowy/ground-truth/mask PNGs, labelled events in HDF5, meta JSON.
//!
//! The snow is physically consistent with the model-based baseline: a flake raises the
//! log intensity of the pixels it covers by `FLAKES_LOG_STEPS * CONTRAST`, and leaves them
//! during the window with that many OFF events (label 1) per pixel.
#![allow(dead_code, clippy::type_complexity)]

use image::{Luma, Rgb, RgbImage};
use rand::{Rng, SeedableRng};
use std::path::{Path, PathBuf};

pub const W: u32 = 64;
pub const H: u32 = 96;
pub const CONTRAST: f64 = 0.2;
pub const FLAKE_LOG_STEPS: u32 = 3;

/// What a fabricated sample holds (to assert against).
#[derive(Debug, Clone)]
pub struct FixtureSample {
    pub split: String,
    pub sequence: String,
    pub name: String,
    pub occluded: u64,
    pub background_events: u64,
    pub snow_events: u64,
    pub t0: i64,
}

pub fn gt_image(seed: u64) -> RgbImage {
    RgbImage::from_fn(W, H, |x, y| {
        let v = |k: u64| (((x as u64 * (3 + k) + y as u64 * (5 + seed + k)) % 160) + 40) as u8;
        Rgb([v(0), v(1), v(2)])
    })
}

/// Flakes: discs covering part of the frame, more for larger `k`.
pub fn flake_mask(k: u64) -> image::GrayImage {
    let centres: Vec<(i64, i64, i64)> = (0..(2 + k))
        .map(|i| {
            (
                (7 + 13 * i as i64 + 5 * k as i64) % W as i64,
                (11 + 17 * i as i64) % H as i64,
                3 + (i as i64 % 3),
            )
        })
        .collect();
    image::GrayImage::from_fn(W, H, |x, y| {
        let hit = centres
            .iter()
            .any(|&(cx, cy, r)| (x as i64 - cx).pow(2) + (y as i64 - cy).pow(2) <= r * r);
        Luma([if hit { 255 } else { 0 }])
    })
}

pub fn snowy_image(gt: &RgbImage, mask: &image::GrayImage) -> RgbImage {
    let gain = (FLAKE_LOG_STEPS as f64 * CONTRAST).exp();
    RgbImage::from_fn(W, H, |x, y| {
        let g = gt.get_pixel(x, y).0;
        if mask.get_pixel(x, y).0[0] > 127 {
            Rgb(g.map(|v| (v as f64 * gain).round().min(255.0) as u8))
        } else {
            Rgb(g)
        }
    })
}

/// Events of a sample: background noise (label 0, random polarity) and flake departures
/// (label 1, OFF, FLAKE_LOG_STEPS per occluded pixel), time-sorted.
pub fn sample_events(
    mask: &image::GrayImage,
    t0: i64,
    seed: u64,
) -> (Vec<u16>, Vec<u16>, Vec<i64>, Vec<u8>, Vec<u8>) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut ev: Vec<(i64, u16, u16, u8, u8)> = Vec::new();
    for _ in 0..(200 + seed % 50) {
        ev.push((
            t0 + rng.random_range(0..10_000),
            rng.random_range(0..W as u16),
            rng.random_range(0..H as u16),
            rng.random_range(0..2),
            0,
        ));
    }
    for (x, y, p) in mask.enumerate_pixels() {
        if p.0[0] > 127 {
            let leave = t0 + 1000 + (x as i64 * 37) % 2000;
            for k in 0..FLAKE_LOG_STEPS {
                ev.push((leave + k as i64 * 50, x as u16, y as u16, 0, 1));
            }
        }
    }
    ev.sort();
    let x = ev.iter().map(|e| e.1).collect();
    let y = ev.iter().map(|e| e.2).collect();
    let t = ev.iter().map(|e| e.0).collect();
    let p = ev.iter().map(|e| e.3).collect();
    let l = ev.iter().map(|e| e.4).collect();
    (x, y, t, p, l)
}

fn write_h5(
    path: &Path,
    prefix: &str,
    e: &(Vec<u16>, Vec<u16>, Vec<i64>, Vec<u8>, Vec<u8>),
    t_offset: Option<i64>,
) {
    let f = hdf5::File::create(path).unwrap();
    let g = if prefix.is_empty() {
        f.group("/").unwrap()
    } else {
        f.create_group(prefix).unwrap()
    };
    g.new_dataset_builder().with_data(&e.0).create("x").unwrap();
    g.new_dataset_builder().with_data(&e.1).create("y").unwrap();
    let off = t_offset.unwrap_or(0);
    let t: Vec<i64> = e.2.iter().map(|v| v - off).collect();
    g.new_dataset_builder().with_data(&t).create("t").unwrap();
    g.new_dataset_builder().with_data(&e.3).create("p").unwrap();
    g.new_dataset_builder()
        .with_data(&e.4)
        .create("label")
        .unwrap();
    if let Some(off) = t_offset {
        f.new_dataset::<i64>()
            .create("t_offset")
            .unwrap()
            .write_scalar(&off)
            .unwrap();
        let last = t.last().copied().unwrap_or(0);
        let ms: Vec<u64> = (0..=last / 1000)
            .map(|m| t.partition_point(|&v| v < m * 1000) as u64)
            .collect();
        f.new_dataset_builder()
            .with_data(&ms)
            .create("ms_to_idx")
            .unwrap();
    }
}

fn meta_json(s: &FixtureSample, k: u64) -> serde_json::Value {
    serde_json::json!({
        "snowkey_version": "0.1.0", "recipe_hash": "00",
        "split": s.split, "sequence": s.sequence, "name": s.name,
        "window": {"t0": s.t0, "t1": s.t0 + 10_000},
        "exposure": {"t0": s.t0, "t1": s.t0 + 5_000},
        "haze": {"A": 0.7 + 0.05 * k as f64, "beta": 0.01 * (k + 1) as f64, "z_far_m": 100.0, "depth_source": "known"},
        "snow": {"speed": 1.0 + 0.5 * k as f64, "density": 1 + k % 3, "flip": k % 2 == 1},
        "lighting": if k % 3 == 2 { "night" } else { "day" },
        "counts": {"background_kept": s.background_events, "background_dropped": 10 + k,
                   "snow_kept": s.snow_events, "snow_dropped": 5 * k},
        "occluded_fraction": s.occluded as f64 / (W * H) as f64,
        "metrics": {"psnr": null, "ssim": null}
    })
}

/// The sample plan: (split, sequence, name, k).
pub fn plan(n_per_seq: usize) -> Vec<(String, String, String, u64)> {
    let mut v = Vec::new();
    let mut k = 0;
    for (split, seqs) in [("train", vec!["seq_a", "seq_b"]), ("test", vec!["seq_c"])] {
        for seq in seqs {
            for i in 0..n_per_seq {
                v.push((split.to_string(), seq.to_string(), format!("{i:06}"), k));
                k += 1;
            }
        }
    }
    v
}

fn save_all(
    dir: &Path,
    sub: [&str; 3],
    name: &str,
    gt: &RgbImage,
    snowy: &RgbImage,
    mask: &image::GrayImage,
) {
    for s in sub {
        std::fs::create_dir_all(dir.join(s)).unwrap();
    }
    snowy
        .save(dir.join(sub[0]).join(format!("{name}.png")))
        .unwrap();
    gt.save(dir.join(sub[1]).join(format!("{name}.png")))
        .unwrap();
    mask.save(dir.join(sub[2]).join(format!("{name}.png")))
        .unwrap();
}

fn make_sample(
    split: &str,
    seq: &str,
    name: &str,
    k: u64,
) -> (
    FixtureSample,
    RgbImage,
    RgbImage,
    image::GrayImage,
    (Vec<u16>, Vec<u16>, Vec<i64>, Vec<u8>, Vec<u8>),
) {
    let gt = gt_image(k);
    let mask = flake_mask(k);
    let snowy = snowy_image(&gt, &mask);
    let t0 = 1_000_000 + 50_000 * k as i64;
    let e = sample_events(&mask, t0, k);
    let snow = e.4.iter().filter(|&&l| l == 1).count() as u64;
    let s = FixtureSample {
        split: split.into(),
        sequence: seq.into(),
        name: name.into(),
        occluded: mask.as_raw().iter().filter(|&&v| v > 127).count() as u64,
        background_events: e.4.len() as u64 - snow,
        snow_events: snow,
        t0,
    };
    (s, gt, snowy, mask, e)
}

/// A dataset in the EVSnow layout: train (seq_a, seq_b) and test (seq_c), `n_per_seq`
/// samples each.
pub fn build_evsnow(root: &Path, n_per_seq: usize) -> Vec<FixtureSample> {
    let mut out = Vec::new();
    for (split, seq, name, k) in plan(n_per_seq) {
        let dir = root.join(&split).join(&seq);
        let (s, gt, snowy, mask, e) = make_sample(&split, &seq, &name, k);
        save_all(
            &dir,
            ["masked_images", "gt_images", "mask"],
            &name,
            &gt,
            &snowy,
            &mask,
        );
        std::fs::create_dir_all(dir.join("events")).unwrap();
        write_h5(
            &dir.join("events").join(format!("events_{name}.h5")),
            "",
            &e,
            None,
        );
        std::fs::create_dir_all(dir.join("meta")).unwrap();
        std::fs::write(
            dir.join("meta").join(format!("{name}.json")),
            serde_json::to_vec_pretty(&meta_json(&s, k)).unwrap(),
        )
        .unwrap();
        out.push(s);
    }
    out
}

/// The same samples in the DSEC-like layout (one events.h5 per sequence, exposure
/// timestamps, no meta).
pub fn build_dsec_like(root: &Path, n_per_seq: usize) -> Vec<FixtureSample> {
    let mut out = Vec::new();
    let mut by_seq: std::collections::BTreeMap<
        PathBuf,
        Vec<(
            FixtureSample,
            (Vec<u16>, Vec<u16>, Vec<i64>, Vec<u8>, Vec<u8>),
        )>,
    > = Default::default();
    for (split, seq, name, k) in plan(n_per_seq) {
        let dir = root.join(&split).join(&seq);
        let (s, gt, snowy, mask, e) = make_sample(&split, &seq, &name, k);
        save_all(
            &dir.join("images/left"),
            ["snowy", "gt", "mask"],
            &name,
            &gt,
            &snowy,
            &mask,
        );
        by_seq.entry(dir).or_default().push((s, e));
    }
    for (dir, samples) in by_seq {
        let mut all = (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut exp = String::from("# exposure_start_timestamp_us, exposure_end_timestamp_us\n");
        for (s, e) in samples {
            all.0.extend(e.0);
            all.1.extend(e.1);
            all.2.extend(e.2);
            all.3.extend(e.3);
            all.4.extend(e.4);
            exp.push_str(&format!("{}, {}\n", s.t0, s.t0 + 5_000));
            out.push(s);
        }
        std::fs::create_dir_all(dir.join("events/left")).unwrap();
        write_h5(
            &dir.join("events/left/events.h5"),
            "events",
            &all,
            Some(900_000),
        );
        std::fs::write(dir.join("images/left/exposure_timestamps.txt"), exp).unwrap();
    }
    out
}
