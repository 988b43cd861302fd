//! The sequence step of the DSEC-like layout: once every sample of an output sequence is
//! complete, its sequence-level files (`events/left/events.h5` over the whole sequence,
//! timestamps, exposures, identity rectify map, calibration) are assembled from the
//! samples, deterministically, each written to a temp name and renamed, with the record
//! `sequence.json` last. A resume (or a second run over the same folder) redoes only this
//! step, and only when the record does not match the samples or the files.

use super::plan::SequencePlan;
use super::sample::SampleHashes;
use super::sources::Sources;
use super::{write_file_atomic, PipelineError};
use crate::dataset::dsec::{self, SeqSample};
use crate::dataset::sha256_file;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// `sequence.json`: what the sequence files were built from, and their hashes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SequenceRecord {
    pub recipe_hash: String,
    /// `meta/<name>.json` -> sha256 of every sample of the sequence.
    pub samples: BTreeMap<String, String>,
    /// Sequence-level file -> sha256.
    pub files: BTreeMap<String, String>,
    /// Events in `events/left/events.h5`.
    pub events: u64,
}

/// The sequence-level files, in the order they are written.
pub const FILES: [&str; 5] = [
    dsec::EVENTS,
    dsec::RECTIFY_MAP,
    dsec::TIMESTAMPS,
    dsec::EXPOSURES,
    dsec::CAM_TO_CAM,
];

fn read_record(dir: &Path) -> Option<SequenceRecord> {
    let b = std::fs::read(dir.join(dsec::RECORD)).ok()?;
    serde_json::from_slice(&b).ok()
}

/// Whether the record in `dir` matches `metas` and every file it lists.
fn up_to_date(
    dir: &Path,
    recipe_hash: &str,
    metas: &BTreeMap<String, String>,
) -> Option<SequenceRecord> {
    let r = read_record(dir)?;
    if r.recipe_hash != recipe_hash || &r.samples != metas {
        return None;
    }
    for (rel, h) in &r.files {
        if sha256_file(&dir.join(rel)).ok()? != *h {
            return None;
        }
    }
    Some(r)
}

/// Remove temp files a killed run left in the sequence's folders.
fn sweep_temps(dir: &Path) {
    for sub in ["", "events/left", "images", "images/left", "calibration"] {
        let Ok(rd) = std::fs::read_dir(dir.join(sub)) else {
            continue;
        };
        for e in rd.flatten() {
            let n = e.file_name().to_string_lossy().into_owned();
            if n.starts_with('.') && n.ends_with(".partial") {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}

/// An incomplete sequence has no sequence-level files: remove them (and the record).
pub fn invalidate(dir: &Path) {
    let _ = std::fs::remove_file(dir.join(dsec::RECORD));
    for f in FILES {
        let _ = std::fs::remove_file(dir.join(f));
    }
    sweep_temps(dir);
}

/// Build (or keep, when up to date) the sequence files of `seq` in `dir` from its complete
/// samples (`hashes`: name -> the sample's hashes). Returns the files' hashes, the record
/// included.
pub fn finish(
    sources: &Sources,
    seq: &SequencePlan,
    dir: &Path,
    hashes: &BTreeMap<String, SampleHashes>,
) -> Result<BTreeMap<String, String>, PipelineError> {
    let recipe = sources.recipe;
    let mut metas = BTreeMap::new();
    for sp in &seq.samples {
        let rel = dsec::meta(&sp.name);
        let h = hashes
            .get(&sp.name)
            .and_then(|h| h.get(&rel))
            .ok_or_else(|| {
                PipelineError::Stage(format!(
                    "{}: sample {} is not complete",
                    dir.display(),
                    sp.name
                ))
            })?;
        metas.insert(rel, h.clone());
    }
    let record = match up_to_date(dir, &recipe.hash, &metas) {
        Some(r) => r,
        None => build(sources, seq, dir, metas)?,
    };
    let mut out = record.files.clone();
    let bytes = std::fs::read(dir.join(dsec::RECORD))
        .map_err(|e| PipelineError::io(&dir.join(dsec::RECORD), e))?;
    out.insert(
        dsec::RECORD.into(),
        crate::dataset::sample::sha256_bytes(&bytes),
    );
    Ok(out)
}

fn build(
    sources: &Sources,
    seq: &SequencePlan,
    dir: &Path,
    metas: BTreeMap<String, String>,
) -> Result<SequenceRecord, PipelineError> {
    invalidate(dir);
    let mut samples: Vec<SeqSample> = seq
        .samples
        .iter()
        .map(|s| SeqSample {
            name: s.name.clone(),
            frame_t: s.frame_t,
            exposure: s.exposure,
            window: s.window,
            part: dir.join(dsec::part(&s.name)),
        })
        .collect();
    dsec::order(&mut samples);
    let mkdir = |rel: &str| {
        let p = dir.join(rel);
        match p.parent() {
            Some(d) => std::fs::create_dir_all(d).map_err(|e| PipelineError::io(d, e)),
            None => Ok(()),
        }
    };
    mkdir(dsec::EVENTS)?;
    let comp = sources.recipe.compression.unwrap_or_default();
    let events = dsec::write_events(&dir.join(dsec::EVENTS), &samples, comp)?;
    let bg = sources.background(&seq.background)?;
    dsec::write_identity_rectify_map(&dir.join(dsec::RECTIFY_MAP), bg.rectify.size)?;
    write_file_atomic(
        &dir.join(dsec::TIMESTAMPS),
        dsec::timestamps_text(&samples).as_bytes(),
    )?;
    write_file_atomic(
        &dir.join(dsec::EXPOSURES),
        dsec::exposures_text(&samples).as_bytes(),
    )?;
    let yaml = dsec::identity_cam_to_cam(&bg.calib.cam_rect0, bg.calib.q_events.as_ref());
    write_file_atomic(&dir.join(dsec::CAM_TO_CAM), yaml.as_bytes())?;
    let mut files = BTreeMap::new();
    for f in FILES {
        files.insert(f.to_string(), sha256_file(&dir.join(f))?);
    }
    let record = SequenceRecord {
        recipe_hash: sources.recipe.hash.clone(),
        samples: metas,
        files,
        events,
    };
    let mut bytes =
        serde_json::to_vec_pretty(&record).map_err(|e| PipelineError::Stage(e.to_string()))?;
    bytes.push(b'\n');
    write_file_atomic(&dir.join(dsec::RECORD), &bytes)?;
    Ok(record)
}
