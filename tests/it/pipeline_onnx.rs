//! `[depth] source = "onnx"` in `generate`: one session per worker thread, and the dataset
//! is byte-identical for --jobs 1 and 2 (needs ORT_DYLIB_PATH, as `make test` sets it).

use crate::pipeline_common::*;

use std::path::Path;
use std::process::Command;

fn python() -> String {
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
    std::env::var("SNOWKEY_PYTHON").unwrap_or_else(|_| {
        if venv.is_file() {
            venv.display().to_string()
        } else {
            "python3".into()
        }
    })
}

#[test]
fn onnx_depth_gives_identical_datasets_for_jobs_1_and_2() {
    let d = setup(&RECIPE.replace(
        "[depth]\nsource = \"dsec-disparity\"\n",
        "[depth]\nsource = \"onnx\"\nmodel = \"tiny.onnx\"\npreset = \"dpt\"\nthreads = 1\n",
    ));
    let st = Command::new(python())
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("py/make_tiny_dpt.py"))
        .arg("--out")
        .arg(d.path().join("tiny.onnx"))
        .output()
        .expect("run python (set SNOWKEY_PYTHON or `make venv`)");
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    ok(d.path(), &["--out", "j1/ds", "--jobs", "1", "--no-stats"]);
    ok(d.path(), &["--out", "j2/ds", "--jobs", "2", "--no-stats"]);
    assert_eq!(samples_in(&d.path().join("j1/ds")), 6);
    assert_same(&d.path().join("j1/ds"), &d.path().join("j2/ds"));
    let m = std::fs::read_to_string(
        d.path()
            .join("j2/ds/train/zurich_synth_00_a_s000/meta")
            .read_dir()
            .unwrap()
            .next()
            .unwrap()
            .unwrap()
            .path(),
    )
    .unwrap();
    assert!(m.contains("\"depth_source\": \"onnx\""), "{m}");
}
