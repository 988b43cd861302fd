//! `--shard auto`: the shard `I/N` from a scheduler's environment.
//!
//! - SLURM job arrays: `SLURM_ARRAY_TASK_ID`, `SLURM_ARRAY_TASK_MIN`,
//!   `SLURM_ARRAY_TASK_STEP` (1 when absent) and `SLURM_ARRAY_TASK_COUNT` (or
//!   `SLURM_ARRAY_TASK_MAX`), so `--array=0-15`, `1-16` and `0-30:2` all give `I` in `0..N`:
//!   `I = (ID - MIN) / STEP`. Arrays that are not one arithmetic range (`--array=1,4,9`)
//!   are refused: their task ids do not map onto `0..N`.
//! - Kubernetes Indexed Jobs: `JOB_COMPLETION_INDEX`, with the count from `--shard auto/N`
//!   or `SNOWKEY_SHARD_COUNT` (set it to the Job's `completions`).
//!
//! The environment is passed in as a lookup function, so tests use maps, not the process
//! environment.

use super::ShardRef;
use thiserror::Error;

/// The variable that gives the shard count of a Kubernetes Indexed Job.
pub const COUNT_VAR: &str = "SNOWKEY_SHARD_COUNT";

#[derive(Debug, Error, PartialEq)]
pub enum ShardError {
    #[error("--shard auto: no scheduler variable is set (SLURM_ARRAY_TASK_ID of a SLURM job array, or JOB_COMPLETION_INDEX of a Kubernetes Indexed Job); outside a scheduler give --shard I/N")]
    NoScheduler,
    #[error("--shard auto: SLURM job {0} is not a job array (SLURM_ARRAY_TASK_ID is not set): submit it with --array=0-<N-1>, or give --shard I/N")]
    NotAnArray(String),
    #[error("--shard auto: {var}=`{value}` is not a non-negative integer")]
    NotANumber { var: &'static str, value: String },
    #[error("--shard auto: {var} is not set ({why})")]
    MissingVar {
        var: &'static str,
        why: &'static str,
    },
    #[error("--shard auto: inconsistent scheduler variables: {0}")]
    Inconsistent(String),
    #[error(
        "--shard auto: both SLURM_ARRAY_TASK_ID and JOB_COMPLETION_INDEX are set; give --shard I/N"
    )]
    Ambiguous,
}

/// What `--shard` asked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShardArg {
    /// `--shard I/N`.
    Fixed(ShardRef),
    /// `--shard auto` (count `None`) or `--shard auto/N`.
    Auto(Option<usize>),
}

/// A shard and where it came from (printed and recorded in the shard manifest).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Resolved {
    pub shard: ShardRef,
    /// e.g. `SLURM_ARRAY_TASK_ID=5 (MIN=1, STEP=2, COUNT=8)`; `None` for `--shard I/N`.
    pub from: Option<String>,
}

/// Parse `I/N`, `auto` or `auto/N`.
pub fn parse(s: &str) -> Result<ShardArg, String> {
    let s = s.trim();
    if s == "auto" {
        return Ok(ShardArg::Auto(None));
    }
    let (i, n) = s
        .split_once('/')
        .ok_or("use I/N (e.g. 0/4), auto or auto/N")?;
    let count: usize = n
        .trim()
        .parse()
        .map_err(|_| format!("`{n}` is not a shard count"))?;
    if count == 0 {
        return Err("the shard count must be at least 1".into());
    }
    if i.trim() == "auto" {
        return Ok(ShardArg::Auto(Some(count)));
    }
    let index: usize = i
        .trim()
        .parse()
        .map_err(|_| format!("`{i}` is not a shard index"))?;
    if index >= count {
        return Err(format!("shard {index}/{count}: need 0 <= I < N"));
    }
    Ok(ShardArg::Fixed(ShardRef { index, count }))
}

fn num(
    env: &dyn Fn(&str) -> Option<String>,
    var: &'static str,
) -> Result<Option<usize>, ShardError> {
    match env(var) {
        None => Ok(None),
        Some(v) => v
            .trim()
            .parse()
            .map(Some)
            .map_err(|_| ShardError::NotANumber { var, value: v }),
    }
}

/// Resolve `arg` against the environment `env` (`std::env::var(..).ok()` in the CLI).
pub fn resolve(
    arg: ShardArg,
    env: &dyn Fn(&str) -> Option<String>,
) -> Result<Resolved, ShardError> {
    let want = match arg {
        ShardArg::Fixed(shard) => return Ok(Resolved { shard, from: None }),
        ShardArg::Auto(n) => n,
    };
    let slurm = env("SLURM_ARRAY_TASK_ID").is_some();
    let k8s = env("JOB_COMPLETION_INDEX").is_some();
    let r = match (slurm, k8s) {
        (true, true) => return Err(ShardError::Ambiguous),
        (true, false) => slurm_shard(env)?,
        (false, true) => k8s_shard(env, want)?,
        (false, false) => {
            return Err(match env("SLURM_JOB_ID") {
                Some(id) => ShardError::NotAnArray(id),
                None => ShardError::NoScheduler,
            })
        }
    };
    if let Some(n) = want {
        if n != r.shard.count {
            return Err(ShardError::Inconsistent(format!(
                "--shard auto/{n} but the scheduler runs {} tasks ({})",
                r.shard.count,
                r.from.as_deref().unwrap_or("")
            )));
        }
    }
    Ok(r)
}

fn slurm_shard(env: &dyn Fn(&str) -> Option<String>) -> Result<Resolved, ShardError> {
    let id = num(env, "SLURM_ARRAY_TASK_ID")?.unwrap_or(0);
    let min = num(env, "SLURM_ARRAY_TASK_MIN")?.ok_or(ShardError::MissingVar {
        var: "SLURM_ARRAY_TASK_MIN",
        why: "SLURM sets it in every array task; without it the first task id is unknown",
    })?;
    let step = num(env, "SLURM_ARRAY_TASK_STEP")?.unwrap_or(1);
    let max = num(env, "SLURM_ARRAY_TASK_MAX")?;
    let count = num(env, "SLURM_ARRAY_TASK_COUNT")?;
    if step == 0 {
        return Err(ShardError::Inconsistent("SLURM_ARRAY_TASK_STEP=0".into()));
    }
    let from = format!(
        "SLURM_ARRAY_TASK_ID={id} (MIN={min}, STEP={step}{}{})",
        max.map_or(String::new(), |m| format!(", MAX={m}")),
        count.map_or(String::new(), |c| format!(", COUNT={c}"))
    );
    if id < min || (id - min) % step != 0 {
        return Err(ShardError::Inconsistent(format!(
            "{from}: the task id is not MIN + k * STEP"
        )));
    }
    let span = match max {
        Some(m) if m < min => {
            return Err(ShardError::Inconsistent(format!("{from}: MAX < MIN")));
        }
        Some(m) => Some((m - min) / step + 1),
        None => None,
    };
    let count = match (count, span) {
        (Some(c), Some(s)) if c != s => {
            return Err(ShardError::Inconsistent(format!(
                "{from}: COUNT={c} tasks but MIN..MAX by STEP holds {s} ids; the array must be one range (--array=A-B or A-B:S), not a list"
            )));
        }
        (Some(c), _) => c,
        (None, Some(s)) => s,
        (None, None) => {
            return Err(ShardError::MissingVar {
                var: "SLURM_ARRAY_TASK_COUNT",
                why: "nor SLURM_ARRAY_TASK_MAX: the number of tasks is unknown",
            })
        }
    };
    let index = (id - min) / step;
    if count == 0 || index >= count {
        return Err(ShardError::Inconsistent(format!(
            "{from}: task {index} of {count} is out of range"
        )));
    }
    Ok(Resolved {
        shard: ShardRef { index, count },
        from: Some(from),
    })
}

fn k8s_shard(
    env: &dyn Fn(&str) -> Option<String>,
    want: Option<usize>,
) -> Result<Resolved, ShardError> {
    let index = num(env, "JOB_COMPLETION_INDEX")?.unwrap_or(0);
    let var = num(env, COUNT_VAR)?;
    let count = match (want, var) {
        (Some(a), Some(b)) if a != b => {
            return Err(ShardError::Inconsistent(format!(
                "--shard auto/{a} but {COUNT_VAR}={b}"
            )))
        }
        (Some(n), _) | (None, Some(n)) => n,
        (None, None) => {
            return Err(ShardError::MissingVar {
                var: COUNT_VAR,
                why: "a Kubernetes Indexed Job does not tell its completions: give --shard auto/N or set it to the Job's completions",
            })
        }
    };
    let from = format!(
        "JOB_COMPLETION_INDEX={index} (count {count}{})",
        if var.is_some() {
            format!(" from {COUNT_VAR}")
        } else {
            String::new()
        }
    );
    if count == 0 || index >= count {
        return Err(ShardError::Inconsistent(format!(
            "{from}: index {index} out of range 0..{count}"
        )));
    }
    Ok(Resolved {
        shard: ShardRef { index, count },
        from: Some(from),
    })
}
