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
    /// `--shard auto`: the scheduler variables the shard was read from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard_from: Option<String>,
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
    let found = shard_manifests(dir)?;
    if found.is_empty() {
        return Err(PipelineError::Output {
            path: dir.to_path_buf(),
            message: "no manifest.shard-I-of-N.json to merge (run `generate --shard I/N` first)"
                .into(),
        });
    }
    union(found, dir, "copy their folders here first")
}

/// The shard manifests (`manifest.shard-I-of-N.json`) in `dir`, with their paths.
pub fn shard_manifests(dir: &Path) -> Result<Vec<(PathBuf, Manifest)>, PipelineError> {
    let rd = std::fs::read_dir(dir).map_err(|e| PipelineError::io(dir, e))?;
    let mut v = Vec::new();
    for e in rd.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with("manifest.shard-") && name.ends_with(".json") {
            v.push((e.path(), Manifest::read(&e.path())?));
        }
    }
    v.sort_by(|a, b| a.0.cmp(&b.0));
    Ok(v)
}

fn out_err(path: &Path, message: String) -> PipelineError {
    PipelineError::Output {
        path: path.to_path_buf(),
        message,
    }
}

/// Union shard manifests (each with the file it came from) into the manifest a single run
/// writes. Checks: every manifest is a shard's, one shard count, every index exactly once,
/// one recipe, no sequence in two shards. `place` and `hint` word the missing-shards error.
pub fn union(
    found: Vec<(PathBuf, Manifest)>,
    place: &Path,
    hint: &str,
) -> Result<Manifest, PipelineError> {
    let mut by_index: BTreeMap<usize, (PathBuf, Manifest)> = BTreeMap::new();
    let mut count: Option<(usize, PathBuf)> = None;
    let mut recipe: Option<(String, PathBuf)> = None;
    for (path, m) in found {
        let s = m
            .shard
            .ok_or_else(|| out_err(&path, "shard manifest without a `shard` entry".into()))?;
        match &count {
            None => count = Some((s.count, path.clone())),
            Some((n, first)) if *n != s.count => {
                return Err(out_err(
                    &path,
                    format!(
                        "shard count {} differs from {}'s {n} (shards of one run only)",
                        s.count,
                        first.display()
                    ),
                ))
            }
            Some(_) => {}
        }
        match &recipe {
            None => recipe = Some((m.recipe_hash.clone(), path.clone())),
            Some((h, first)) if *h != m.recipe_hash => {
                return Err(out_err(
                    &path,
                    format!(
                        "is of another recipe than {} (sha256 {} vs {})",
                        first.display(),
                        &m.recipe_hash[..12.min(m.recipe_hash.len())],
                        &h[..12.min(h.len())]
                    ),
                ))
            }
            Some(_) => {}
        }
        if let Some((other, _)) = by_index.get(&s.index) {
            return Err(out_err(
                &path,
                format!(
                    "shard {}/{} is also in {}",
                    s.index,
                    s.count,
                    other.display()
                ),
            ));
        }
        by_index.insert(s.index, (path, m));
    }
    let Some((n, _)) = count else {
        return Err(out_err(place, "no shard manifests to merge".into()));
    };
    let missing: Vec<String> = (0..n)
        .filter(|i| !by_index.contains_key(i))
        .map(|i| i.to_string())
        .collect();
    if !missing.is_empty() {
        return Err(out_err(
            place,
            format!("shards {} of {n} are missing ({hint})", missing.join(", ")),
        ));
    }
    let mut owner: BTreeMap<(String, String), PathBuf> = BTreeMap::new();
    for (path, m) in by_index.values() {
        let seqs = m
            .samples
            .iter()
            .map(|e| (&e.split, &e.sequence))
            .chain(m.failures.iter().map(|f| (&f.split, &f.sequence)));
        for (split, seq) in seqs {
            let k = (split.clone(), seq.clone());
            match owner.get(&k) {
                Some(p) if p != path => {
                    return Err(out_err(
                        path,
                        format!(
                            "sequence {split}/{seq} is also in {} (shards must be disjoint)",
                            p.display()
                        ),
                    ))
                }
                Some(_) => {}
                None => {
                    owner.insert(k, path.clone());
                }
            }
        }
    }
    let mut it = by_index.into_values().map(|(_, m)| m);
    let mut out = it
        .next()
        .ok_or_else(|| PipelineError::Plan("no shards".into()))?;
    for m in it {
        out.inputs.extend(m.inputs);
        out.samples.extend(m.samples);
        out.sequences.extend(m.sequences);
        out.failures.extend(m.failures);
    }
    out.shard = None;
    out.shard_from = None;
    out.normalise();
    Ok(out)
}
