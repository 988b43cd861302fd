//! `manifest.json`: toolkit version, recipe hash, input files with sizes and content
//! hashes, every sample with the hashes of its outputs. Shards write
//! `manifest.shard-I-of-N.json`; [`merge`] unions them into the `manifest.json` a single
//! run would have written (byte for byte).

use super::PipelineError;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub snowkey_version: String,
    pub recipe_hash: String,
    pub recipe_name: String,
    pub layout: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<ShardRef>,
    pub inputs: Vec<InputEntry>,
    pub samples: Vec<SampleEntry>,
    /// DSEC-like layout: the sequence-level files of every complete sequence.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sequences: Vec<SequenceEntry>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub failures: Vec<FailureEntry>,
    /// The recipe's `[report] bands`, for `snowkey stats` (stats::bands).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub report_bands: Vec<crate::stats::bands::Band>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ShardRef {
    pub index: usize,
    pub count: usize,
}

#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct InputEntry {
    pub path: String,
    pub size: u64,
    pub sha256: String,
}

#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct SampleEntry {
    pub split: String,
    pub sequence: String,
    pub name: String,
    pub hashes: BTreeMap<String, String>,
}

/// The sequence-level files of a sequence (DSEC-like layout), with their hashes.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct SequenceEntry {
    pub split: String,
    pub sequence: String,
    pub hashes: BTreeMap<String, String>,
}

#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct FailureEntry {
    pub split: String,
    pub sequence: String,
    pub name: String,
    pub error: String,
}

/// File name of a manifest (`manifest.json`, or the shard's).
pub fn file_name(shard: Option<ShardRef>) -> String {
    match shard {
        None => "manifest.json".into(),
        Some(s) => format!("manifest.shard-{}-of-{}.json", s.index, s.count),
    }
}

impl Manifest {
    /// Sort everything so the bytes do not depend on completion order.
    pub fn normalise(&mut self) {
        self.inputs.sort();
        self.inputs.dedup();
        self.samples.sort();
        self.sequences.sort();
        self.failures.sort();
    }

    pub fn write(&self, dir: &Path) -> Result<PathBuf, PipelineError> {
        let p = dir.join(file_name(self.shard));
        let mut bytes =
            serde_json::to_vec_pretty(self).map_err(|e| PipelineError::Stage(e.to_string()))?;
        bytes.push(b'\n');
        super::write_file_atomic(&p, &bytes)?;
        Ok(p)
    }

    pub fn read(path: &Path) -> Result<Self, PipelineError> {
        let text = std::fs::read(path).map_err(|e| PipelineError::io(path, e))?;
        serde_json::from_slice(&text).map_err(|e| PipelineError::Output {
            path: path.to_path_buf(),
            message: format!("not a snowkey manifest: {e}"),
        })
    }
}

/// Union the shard manifests found in `dir` into one manifest. All shards of one count
/// must be present and of one recipe.
pub fn merge(dir: &Path) -> Result<Manifest, PipelineError> {
    let mut found: BTreeMap<usize, Manifest> = BTreeMap::new();
    let mut count = None;
    let rd = std::fs::read_dir(dir).map_err(|e| PipelineError::io(dir, e))?;
    for e in rd.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if !(name.starts_with("manifest.shard-") && name.ends_with(".json")) {
            continue;
        }
        let m = Manifest::read(&e.path())?;
        let s = m.shard.ok_or_else(|| PipelineError::Output {
            path: e.path(),
            message: "shard manifest without a `shard` entry".into(),
        })?;
        if *count.get_or_insert(s.count) != s.count {
            return Err(PipelineError::Output {
                path: e.path(),
                message: format!(
                    "shard count {} differs from the other manifests' {}",
                    s.count,
                    count.unwrap_or(0)
                ),
            });
        }
        found.insert(s.index, m);
    }
    let n = count.ok_or_else(|| PipelineError::Output {
        path: dir.to_path_buf(),
        message: "no manifest.shard-I-of-N.json to merge (run `generate --shard I/N` first)".into(),
    })?;
    let missing: Vec<String> = (0..n)
        .filter(|i| !found.contains_key(i))
        .map(|i| i.to_string())
        .collect();
    if !missing.is_empty() {
        return Err(PipelineError::Output {
            path: dir.to_path_buf(),
            message: format!(
                "shards {} of {n} are missing (copy their folders here first)",
                missing.join(", ")
            ),
        });
    }
    let mut it = found.into_values();
    let mut out = it
        .next()
        .ok_or_else(|| PipelineError::Plan("no shards".into()))?;
    for m in it {
        if m.recipe_hash != out.recipe_hash {
            return Err(PipelineError::Output {
                path: dir.to_path_buf(),
                message: format!(
                    "shard manifests of different recipes ({} vs {})",
                    out.recipe_hash, m.recipe_hash
                ),
            });
        }
        out.inputs.extend(m.inputs);
        out.samples.extend(m.samples);
        out.sequences.extend(m.sequences);
        out.failures.extend(m.failures);
    }
    out.shard = None;
    out.normalise();
    Ok(out)
}
