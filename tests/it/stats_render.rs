//! `snowkey render events | xyt | sheet` on fabricated data.

use crate::stats_fixture;
use assert_cmd::Command;

fn snowkey() -> Command {
    Command::cargo_bin("snowkey").unwrap()
}

#[test]
fn event_frame_colours_the_flake_departures() {
    let ds = tempfile::tempdir().unwrap();
    stats_fixture::build_evsnow(ds.path(), 1);
    let seq = ds.path().join("train/seq_a");
    let out = ds.path().join("ev.png");
    snowkey()
        .args(["render", "events"])
        .arg(seq.join("events/events_000000.h5"))
        .arg("--image")
        .arg(seq.join("masked_images/000000.png"))
        .arg("-o")
        .arg(&out)
        .assert()
        .success();
    let img = image::open(&out).unwrap().into_rgb8();
    assert_eq!(img.dimensions(), (stats_fixture::W, stats_fixture::H));
    let mask = image::open(seq.join("mask/000000.png"))
        .unwrap()
        .into_luma8();
    // Every occluded pixel got net OFF events (the flake leaving): drawn in the OFF colour.
    for (x, y, m) in mask.enumerate_pixels() {
        if m.0[0] > 127 {
            assert_eq!(
                img.get_pixel(x, y).0,
                snowkey::stats::viz::OFF,
                "({x}, {y})"
            );
        }
    }
    // A window before any event leaves the dimmed image only.
    let out2 = ds.path().join("ev2.png");
    snowkey()
        .args(["render", "events"])
        .arg(seq.join("events/events_000000.h5"))
        .args(["--t0", "0", "--t1", "10", "--width", "64", "--height", "96"])
        .arg("-o")
        .arg(&out2)
        .assert()
        .success();
    let img2 = image::open(&out2).unwrap().into_rgb8();
    assert!(img2.pixels().all(|p| p.0 == [0, 0, 0]));
    snowkey()
        .args(["render", "events"])
        .arg(seq.join("events/events_000000.h5"))
        .args(["--t0", "10", "--t1", "5"])
        .arg("-o")
        .arg(&out2)
        .assert()
        .failure();
}

#[test]
fn xyt_views_and_sheet_render() {
    let ds = tempfile::tempdir().unwrap();
    stats_fixture::build_dsec_like(ds.path(), 1);
    let h5 = ds.path().join("train/seq_a/events/left/events.h5");
    for view in ["oblique", "slices"] {
        let out = ds.path().join(format!("{view}.png"));
        snowkey()
            .args(["render", "xyt"])
            .arg(&h5)
            .args(["--view", view, "--width", "64", "--height", "96"])
            .arg("-o")
            .arg(&out)
            .assert()
            .success();
        let img = image::open(&out).unwrap().into_rgb8();
        // Event dots in the polarity colours (viz::ON red, viz::OFF blue), blended.
        let off = img
            .pixels()
            .filter(|p| p.0[2] > 150 && p.0[0] < 120)
            .count();
        let on = img
            .pixels()
            .filter(|p| p.0[0] > 150 && p.0[2] < 120)
            .count();
        // Both polarities drawn, and a scatter of events, not a filled plot.
        let total = (img.width() * img.height()) as usize;
        assert!(off > 20 && on > 20, "{view}: {off} OFF and {on} ON pixels");
        assert!(
            off + on < total / 2,
            "{view}: {} of {total} pixels lit",
            off + on
        );
    }
    let out = ds.path().join("sheet.png");
    snowkey()
        .args(["render", "sheet"])
        .arg(ds.path())
        .args(["--sample", "train/seq_a/000000"])
        .arg("-o")
        .arg(&out)
        .assert()
        .success();
    let img = image::open(&out).unwrap().into_rgb8();
    let (w, h) = (stats_fixture::W, stats_fixture::H);
    assert_eq!(img.width(), 4 * w);
    // snowy | events | ground truth | mask, the panels being the sample's own images (below
    // a caption band).
    assert!(img.height() >= h);
    let top = img.height() - h;
    let seq = ds.path().join("train/seq_a");
    let panel = |k: u32| image::imageops::crop_imm(&img, k * w, top, w, h).to_image();
    let rgb = |sub: &str| {
        image::open(seq.join(sub).join("000000.png"))
            .unwrap()
            .into_rgb8()
    };
    assert!(panel(0) == rgb("images/left/snowy"), "snowy panel");
    assert!(panel(2) == rgb("images/left/gt"), "ground-truth panel");
    assert!(panel(3) == rgb("images/left/mask"), "mask panel");
    assert!(panel(1) != panel(0) && panel(1) != panel(2), "events panel");
    let e = snowkey()
        .args(["render", "sheet"])
        .arg(ds.path())
        .args(["--sample", "train/none/1"])
        .arg("-o")
        .arg(&out)
        .assert()
        .failure()
        .get_output()
        .stderr
        .clone();
    assert!(String::from_utf8_lossy(&e).contains("no sample"));
}

/// `stats --out` is replaced atomically: a run that fails (a corrupt snowy PNG) keeps the
/// previous report byte for byte and leaves no temporary folder beside it.
#[test]
fn a_failed_stats_run_keeps_the_old_report() {
    let ds = tempfile::tempdir().unwrap();
    stats_fixture::build_evsnow(ds.path(), 1);
    let snap = |root: &std::path::Path| {
        let mut v = Vec::new();
        let mut stack = vec![root.to_path_buf()];
        while let Some(d) = stack.pop() {
            for e in std::fs::read_dir(&d).unwrap() {
                let p = e.unwrap().path();
                if p.is_dir() {
                    stack.push(p);
                } else {
                    v.push((p.clone(), std::fs::read(&p).unwrap()));
                }
            }
        }
        v.sort();
        v
    };
    snowkey().arg("stats").arg(ds.path()).assert().success();
    let stats = ds.path().join("stats");
    let before = snap(&stats);
    assert!(before.iter().any(|(p, _)| p.ends_with("report.md")));
    let listing = |root: &std::path::Path| {
        let mut v: Vec<String> = std::fs::read_dir(root)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        v.sort();
        v
    };
    let root_before = listing(ds.path());
    let victim = ds.path().join("train/seq_a/masked_images/000000.png");
    assert!(victim.is_file());
    std::fs::write(&victim, b"not a png").unwrap();
    let out = snowkey().arg("stats").arg(ds.path()).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success(),
        "stats should fail on {}",
        victim.display()
    );
    assert!(err.contains("000000.png"), "{err}");
    assert!(snap(&stats) == before, "the old report changed");
    assert_eq!(
        listing(ds.path()),
        root_before,
        "a temporary folder was left"
    );
}
