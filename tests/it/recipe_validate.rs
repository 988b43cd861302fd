//! Recipes: every recipe in recipes/ validates (the DSEC one against a fake DSEC tree made
//! of symlinks to the shared fixture), and bad recipes fail before any work, naming the key
//! with line:column or the file.

use assert_cmd::Command;
use std::path::{Path, PathBuf};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn fixture_seq() -> PathBuf {
    repo()
        .join(std::env::var("SNOWKEY_FIXTURES").unwrap_or_else(|_| "../shared/fixtures".into()))
        .join("dsec/zurich_synth_00_a")
}

fn snowkey() -> Command {
    Command::cargo_bin("snowkey").unwrap()
}

/// A tempdir holding `dsec-snow.toml` next to DSEC/{train,test}/<seq> symlinks to the
/// fixture, snow recordings linked to a Prophesee fixture and a model file.
fn fake_dsec_tree() -> tempfile::TempDir {
    fake_dsec_tree_for("dsec-snow.toml")
}

/// The same for any recipe of `recipes/` over DSEC backgrounds.
fn fake_dsec_tree_for(name: &str) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(repo().join("recipes").join(name)).unwrap();
    std::fs::write(dir.path().join(name), &text).unwrap();
    let r = snowkey::recipe::parse_str(&text, &dir.path().join(name)).unwrap();
    let raw = repo()
        .join(std::env::var("SNOWKEY_FIXTURES").unwrap_or_else(|_| "../shared/fixtures".into()))
        .join("prophesee/evk3_gen41_evt3.raw");
    for split in &r.splits {
        for bg in &split.backgrounds {
            if let snowkey::recipe::BackgroundKind::Dsec { dir: d } = &bg.kind {
                std::fs::create_dir_all(d.parent().unwrap()).unwrap();
                std::os::unix::fs::symlink(fixture_seq(), d).unwrap();
            }
        }
        for clip in &split.snow {
            if let snowkey::recipe::ClipKind::Recording { path, .. } = &clip.kind {
                std::fs::create_dir_all(path.parent().unwrap()).unwrap();
                std::fs::copy(&raw, path).unwrap(); // copies: one file in two splits is leakage
            }
        }
    }
    if let snowkey::recipe::DepthCfg::Onnx { model, .. } = &r.depth {
        std::fs::create_dir_all(model.parent().unwrap()).unwrap();
        std::fs::write(model, b"placeholder model bytes").unwrap();
    }
    dir
}

#[test]
fn every_recipe_in_recipes_validates() {
    let mut n = 0;
    for e in std::fs::read_dir(repo().join("recipes")).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_none_or(|x| x != "toml") {
            continue;
        }
        n += 1;
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        if name == "dsec-snow.toml" {
            let tree = fake_dsec_tree();
            let out = snowkey()
                .args(["validate", "--json"])
                .arg(tree.path().join(&name))
                .assert()
                .success();
            let v: serde_json::Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
            assert_eq!(v["valid"], true);
            let splits = v["splits"].as_array().unwrap();
            let get = |s: &str, k: &str| {
                splits.iter().find(|x| x["name"] == s).unwrap()[k]
                    .as_u64()
                    .unwrap()
            };
            assert_eq!(
                (get("train", "sequences"), get("train", "samples")),
                (200, 1000)
            );
            assert_eq!(
                (get("test", "sequences"), get("test", "samples")),
                (50, 470)
            );
            assert_eq!(
                (get("train", "backgrounds"), get("test", "backgrounds")),
                (41, 12)
            );
            // 53 sequences x 5 files + 6 snow clips + the model
            assert!(v["input_files"].as_u64().unwrap() > 53 * 5 + 6);
        } else if name.starts_with("dsec-snow") {
            let tree = fake_dsec_tree_for(&name);
            snowkey()
                .arg("validate")
                .arg(tree.path().join(&name))
                .assert()
                .success();
        } else {
            snowkey().arg("validate").arg(&p).assert().success();
        }
    }
    assert!(
        n >= 3,
        "recipes/ must hold demo.toml, dsec-snow.toml and dsec-snow-simulated.toml"
    );
}

fn demo_text() -> String {
    std::fs::read_to_string(repo().join("recipes/demo.toml")).unwrap()
}

/// Write `text` as a recipe, run validate, return (success, stderr).
fn validate_text(text: &str) -> (bool, String) {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("r.toml");
    std::fs::write(&p, text).unwrap();
    let out = snowkey().arg("validate").arg(&p).output().unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn line_of(text: &str, needle: &str) -> usize {
    text.lines().position(|l| l.contains(needle)).unwrap() + 1
}

#[test]
fn typo_in_key_names_key_and_line() {
    let t = demo_text().replace("z_far_m = 100.0", "z_farr_m = 100.0");
    let (ok, err) = validate_text(&t);
    assert!(!ok);
    let line = line_of(&t, "z_farr_m");
    assert!(err.contains(&format!(":{line}:1:")), "{err}");
    assert!(err.contains("z_farr_m"), "{err}");
}

#[test]
fn wrong_type_names_key_and_line() {
    let t = demo_text().replace("seed = 7", "seed = \"seven\"");
    let (ok, err) = validate_text(&t);
    assert!(!ok);
    let line = line_of(&t, "seed = ");
    assert!(
        err.contains(&format!(":{line}:")) && err.contains("`seed`"),
        "{err}"
    );
}

#[test]
fn empty_range_names_key_and_line() {
    let t = demo_text().replace(
        "beta = { uniform = { min = 0.6, max = 1.8 } }",
        "beta = { uniform = { min = 1.8, max = 0.6 } }",
    );
    let (ok, err) = validate_text(&t);
    assert!(!ok);
    let line = line_of(&t, "beta = ");
    assert!(err.contains(&format!(":{line}:")), "{err}");
    assert!(
        err.contains("haze.beta") && err.contains("empty range"),
        "{err}"
    );
}

#[test]
fn unknown_split_is_rejected() {
    // The demo's `clips = { train = N, test = M }` line, with the test split misspelt.
    let demo = demo_text();
    let clips = demo
        .lines()
        .find(|l| l.starts_with("clips = {") && l.contains("test ="))
        .expect("the demo recipe has a `clips = { ..., test = N }` line");
    let t = demo.replace(clips, &clips.replace("test =", "tset ="));
    assert_ne!(t, demo);
    let (ok, err) = validate_text(&t);
    assert!(!ok);
    assert!(
        err.contains("unknown split `tset`") && err.contains("snow.simulator.clips"),
        "{err}"
    );
    let line = line_of(&t, "tset");
    assert!(err.contains(&format!(":{line}:")), "{err}");
}

#[test]
fn unsupported_version_is_rejected() {
    let (ok, err) = validate_text(&demo_text().replace("version = 1", "version = 2"));
    assert!(!ok);
    assert!(err.contains("`version`") && err.contains(":4:"), "{err}");
}

#[test]
fn missing_input_file_names_file() {
    let tree = fake_dsec_tree();
    let gone = tree.path().join("snow/test/snow_11.raw");
    std::fs::remove_file(&gone).unwrap();
    let out = snowkey()
        .arg("validate")
        .arg(tree.path().join("dsec-snow.toml"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(&gone.display().to_string()), "{err}");
    assert!(err.contains("snow.recordings.test"), "{err}");
}

#[test]
fn split_leakage_of_a_background_is_rejected() {
    let tree = fake_dsec_tree();
    let p = tree.path().join("dsec-snow.toml");
    let t = std::fs::read_to_string(&p)
        .unwrap()
        .replace("\"test/interlaken_00_a\"", "\"train/interlaken_00_c\"");
    std::fs::write(&p, &t).unwrap();
    let out = snowkey().arg("validate").arg(&p).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("split leakage") && err.contains("interlaken_00_c"),
        "{err}"
    );
}

#[test]
fn split_leakage_of_a_snow_clip_is_rejected() {
    let tree = fake_dsec_tree();
    let p = tree.path().join("dsec-snow.toml");
    let t = std::fs::read_to_string(&p)
        .unwrap()
        .replace("snow/test/snow_10.raw", "snow/train/snow_00.raw");
    std::fs::write(&p, &t).unwrap();
    let out = snowkey().arg("validate").arg(&p).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("split leakage") && err.contains("snow_00.raw"),
        "{err}"
    );
}

#[test]
fn disjoint_ranges_of_one_file_may_serve_two_splits() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("snow.raw");
    std::fs::copy(
        repo()
            .join(std::env::var("SNOWKEY_FIXTURES").unwrap_or_else(|_| "../shared/fixtures".into()))
            .join("prophesee/evk3_gen41_evt3.raw"),
        &rec,
    )
    .unwrap();
    let base = "version = 1\nseed = 1\n[splits.train]\nsequences = 1\n[splits.test]\nsequences = 1\n[background]\nsource = \"synthetic\"\n[background.synthetic]\nscenes = { train = 1, test = 1 }\n[snow]\nsource = \"recordings\"\n";
    let ok = format!("{base}[snow.recordings]\ntrain = [{{ path = \"snow.raw\", end_ms = 100 }}]\ntest = [{{ path = \"snow.raw\", start_ms = 100 }}]\n");
    let p = dir.path().join("ok.toml");
    std::fs::write(&p, ok).unwrap();
    snowkey().arg("validate").arg(&p).assert().success();
    let bad = format!("{base}[snow.recordings]\ntrain = [{{ path = \"snow.raw\", end_ms = 101 }}]\ntest = [{{ path = \"snow.raw\", start_ms = 100 }}]\n");
    std::fs::write(&p, bad).unwrap();
    let out = snowkey().arg("validate").arg(&p).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("split leakage"));
}

#[test]
fn unsafe_names_are_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let t = demo_text().replace("[splits.test]", "[splits.\"../escape\"]");
    let p = dir.path().join("r.toml");
    std::fs::write(&p, t).unwrap();
    let err = snowkey::recipe::load(Path::new(&p))
        .unwrap_err()
        .to_string();
    assert!(err.contains("not a plain name"), "{err}");
}

/// Regression: `error: R: cannot read the recipe: No such file ... (os error 2): No such
/// file ... (os error 2)`: the CLI printed a library error's source after a message that
/// already holds it.
#[test]
fn missing_recipe_error_says_the_cause_once() {
    let dir = tempfile::tempdir().unwrap();
    let gone = dir.path().join("gone.toml");
    let out = snowkey().arg("validate").arg(&gone).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.starts_with(&format!(
            "error: {}: cannot read the recipe: ",
            gone.display()
        )),
        "{err}"
    );
    assert_eq!(err.matches("os error 2").count(), 1, "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
}

/// `validate` opens every input and writes nothing: the folder it runs in (recipe, inputs,
/// no `<name>-out`) is the same before and after, file for file and byte for byte.
#[test]
fn validate_writes_nothing() {
    let tree = fake_dsec_tree();
    fn walk(root: &std::path::Path) -> Vec<(PathBuf, Vec<u8>)> {
        let mut out = Vec::new();
        let mut stack = vec![root.to_path_buf()];
        while let Some(d) = stack.pop() {
            for e in std::fs::read_dir(&d).unwrap() {
                let e = e.unwrap();
                let (p, ty) = (e.path(), e.file_type().unwrap());
                if ty.is_dir() {
                    stack.push(p.clone());
                }
                let bytes = if ty.is_file() {
                    std::fs::read(&p).unwrap()
                } else {
                    Vec::new()
                };
                out.push((p, bytes));
            }
        }
        out.sort();
        out
    }
    let before = walk(tree.path());
    snowkey()
        .current_dir(tree.path())
        .arg("validate")
        .arg("dsec-snow.toml")
        .assert()
        .success();
    let after = walk(tree.path());
    let names = |v: &[(PathBuf, Vec<u8>)]| v.iter().map(|(p, _)| p.clone()).collect::<Vec<_>>();
    assert_eq!(
        names(&after),
        names(&before),
        "validate created or removed files"
    );
    assert!(after == before, "validate changed a file");
}

#[test]
fn output_compression_is_checked_with_key_and_line() {
    let good = demo_text().replace(
        "layout = \"evsnow\"",
        "layout = \"evsnow\"\ncompression = \"zstd:3\"",
    );
    let (ok, err) = validate_text(&good);
    assert!(ok, "{err}");
    for bad in ["zstd:12", "brotli", "lz4:x"] {
        let t = demo_text().replace(
            "layout = \"evsnow\"",
            &format!("layout = \"evsnow\"\ncompression = \"{bad}\""),
        );
        let (ok, err) = validate_text(&t);
        assert!(!ok, "{bad} accepted");
        let line = line_of(&t, "compression = ");
        assert!(
            err.contains(&format!(":{line}:")) && err.contains("output.compression"),
            "{bad}: {err}"
        );
        assert!(err.contains(bad), "{bad}: {err}");
    }
}
