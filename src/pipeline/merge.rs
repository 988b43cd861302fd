//! `snowkey merge OUT SHARD_DIR...`: the shards' files hard-linked (or moved) into `OUT`,
//! then `manifest.json`, `splits/` and `stats/` as a single run writes them.
//!
//! Every check runs before anything is linked: each folder holds shard manifests, they
//! are of one recipe (the shards' `recipe.toml` files are the same bytes) and one shard
//! count, every shard is there exactly once, the shards' sequences are disjoint, every
//! file a manifest lists exists, and `OUT` is new or empty. If one fails, nothing is
//! written and the shards are untouched.
//!
//! Files are hard links by default (no bytes copied; a later rewrite of a shard file by
//! snowkey replaces it by rename, so the merged file keeps its bytes). Across file
//! systems a hard link is impossible: those files are copied (and counted as such).
//! [`MergeMode::Move`] renames instead, emptying the shards.

use super::cache::is_temporary;
use super::manifest::{self, Manifest};
use super::{finalize, PipelineError, Progress};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// How the files get into `OUT`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MergeMode {
    /// Hard links (copies only across file systems).
    Link,
    /// Renames (copies only across file systems; the shard keeps those).
    Move,
}

/// What a merge did.
#[derive(Debug, Clone)]
pub struct MergeReport {
    pub shards: usize,
    pub samples: usize,
    pub linked: usize,
    pub moved: usize,
    /// Copied because source and `OUT` are on different file systems.
    pub copied: usize,
    pub manifest: PathBuf,
    pub stats: Option<PathBuf>,
}

fn err(path: &Path, message: impl Into<String>) -> PipelineError {
    PipelineError::Output {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// Root files every shard has alike (taken from the first shard).
const COMMON: [&str; 3] = [
    "recipe.toml",
    ".snowkey/dataset.json",
    ".snowkey/recipe.resolved.json",
];

/// Whether a shard's file (relative path) belongs in the merged dataset.
fn wanted(rel: &str) -> bool {
    let top = rel.split('/').next().unwrap_or("");
    if rel.split('/').any(is_temporary) {
        return false;
    }
    if top == ".snowkey" {
        return COMMON.contains(&rel);
    }
    !(top == "splits" || top == "stats" || (top == rel && top.starts_with("manifest")))
}

fn walk(root: &Path, rel: &str, out: &mut Vec<String>) -> Result<(), PipelineError> {
    let dir = root.join(rel);
    let rd = std::fs::read_dir(&dir).map_err(|e| PipelineError::io(&dir, e))?;
    for e in rd {
        let e = e.map_err(|er| PipelineError::io(&dir, er))?;
        let name = e.file_name().to_string_lossy().into_owned();
        let r = if rel.is_empty() {
            name
        } else {
            format!("{rel}/{name}")
        };
        let t = e
            .file_type()
            .map_err(|er| PipelineError::io(&e.path(), er))?;
        if t.is_dir() {
            if r == ".snowkey" || wanted(&r) {
                walk(root, &r, out)?;
            }
        } else if wanted(&r) {
            out.push(r);
        }
    }
    Ok(())
}

/// Merge the shard folders `shards` into `out` (see the module doc).
pub fn merge_shards(
    out: &Path,
    shards: &[PathBuf],
    mode: MergeMode,
    with_stats: bool,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<MergeReport, PipelineError> {
    if shards.is_empty() {
        return Err(PipelineError::Plan("merge: no shard folders given".into()));
    }
    // 1. The shard manifests, checked together.
    let mut found = Vec::new();
    let mut folder_of: BTreeMap<PathBuf, usize> = BTreeMap::new();
    for (k, d) in shards.iter().enumerate() {
        if !d.is_dir() {
            return Err(err(d, "is not a folder (give the shards' --out folders)"));
        }
        let ms = manifest::shard_manifests(d)?;
        if ms.is_empty() {
            return Err(err(
                d,
                "holds no manifest.shard-I-of-N.json: not a finished `generate --shard` folder",
            ));
        }
        for (p, m) in ms {
            folder_of.insert(p.clone(), k);
            found.push((p, m));
        }
    }
    let owners: Vec<(usize, Manifest)> = found
        .iter()
        .map(|(p, m)| (folder_of[p], m.clone()))
        .collect();
    let merged = manifest::union(found, out, "give every shard's folder")?;
    // 2. One recipe, the same bytes in every shard.
    let recipe_path = shards[0].join("recipe.toml");
    let recipe = crate::recipe::load(&recipe_path)?;
    if recipe.hash != merged.recipe_hash {
        return Err(err(
            &recipe_path,
            "is not the recipe its shard manifest names (edited after the run?)",
        ));
    }
    for d in &shards[1..] {
        let p = d.join("recipe.toml");
        let b = std::fs::read(&p).map_err(|e| PipelineError::io(&p, e))?;
        if b != recipe.text.as_bytes() {
            return Err(err(&p, format!("differs from {}", recipe_path.display())));
        }
    }
    // 3. The destination: new or empty, and none of the shards.
    let non_empty = std::fs::read_dir(out)
        .map(|mut d| d.next().is_some())
        .unwrap_or(false);
    if non_empty {
        return Err(err(out, "exists and is not empty; merge into a new folder"));
    }
    // 4. The plan: every file of every shard, no path twice, every listed file present.
    let mut plan: BTreeMap<String, PathBuf> = BTreeMap::new();
    for (k, d) in shards.iter().enumerate() {
        let mut files = Vec::new();
        walk(d, "", &mut files)?;
        for rel in files {
            if let Some(first) = plan.get(&rel) {
                if COMMON.contains(&rel.as_str()) {
                    continue;
                }
                return Err(err(
                    &d.join(&rel),
                    format!(
                        "is also in {} (shards must hold disjoint sequences)",
                        first.display()
                    ),
                ));
            }
            plan.insert(rel.clone(), d.join(&rel));
        }
        for (_, m) in owners.iter().filter(|(o, _)| *o == k) {
            let listed = m
                .samples
                .iter()
                .map(|e| (&e.split, &e.sequence, &e.hashes))
                .chain(
                    m.sequences
                        .iter()
                        .map(|e| (&e.split, &e.sequence, &e.hashes)),
                );
            for (split, seq, hashes) in listed {
                for f in hashes.keys() {
                    let p = d.join(split).join(seq).join(f);
                    if !p.is_file() {
                        return Err(err(&p, "is listed in the shard manifest but missing"));
                    }
                }
            }
        }
    }
    for c in COMMON {
        if !plan.contains_key(c) {
            return Err(err(
                &shards[0].join(c),
                "missing (not a snowkey output folder?)",
            ));
        }
    }
    // 5. Link (or move) everything.
    progress(Progress::Finishing(format!("linking {} files", plan.len())));
    let (mut linked, mut moved, mut copied) = (0, 0, 0);
    for (rel, src) in &plan {
        let dst = out.join(rel);
        if let Some(p) = dst.parent() {
            std::fs::create_dir_all(p).map_err(|e| PipelineError::io(p, e))?;
        }
        let r = match mode {
            MergeMode::Link => std::fs::hard_link(src, &dst),
            MergeMode::Move => std::fs::rename(src, &dst),
        };
        match r {
            Ok(()) if mode == MergeMode::Link => linked += 1,
            Ok(()) => moved += 1,
            Err(e) if e.kind() == std::io::ErrorKind::CrossesDevices => {
                std::fs::copy(src, &dst).map_err(|e| PipelineError::io(&dst, e))?;
                copied += 1;
            }
            Err(e) => return Err(PipelineError::io(src, e)),
        }
    }
    // 6. The root outputs.
    let (manifest, stats) = finalize(&recipe, out, &merged, with_stats, progress)?;
    Ok(MergeReport {
        shards: shards.len(),
        samples: merged.samples.len(),
        linked,
        moved,
        copied,
        manifest,
        stats,
    })
}
