//! `--shard auto`: the shard from SLURM job arrays and Kubernetes Indexed Jobs, with the
//! environment given as a map (the process environment is never touched).

use snowkey::pipeline::shard::{parse, resolve, Resolved, ShardArg, ShardError};
use snowkey::pipeline::ShardRef;
use std::collections::BTreeMap;

fn with(vars: &[(&str, &str)], arg: &str) -> Result<Resolved, ShardError> {
    let m: BTreeMap<String, String> = vars
        .iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
    resolve(parse(arg).unwrap(), &|k| m.get(k).cloned())
}

fn shard(vars: &[(&str, &str)], arg: &str) -> (usize, usize) {
    let r = with(vars, arg).unwrap();
    (r.shard.index, r.shard.count)
}

fn slurm(id: &str, min: &str, step: &str, count: &str) -> Vec<(&'static str, String)> {
    vec![
        ("SLURM_ARRAY_TASK_ID", id.into()),
        ("SLURM_ARRAY_TASK_MIN", min.into()),
        ("SLURM_ARRAY_TASK_STEP", step.into()),
        ("SLURM_ARRAY_TASK_COUNT", count.into()),
    ]
}

fn refs<'a>(v: &'a [(&'static str, String)]) -> Vec<(&'static str, &'a str)> {
    v.iter().map(|(k, s)| (*k, s.as_str())).collect()
}

#[test]
fn slurm_arrays_from_zero_from_one_and_stepped() {
    // --array=0-15
    assert_eq!(shard(&refs(&slurm("0", "0", "1", "16")), "auto"), (0, 16));
    assert_eq!(shard(&refs(&slurm("15", "0", "1", "16")), "auto"), (15, 16));
    // --array=1-16
    assert_eq!(shard(&refs(&slurm("1", "1", "1", "16")), "auto"), (0, 16));
    assert_eq!(
        shard(&refs(&slurm("16", "1", "1", "16")), "auto/16"),
        (15, 16)
    );
    // --array=10-40:10 (ids 10, 20, 30, 40)
    assert_eq!(shard(&refs(&slurm("30", "10", "10", "4")), "auto"), (2, 4));
    // COUNT absent: from MAX.
    let v = [
        ("SLURM_ARRAY_TASK_ID", "7"),
        ("SLURM_ARRAY_TASK_MIN", "1"),
        ("SLURM_ARRAY_TASK_MAX", "9"),
        ("SLURM_ARRAY_TASK_STEP", "2"),
    ];
    assert_eq!(shard(&v, "auto"), (3, 5));
    // Every task of a stepped array maps to a distinct index in 0..N.
    let got: Vec<usize> = (0..8)
        .map(|k| {
            shard(
                &refs(&slurm(&(3 + 5 * k).to_string(), "3", "5", "8")),
                "auto",
            )
            .0
        })
        .collect();
    assert_eq!(got, (0..8).collect::<Vec<_>>());
    // The source is recorded.
    let r = with(&refs(&slurm("2", "1", "1", "4")), "auto").unwrap();
    assert_eq!(r.shard, ShardRef { index: 1, count: 4 });
    assert!(r.from.unwrap().contains("SLURM_ARRAY_TASK_ID=2"));
}

#[test]
fn kubernetes_indexed_jobs_take_the_count_from_the_argument_or_the_variable() {
    assert_eq!(shard(&[("JOB_COMPLETION_INDEX", "3")], "auto/8"), (3, 8));
    assert_eq!(
        shard(
            &[("JOB_COMPLETION_INDEX", "0"), ("SNOWKEY_SHARD_COUNT", "4")],
            "auto"
        ),
        (0, 4)
    );
    let e = with(&[("JOB_COMPLETION_INDEX", "3")], "auto").unwrap_err();
    assert!(e.to_string().contains("SNOWKEY_SHARD_COUNT"), "{e}");
    let e = with(&[("JOB_COMPLETION_INDEX", "8")], "auto/8").unwrap_err();
    assert!(e.to_string().contains("JOB_COMPLETION_INDEX=8"), "{e}");
    let e = with(
        &[("JOB_COMPLETION_INDEX", "1"), ("SNOWKEY_SHARD_COUNT", "4")],
        "auto/8",
    )
    .unwrap_err();
    assert!(e.to_string().contains("SNOWKEY_SHARD_COUNT=4"), "{e}");
}

#[test]
fn fixed_shards_need_no_environment() {
    let r = with(&[("SLURM_ARRAY_TASK_ID", "5")], "1/3").unwrap();
    assert_eq!(r.shard, ShardRef { index: 1, count: 3 });
    assert_eq!(r.from, None);
    assert_eq!(parse("auto").unwrap(), ShardArg::Auto(None));
    assert_eq!(parse("auto/4").unwrap(), ShardArg::Auto(Some(4)));
    assert!(parse("3/3").unwrap_err().contains("0 <= I < N"));
    assert!(parse("auto/0").is_err());
    assert!(parse("x/2").unwrap_err().contains("`x`"));
}

#[test]
fn bad_environments_name_the_variable() {
    let msg = |vars: &[(&str, &str)], arg: &str| with(vars, arg).unwrap_err().to_string();
    assert!(msg(&[], "auto").contains("no scheduler variable"));
    assert!(msg(&[("SLURM_JOB_ID", "42")], "auto").contains("SLURM job 42 is not a job array"));
    assert!(msg(&[("SLURM_ARRAY_TASK_ID", "1")], "auto").contains("SLURM_ARRAY_TASK_MIN"));
    assert!(msg(
        &[("SLURM_ARRAY_TASK_ID", "1"), ("SLURM_ARRAY_TASK_MIN", "0")],
        "auto"
    )
    .contains("SLURM_ARRAY_TASK_COUNT"));
    assert!(msg(&refs(&slurm("x", "0", "1", "4")), "auto").contains("SLURM_ARRAY_TASK_ID=`x`"));
    // Not MIN + k * STEP, below MIN, past COUNT.
    assert!(msg(&refs(&slurm("3", "0", "2", "4")), "auto").contains("not MIN + k * STEP"));
    assert!(msg(&refs(&slurm("0", "1", "1", "4")), "auto").contains("not MIN + k * STEP"));
    assert!(msg(&refs(&slurm("4", "0", "1", "4")), "auto").contains("out of range"));
    // A list array (--array=1,4,9): COUNT disagrees with MIN..MAX.
    let list = [
        ("SLURM_ARRAY_TASK_ID", "4"),
        ("SLURM_ARRAY_TASK_MIN", "1"),
        ("SLURM_ARRAY_TASK_MAX", "9"),
        ("SLURM_ARRAY_TASK_STEP", "1"),
        ("SLURM_ARRAY_TASK_COUNT", "3"),
    ];
    assert!(msg(&list, "auto").contains("one range"));
    // auto/N against the scheduler's count.
    assert!(msg(&refs(&slurm("0", "0", "1", "4")), "auto/8").contains("auto/8"));
    // Both schedulers at once.
    let both = [("SLURM_ARRAY_TASK_ID", "0"), ("JOB_COMPLETION_INDEX", "0")];
    assert!(msg(&both, "auto").contains("both"));
}

#[test]
fn the_job_script_in_docs_cluster_md_is_the_tested_file() {
    let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let doc = std::fs::read_to_string(repo.join("docs/cluster.md")).unwrap();
    let file = std::fs::read_to_string(repo.join("scripts/slurm_generate.sbatch")).unwrap();
    let start = doc
        .find("<!-- scripts/slurm_generate.sbatch -->\n```sh\n")
        .expect("docs/cluster.md shows the job script");
    let body = &doc[start..];
    let body = &body[body.find("```sh\n").unwrap() + 6..];
    let body = &body[..body.find("```").unwrap()];
    assert_eq!(
        body, file,
        "docs/cluster.md's job script differs from the file"
    );
}
