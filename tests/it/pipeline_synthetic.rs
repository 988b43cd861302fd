//! The demo's own path (recipes/demo.toml) through `generate` on a tiny recipe: synthetic
//! backgrounds made by the scene generator, lit at night through `[lighting] mode`, with
//! their known depth. Expectations from docs/recipe.md and spec/compositing.md alone.

use crate::pipeline_common::*;
use snowkey::io::images;
use std::path::Path;

/// Median of the upper half's luma `0.299 R + 0.587 G + 0.114 B` (docs/recipe.md, the
/// `auto` rule's statistic; night below 0.2).
fn upper_half_median_luma(img: &images::Rgb) -> f64 {
    let n = img.width * (img.height / 2);
    let mut v: Vec<f64> = (0..n)
        .map(|i| 0.299 * img.planes[0][i] + 0.587 * img.planes[1][i] + 0.114 * img.planes[2][i])
        .collect();
    v.sort_by(f64::total_cmp);
    v[n / 2]
}

#[test]
fn synthetic_night_backgrounds_with_known_depth_generate_as_documented() {
    let d = tempfile::tempdir().unwrap();
    std::fs::write(d.path().join("r.toml"), synthetic_night_recipe()).unwrap();
    let out = ok(d.path(), &["--out", "o", "--no-stats", "--jobs", "2"]);
    assert!(out.contains("2 generated"), "{out}");
    let o = d.path().join("o");
    let cache = o.join(".snowkey/cache");
    let m = metas(&o);
    assert_eq!(
        m.keys().collect::<Vec<_>>(),
        [
            "test/synth_test_00_s000/meta/000000.json",
            "train/synth_train_00_s000/meta/000000.json"
        ]
    );
    let mut scenes = std::collections::BTreeSet::new();
    for (k, meta) in &m {
        let seq = o.join(Path::new(k).parent().unwrap().parent().unwrap());
        // Night everywhere, A drawn from night_A.
        assert_eq!(meta["lighting"], "night", "{k}");
        let a = meta["haze"]["A"].as_f64().unwrap();
        let beta = meta["haze"]["beta"].as_f64().unwrap();
        assert!((0.1..=0.3).contains(&a), "{k}: A = {a}");
        assert!((0.6..=1.8).contains(&beta), "{k}: beta = {beta}");
        assert_eq!(meta["haze"]["depth_source"], "known", "{k}");
        // The background is a scene of the shared cache; its depth is the scene's true
        // depth: d = min(1, Z / z_far), sky (+inf) -> 1.
        let frame = meta["frame"]["path"].as_str().unwrap();
        let scene = frame
            .strip_prefix("$CACHE/")
            .map(|p| cache.join(p))
            .unwrap();
        let scene = scene.ancestors().nth(4).unwrap().to_path_buf();
        assert!(
            scene.join("events/left/events.h5").is_file(),
            "{}",
            scene.display()
        );
        scenes.insert(scene.clone());
        let z = images::read_exr_z(&scene.join("depth/event/000000.exr")).unwrap();
        let dmap = images::read_exr_z(&seq.join("depth/000000.exr")).unwrap();
        assert_eq!((dmap.width, dmap.height), (640, 480));
        let mut sky = 0;
        for (got, z) in dmap.data.iter().zip(&z.data) {
            let want = (*z as f64 / 100.0).min(1.0);
            assert!((*got as f64 - want).abs() < 1e-6, "{k}: Z {z} -> {got}");
            sky += z.is_infinite() as usize;
        }
        assert!(sky > 0 && sky < z.data.len() / 2, "{k}: {sky} sky pixels");
        // The hazy image from the clean one: I = J t + A (1 - t), t = exp(-beta d).
        let gt = images::read_rgb(&seq.join("gt_images/000000.png")).unwrap();
        let haze = images::read_rgb(&seq.join("haze_images/000000.png")).unwrap();
        assert_eq!((gt.width, gt.height), (640, 480));
        let mut worst = 0u8;
        for i in 0..640 * 480 {
            let t = (-beta * dmap.data[i] as f64).exp();
            for c in 0..3 {
                let want = images::to_u8(gt.planes[c][i] * t + a * (1.0 - t));
                worst = worst.max(images::to_u8(haze.planes[c][i]).abs_diff(want));
            }
        }
        assert!(worst <= 1, "{k}: haze off by {worst}");
        // The scene was rendered at night: `auto`'s statistic sees night in the frame.
        let luma = upper_half_median_luma(&gt);
        assert!(luma < 0.2, "{k}: upper-half median luma {luma}");
        // Snow was composited: the masked image differs from the hazy one where the mask is.
        let mask = images::read_grey(&seq.join("mask/000000.png")).unwrap();
        let masked = images::read_rgb(&seq.join("masked_images/000000.png")).unwrap();
        let covered = mask.data.iter().filter(|&&v| v > 0.5).count();
        assert!(covered > 0, "{k}: no snow in the mask");
        assert!(
            masked.planes[1] != haze.planes[1],
            "{k}: no snow in the image"
        );
    }
    assert_eq!(scenes.len(), 2, "one scene per split: {scenes:?}");
    // A second run reuses the scenes from the cache and gives the same bytes.
    let out = ok(
        d.path(),
        &["--out", "o2", "--no-stats", "--cache", "o/.snowkey/cache"],
    );
    assert!(
        out.contains("2 generated") && out.contains("scenes 2 reused, 0 made"),
        "{out}"
    );
    let (a, b) = (tree(&o), tree(&d.path().join("o2")));
    for (k, v) in &a {
        if k.contains("/") && !k.starts_with("stats") {
            assert!(b.get(k) == Some(v), "{k} differs on a cached rerun");
        }
    }
}
