//! Day and night follow the background (issue 17): `auto` classifies generated day and
//! night scenes and the DSEC fixture right; a dataset over a night background is lit as
//! night (meta, `night_A`, `night_a_loc`, stats); a forced mode that contradicts `auto`
//! warns once per background; the `[background.lighting]` table wins over `auto`; bad
//! lighting keys fail validation with `file:line:col`.

use crate::dsec_common::inspect_json;
use crate::pipeline_common::*;
use assert_cmd::Command;
use serde_json::Value;
use std::path::Path;

const NIGHT: &str = "night_00";

/// The fixture recipe with its test split over the night scene `night_00`, `extra` appended.
fn night_recipe(test_sequences: u32, extra: &str) -> String {
    let t = RECIPE
        .replace(
            "test = [\"zurich_synth_00_b\"]",
            &format!("test = [\"{NIGHT}\"]"),
        )
        .replace(
            "[splits.test]\nsequences = 1",
            &format!("[splits.test]\nsequences = {test_sequences}"),
        );
    format!("{t}{extra}")
}

/// `setup` plus the generated night scene as background `night_00`.
fn night_setup(text: &str) -> tempfile::TempDir {
    let d = setup(text);
    add_scene_background(d.path(), &scene("night_s2", true, 2), NIGHT);
    d
}

#[test]
fn auto_classifies_generated_day_and_night_scenes_and_the_fixture() {
    for (scene_dir, want) in [
        (scene("day_s1", false, 1), "day"),
        (scene("night_s2", true, 2), "night"),
        (fixture_seq(), "day"),
    ] {
        let v = inspect_json(&scene_dir);
        let l = &v["lighting"];
        assert_eq!(l["lighting"], want, "{}: {l}", scene_dir.display());
        let value = l["value"].as_f64().unwrap();
        assert_eq!(l["threshold"].as_f64(), Some(0.2));
        // Up to 5 frames spread over the sequence: here every frame (3 or 5).
        let n = v["sequence"]["frames"].as_u64().unwrap();
        let all: Vec<u64> = (0..n).collect();
        assert_eq!(l["frames"], serde_json::json!(all));
        // Measured: generated night 0.075..0.096, day 0.44..0.48, fixture 0.64; a wide gap
        // on both sides of the threshold.
        if want == "night" {
            assert!(value < 0.15, "{value}");
        } else {
            assert!(value > 0.3, "{value}");
        }
        // The rest of the report is still there.
        assert_eq!(v["format"], "dsec-sequence");
    }
    // The text report shows it too, and --auto-threshold moves the boundary.
    let night = scene("night_s2", true, 2);
    let text = |extra: &[&str]| {
        let o = Command::cargo_bin("snowkey")
            .unwrap()
            .arg("inspect")
            .args(extra)
            .arg(&night)
            .output()
            .unwrap();
        assert!(o.status.success());
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    let t = text(&[]);
    let line = t.lines().find(|l| l.starts_with("lighting")).unwrap();
    assert!(
        line.contains("night (auto: upper-half median luma 0.0"),
        "{line}"
    );
    let t = text(&["--auto-threshold", "0.05"]);
    assert!(t.contains("lighting    day (auto"), "{t}");
    let o = Command::cargo_bin("snowkey")
        .unwrap()
        .args(["inspect", "--auto-threshold", "1.5"])
        .arg(&night)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--auto-threshold"));
}

#[test]
fn a_night_background_is_lit_as_night_in_every_sample() {
    let text = night_recipe(
        1,
        "[haze]\nA = 0.9\n[lighting]\nnight_A = 0.15\nnight_a_loc = 1.5\n",
    );
    let d = night_setup(&text);
    let (good, _, err) = run(d.path(), &["--out", "out"], &[]);
    assert!(good, "{err}");
    assert!(!err.contains("warning"), "{err}");
    let metas = metas(&d.path().join("out"));
    assert_eq!(metas.len(), 6);
    for (k, m) in &metas {
        let night = k.starts_with("test/");
        let want = if night { "night" } else { "day" };
        assert_eq!(m["lighting"], want, "{k}");
        assert_eq!(
            m["haze"]["A"].as_f64(),
            Some(if night { 0.15 } else { 0.9 })
        );
        assert_eq!(
            m["snow"]["a_loc"].as_f64(),
            Some(if night { 1.5 } else { 0.6 })
        );
        let b = &m["lighting_basis"];
        assert_eq!(b["source"], "auto", "{k}");
        assert_eq!(b["auto"]["lighting"], want);
        assert_eq!(
            b["background"],
            if night { NIGHT } else { "zurich_synth_00_a" }
        );
    }
    // The frames auto read are inputs of the dataset.
    let m: Value =
        serde_json::from_slice(&std::fs::read(d.path().join("out/manifest.json")).unwrap())
            .unwrap();
    let inputs: Vec<&str> = m["inputs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i["path"].as_str().unwrap())
        .collect();
    for f in 0..3 {
        let want = format!("seqs/{NIGHT}/images/left/rectified/{f:06}.png");
        assert!(inputs.contains(&want.as_str()), "{want} not in {inputs:?}");
    }
    // Stats: the share of night samples per split and the classification per background.
    let st: Value =
        serde_json::from_slice(&std::fs::read(d.path().join("out/stats/stats.json")).unwrap())
            .unwrap();
    let l = &st["lighting"];
    assert_eq!(l["splits"]["test"]["night_share"].as_f64(), Some(1.0));
    assert_eq!(l["splits"]["train"]["night_share"].as_f64(), Some(0.0));
    assert_eq!(l["overall"]["night"].as_u64(), Some(2));
    let rows = l["backgrounds"].as_array().unwrap();
    assert_eq!(rows.len(), 2);
    let night_row = rows.iter().find(|r| r["background"] == NIGHT).unwrap();
    assert_eq!(night_row["source"], "auto");
    assert_eq!(night_row["auto"]["lighting"], "night");
    assert!(night_row["auto"]["value"].as_f64().unwrap() < 0.2);
    let md = std::fs::read_to_string(d.path().join("out/stats/report.md")).unwrap();
    assert!(md.contains("## Lighting"), "{md}");
    assert!(md.contains(&format!("| test | {NIGHT} | auto | 0 | 2 | night | 0.0")));
    let csv = std::fs::read_to_string(d.path().join("out/stats/lighting.csv")).unwrap();
    assert!(
        csv.contains(&format!("test,{NIGHT},auto,2,0,2,1,night,")),
        "{csv}"
    );
    let summary = std::fs::read_to_string(d.path().join("out/stats/summary.csv")).unwrap();
    assert!(
        summary.contains("test,lighting.night_share,2,1,"),
        "{summary}"
    );
}

#[test]
fn a_forced_mode_that_contradicts_auto_warns_once_per_background() {
    // Two output sequences over the night scene, both forced to day: one warning.
    let d = night_setup(&night_recipe(2, "[lighting]\nmode = \"day\"\n"));
    let (good, _, err) = run(d.path(), &["--out", "out", "--no-stats"], &[]);
    assert!(good, "{err}");
    let warnings: Vec<&str> = err.lines().filter(|l| l.starts_with("warning:")).collect();
    assert_eq!(warnings.len(), 1, "{err}");
    assert!(
        warnings[0].contains(&format!(
            "background `{NIGHT}` (split `test`): [lighting] mode forces day on 2 of 2 output sequences, but \"auto\" sees night"
        )),
        "{err}"
    );
    // The forced mode is what the samples get; the meta keeps what auto saw.
    for (k, m) in metas(&d.path().join("out")) {
        assert_eq!(m["lighting"], "day", "{k}");
        assert_eq!(m["lighting_basis"]["source"], "drawn");
        let seen = if k.starts_with("test/") {
            "night"
        } else {
            "day"
        };
        assert_eq!(m["lighting_basis"]["auto"]["lighting"], seen, "{k}");
    }
    // Forced night: now the day fixture is the one that contradicts (dry run: plan only).
    let d = night_setup(&night_recipe(2, "[lighting]\nmode = \"night\"\n"));
    let (good, out, err) = run(d.path(), &["--out", "out", "--dry-run"], &[]);
    assert!(good, "{err}");
    let warnings: Vec<&str> = err.lines().filter(|l| l.starts_with("warning:")).collect();
    assert_eq!(warnings.len(), 1, "{err}");
    assert!(warnings[0].contains(
        "background `zurich_synth_00_a` (split `train`): [lighting] mode forces night on 2 of 2"
    ));
    assert!(
        out.contains(&format!(
            "lighting test/{NIGHT}: drawn per sequence [drawn] (auto sees night"
        )),
        "{out}"
    );
}

#[test]
fn the_table_wins_over_auto_and_over_a_forced_mode() {
    use snowkey::pipeline::lighting::LightingSource;
    // The plan of a recipe over the fixture (both backgrounds are the day fixture).
    let plan_for = |text: &str| {
        let d = setup(text);
        let p = d.path().join("r.toml");
        let r = snowkey::recipe::parse_str(text, &p).unwrap();
        let src = snowkey::pipeline::sources::Sources::new(&r, &d.path().join("out"));
        snowkey::pipeline::build_plan(&src).unwrap()
    };
    let base = plan_for(RECIPE);
    assert!(base.sequences.iter().all(|s| s.draw.lighting == "day"));
    // The table says night for a day scene.
    let with_table = |extra: &str| {
        let t = RECIPE.replace(
            "[snow]\n",
            "[background.lighting]\nzurich_synth_00_a = \"night\"\n[snow]\n",
        );
        plan_for(&format!("{t}{extra}"))
    };
    for (plan, other_source) in [
        (with_table(""), LightingSource::Auto),
        (
            with_table("[lighting]\nmode = \"day\"\n"),
            LightingSource::Drawn,
        ),
    ] {
        assert!(plan.warnings.is_empty(), "{:?}", plan.warnings);
        for s in &plan.sequences {
            if s.background.name == "zurich_synth_00_a" {
                assert_eq!(s.draw.lighting, "night", "{}", s.name);
                assert_eq!(s.lighting.source, LightingSource::Table);
                assert!(s.lighting.auto.is_none());
                assert!((0.1..=0.3).contains(&s.draw.haze_a), "{}", s.draw.haze_a);
                assert_eq!(s.draw.a_loc, 1.2);
            } else {
                assert_eq!(s.draw.lighting, "day", "{}", s.name);
                assert_eq!(s.lighting.source, other_source);
                assert!(s.lighting.auto.as_ref().unwrap().value > 0.3);
                assert!(s.draw.haze_a >= 0.7);
                assert_eq!(s.draw.a_loc, 0.6);
            }
        }
    }
}

/// Run `snowkey validate r.toml` in a setup folder; (success, stderr).
fn validate(text: &str) -> (bool, String) {
    let d = setup(text);
    let o = Command::cargo_bin("snowkey")
        .unwrap()
        .current_dir(d.path())
        .args(["validate", "r.toml"])
        .output()
        .unwrap();
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// `r.toml:LINE:COL: key `KEY`` of the first occurrence of `needle` in `text`.
fn at(text: &str, needle: &str, key: &str) -> String {
    let off = text.find(needle).unwrap();
    let line = text[..off].matches('\n').count() + 1;
    let col = off - text[..off].rfind('\n').map_or(0, |i| i + 1) + 1;
    format!("r.toml:{line}:{col}: key `{key}`")
}

#[test]
fn bad_lighting_keys_fail_validation_with_their_position() {
    let with_table = |entry: &str| {
        RECIPE.replace(
            "[snow]\n",
            &format!("[background.lighting]\n{entry}\n[snow]\n"),
        )
    };
    let cases = [
        (
            with_table("zurich_synth_00_c = \"night\""),
            "\"night\"",
            "background.lighting.zurich_synth_00_c",
            "unknown sequence `zurich_synth_00_c`",
        ),
        (
            with_table("zurich_synth_00_a = \"dusk\""),
            "\"dusk\"",
            "background.lighting.zurich_synth_00_a",
            "unknown lighting `dusk` (use \"day\" or \"night\")",
        ),
        (
            format!("{RECIPE}[lighting]\nmode = \"dusk\"\n"),
            "\"dusk\"",
            "lighting.mode",
            "unknown lighting `dusk`",
        ),
        (
            format!(
                "{RECIPE}[lighting]\nmode = {{ choice = {{ values = [\"auto\", \"day\"] }} }}\n"
            ),
            "{ choice = { values = [\"auto\"",
            "lighting.mode",
            "\"auto\" cannot be drawn",
        ),
        (
            format!("{RECIPE}[lighting]\nauto_threshold = 1.5\n"),
            "1.5",
            "lighting.auto_threshold",
            "must be in (0, 1), got 1.5",
        ),
    ];
    for (text, needle, key, msg) in cases {
        let (good, err) = validate(&text);
        assert!(!good, "{text}");
        assert!(
            err.contains(&at(&text, needle, key)),
            "{err}\nwanted {}",
            at(&text, needle, key)
        );
        assert!(err.contains(msg), "{err}");
    }
    // A good table validates.
    let (good, err) = validate(&with_table("zurich_synth_00_b = \"night\""));
    assert!(good, "{err}");
}

#[test]
fn auto_and_the_table_are_for_dsec_backgrounds_only() {
    let demo =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("recipes/demo.toml"))
            .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("demo.toml");
    let check = |text: &str, needle: &str, key: &str| {
        std::fs::write(&p, text).unwrap();
        let err = snowkey::recipe::parse_str(text, &p)
            .unwrap_err()
            .to_string();
        let off = text.find(needle).unwrap();
        let line = text[..off].matches('\n').count() + 1;
        assert!(err.contains(&format!("demo.toml:{line}:")), "{err}");
        assert!(err.contains(&format!("key `{key}`")), "{err}");
    };
    let auto = demo.replace(
        "mode = { choice = { values = [\"day\", \"night\"] } }",
        "mode = \"auto\"",
    );
    assert_ne!(auto, demo);
    check(&auto, "\"auto\"", "lighting.mode");
    let table = demo.replace(
        "[snow]\n",
        "[background.lighting]\nsynth_train_00 = \"night\"\n[snow]\n",
    );
    assert_ne!(table, demo);
    check(&table, "[background.lighting]", "background.lighting");
}

#[test]
fn the_dsec_snow_recipe_lets_auto_decide() {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("recipes/dsec-snow.toml");
    let text = std::fs::read_to_string(&p).unwrap();
    let r = snowkey::recipe::parse_str(&text, &p).unwrap();
    assert_eq!(r.lighting.mode, snowkey::recipe::LightingMode::Auto);
    assert!(r.lighting.table.is_empty());
    assert_eq!(r.lighting.auto_threshold, 0.2);
    assert_eq!(r.params.night_a_loc, snowkey::recipe::Dist::Const(1.2));
}
