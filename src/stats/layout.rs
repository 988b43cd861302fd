//! Find the samples of a dataset folder in either layout (spec/dataset.md):
//!
//! * EVSnow (default): `<root>/<split>/<sequence>/{masked_images,gt_images,mask}/<name>.png`,
//!   `events/events_<name>.h5`, `meta/<name>.json`.
//! * DSEC-like: `<root>/<split>/<sequence>/images/left/{snowy,gt,mask}/<name>.png`, one
//!   `events/left/events.h5` per sequence (`events/{x,y,t,p[,label]}`, `ms_to_idx`,
//!   `t_offset`), `images/left/exposure_timestamps.txt`, `meta/<name>.json`.
//!
//! Only the snowy and ground-truth images are required; events, masks and metadata are
//! read when present.

use super::StatsError;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// The two dataset layouts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Layout {
    Evsnow,
    DsecLike,
}

impl std::fmt::Display for Layout {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Layout::Evsnow => "evsnow",
            Layout::DsecLike => "dsec-like",
        })
    }
}

/// Where a sample's events are.
#[derive(Debug, Clone, PartialEq)]
pub enum EventsRef {
    /// EVSnow: one file per sample, datasets at the root.
    PerSample(PathBuf),
    /// DSEC-like: the sequence's file; the window comes from meta or exposure timestamps.
    Sequence {
        path: PathBuf,
        /// Row of the frame in `exposure_timestamps.txt` (file order of the images).
        frame_index: usize,
        exposures: Option<PathBuf>,
    },
    None,
}

/// The files of one sample.
#[derive(Debug, Clone, PartialEq)]
pub struct SampleFiles {
    pub split: String,
    pub sequence: String,
    pub name: String,
    pub snowy: PathBuf,
    pub gt: PathBuf,
    pub mask: Option<PathBuf>,
    pub events: EventsRef,
    pub meta: Option<PathBuf>,
}

impl SampleFiles {
    /// `split/sequence/name`.
    pub fn id(&self) -> String {
        format!("{}/{}/{}", self.split, self.sequence, self.name)
    }
}

/// The samples of a dataset, sorted by (split, sequence, name).
#[derive(Debug, Clone)]
pub struct DatasetIndex {
    pub root: PathBuf,
    pub layout: Layout,
    pub samples: Vec<SampleFiles>,
}

impl DatasetIndex {
    /// Split names in order.
    pub fn splits(&self) -> Vec<String> {
        let s: BTreeSet<&str> = self.samples.iter().map(|s| s.split.as_str()).collect();
        s.into_iter().map(String::from).collect()
    }
}

/// Folders of the dataset root that are not splits.
const NOT_SPLITS: &[&str] = &["stats", "splits", "meta", "predictions"];

fn subdirs(dir: &Path) -> Result<Vec<(String, PathBuf)>, StatsError> {
    let rd = std::fs::read_dir(dir).map_err(|e| StatsError::io(dir, e))?;
    let mut out = Vec::new();
    for entry in rd {
        let entry = entry.map_err(|e| StatsError::io(dir, e))?;
        let p = entry.path();
        if p.is_dir() {
            if let Some(n) = p.file_name().and_then(|n| n.to_str()) {
                if !n.starts_with('.') {
                    out.push((n.to_string(), p));
                }
            }
        }
    }
    out.sort();
    Ok(out)
}

/// Stems of the `*.png` files of a folder (empty if it does not exist).
fn png_stems(dir: &Path) -> Result<BTreeSet<String>, StatsError> {
    let mut out = BTreeSet::new();
    if !dir.is_dir() {
        return Ok(out);
    }
    for entry in std::fs::read_dir(dir).map_err(|e| StatsError::io(dir, e))? {
        let p = entry.map_err(|e| StatsError::io(dir, e))?.path();
        if p.extension().and_then(|e| e.to_str()) == Some("png") {
            if let Some(s) = p.file_stem().and_then(|s| s.to_str()) {
                out.insert(s.to_string());
            }
        }
    }
    Ok(out)
}

fn layout_of(seq: &Path) -> Option<Layout> {
    if seq.join("masked_images").is_dir() || seq.join("gt_images").is_dir() {
        Some(Layout::Evsnow)
    } else if seq.join("images/left/snowy").is_dir() || seq.join("images/left/gt").is_dir() {
        Some(Layout::DsecLike)
    } else {
        None
    }
}

/// Scan a dataset folder. Fails with every problem found (not just the first) when the
/// folder is in neither layout or a sequence is incomplete.
pub fn scan(root: &Path) -> Result<DatasetIndex, StatsError> {
    if !root.is_dir() {
        return Err(StatsError::NotADataset {
            root: root.to_path_buf(),
            problems: vec!["is not a folder".into()],
        });
    }
    let mut problems = Vec::new();
    let mut samples = Vec::new();
    let mut layouts = BTreeSet::new();
    for (split, split_dir) in subdirs(root)? {
        if NOT_SPLITS.contains(&split.as_str()) {
            continue;
        }
        for (seq, seq_dir) in subdirs(&split_dir)? {
            match layout_of(&seq_dir) {
                Some(l) => {
                    layouts.insert(l);
                    let found = match l {
                        Layout::Evsnow => scan_evsnow(&split, &seq, &seq_dir, &mut problems)?,
                        Layout::DsecLike => scan_dsec(&split, &seq, &seq_dir, &mut problems)?,
                    };
                    samples.extend(found);
                }
                None => problems.push(format!(
                    "{}: neither `masked_images/` + `gt_images/` (EVSnow layout) nor `images/left/snowy/` + `images/left/gt/` (DSEC-like layout)",
                    seq_dir.display()
                )),
            }
        }
    }
    if layouts.len() > 1 {
        problems.push("mixes the EVSnow and the DSEC-like layouts; use one per dataset".into());
    }
    if samples.is_empty() && problems.is_empty() {
        problems.push(
            "holds no samples: expected <split>/<sequence>/masked_images/<name>.png (EVSnow layout) or <split>/<sequence>/images/left/snowy/<name>.png (DSEC-like layout)"
                .into(),
        );
    }
    if !problems.is_empty() {
        return Err(StatsError::NotADataset {
            root: root.to_path_buf(),
            problems,
        });
    }
    let layout = layouts.into_iter().next().unwrap_or(Layout::Evsnow);
    Ok(DatasetIndex {
        root: root.to_path_buf(),
        layout,
        samples,
    })
}

/// Names present in both folders; the others become problems.
fn paired(
    a_dir: &Path,
    b_dir: &Path,
    problems: &mut Vec<String>,
) -> Result<Vec<String>, StatsError> {
    let a = png_stems(a_dir)?;
    let b = png_stems(b_dir)?;
    for n in a.difference(&b) {
        problems.push(format!(
            "{}: missing {n}.png (present in {})",
            b_dir.display(),
            a_dir.display()
        ));
    }
    for n in b.difference(&a) {
        problems.push(format!(
            "{}: missing {n}.png (present in {})",
            a_dir.display(),
            b_dir.display()
        ));
    }
    Ok(a.intersection(&b).cloned().collect())
}

fn opt(p: PathBuf) -> Option<PathBuf> {
    p.is_file().then_some(p)
}

fn scan_evsnow(
    split: &str,
    seq: &str,
    dir: &Path,
    problems: &mut Vec<String>,
) -> Result<Vec<SampleFiles>, StatsError> {
    let names = paired(&dir.join("masked_images"), &dir.join("gt_images"), problems)?;
    Ok(names
        .into_iter()
        .map(|n| {
            let ev = dir.join("events").join(format!("events_{n}.h5"));
            SampleFiles {
                split: split.into(),
                sequence: seq.into(),
                snowy: dir.join("masked_images").join(format!("{n}.png")),
                gt: dir.join("gt_images").join(format!("{n}.png")),
                mask: opt(dir.join("mask").join(format!("{n}.png"))),
                events: if ev.is_file() {
                    EventsRef::PerSample(ev)
                } else {
                    EventsRef::None
                },
                meta: opt(dir.join("meta").join(format!("{n}.json"))),
                name: n,
            }
        })
        .collect())
}

fn scan_dsec(
    split: &str,
    seq: &str,
    dir: &Path,
    problems: &mut Vec<String>,
) -> Result<Vec<SampleFiles>, StatsError> {
    let img = dir.join("images/left");
    let names = paired(&img.join("snowy"), &img.join("gt"), problems)?;
    let ev = dir.join("events/left/events.h5");
    let exposures = opt(img.join("exposure_timestamps.txt"));
    Ok(names
        .into_iter()
        .enumerate()
        .map(|(i, n)| SampleFiles {
            split: split.into(),
            sequence: seq.into(),
            snowy: img.join("snowy").join(format!("{n}.png")),
            gt: img.join("gt").join(format!("{n}.png")),
            mask: opt(img.join("mask").join(format!("{n}.png"))),
            events: if ev.is_file() {
                EventsRef::Sequence {
                    path: ev.clone(),
                    // Row i of the sequence files: DSEC pairs the sorted images with the
                    // lines of the timestamp files (names need not start at 000000).
                    frame_index: i,
                    exposures: exposures.clone(),
                }
            } else {
                EventsRef::None
            },
            meta: opt(dir.join("meta").join(format!("{n}.json"))),
            name: n,
        })
        .collect())
}
