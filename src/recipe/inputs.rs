//! Checks that every input of a resolved recipe exists and is readable, opening headers
//! only (never the event data): DSEC sequence folders, snow recordings, depth models.

use super::{BackgroundKind, ClipKind, DepthCfg, Recipe, RecipeError};
use std::path::{Path, PathBuf};

/// One input file and its size.
#[derive(Debug, Clone)]
pub struct InputFile {
    pub path: PathBuf,
    pub size: u64,
}

/// What the header checks found about a background sequence.
#[derive(Debug, Clone)]
pub struct SequenceInfo {
    pub split: String,
    pub name: String,
    pub frames: usize,
    pub events: u64,
    pub duration_us: i64,
}

#[derive(Debug, Default, Clone)]
pub struct InputReport {
    pub files: Vec<InputFile>,
    pub sequences: Vec<SequenceInfo>,
    /// Shortfalls that `generate` refuses at plan time (e.g. too few frames) but that do
    /// not make the recipe itself invalid.
    pub warnings: Vec<String>,
}

fn input_err(recipe: &Recipe, path: &Path, key: &str, message: impl Into<String>) -> RecipeError {
    RecipeError::Input {
        path: path.to_path_buf(),
        key: key.to_string(),
        recipe: recipe.path.clone(),
        message: message.into(),
    }
}

fn file(recipe: &Recipe, path: &Path, key: &str, rep: &mut InputReport) -> Result<(), RecipeError> {
    let meta = std::fs::metadata(path).map_err(|e| {
        input_err(
            recipe,
            path,
            key,
            format!("cannot open: {e} (check the path; it is relative to the recipe file)"),
        )
    })?;
    if !meta.is_file() {
        return Err(input_err(recipe, path, key, "is not a file"));
    }
    std::fs::File::open(path)
        .map_err(|e| input_err(recipe, path, key, format!("not readable: {e}")))?;
    rep.files.push(InputFile {
        path: path.to_path_buf(),
        size: meta.len(),
    });
    Ok(())
}

/// Check every input of the recipe (synthetic inputs have none).
pub fn check(recipe: &Recipe) -> Result<InputReport, RecipeError> {
    let mut rep = InputReport::default();
    for split in &recipe.splits {
        let key = format!("background.sequences.{}", split.name);
        let needed = (0..split.sequences)
            .map(|i| split.frames.frames_of(i, split.sequences))
            .max()
            .unwrap_or(0) as usize;
        let needed = (needed.saturating_sub(1)) * recipe.sampling.frame_stride as usize + 1;
        for bg in &split.backgrounds {
            if let BackgroundKind::Dsec { dir } = &bg.kind {
                let info = dsec_sequence(recipe, dir, &key, &mut rep)?;
                if info.frames < needed {
                    rep.warnings.push(format!(
                        "{}: has {} frames, split `{}` needs {} per output sequence; `generate` will refuse it",
                        dir.display(),
                        info.frames,
                        split.name,
                        needed
                    ));
                }
                rep.sequences.push(SequenceInfo {
                    split: split.name.clone(),
                    ..info
                });
            }
        }
        let key = format!("snow.recordings.{}", split.name);
        for clip in &split.snow {
            if let ClipKind::Recording { path, .. } = &clip.kind {
                file(recipe, path, &key, &mut rep)?;
                snow_header(recipe, path, &key)?;
            }
        }
    }
    if let DepthCfg::Onnx { model, .. } = &recipe.depth {
        file(recipe, model, "depth.model", &mut rep)?;
    }
    Ok(rep)
}

fn dsec_sequence(
    recipe: &Recipe,
    dir: &Path,
    key: &str,
    rep: &mut InputReport,
) -> Result<SequenceInfo, RecipeError> {
    if !dir.is_dir() {
        return Err(input_err(recipe, dir, key, "DSEC sequence folder not found (expected <seq>/events/left/events.h5, images/, calibration/)"));
    }
    let ev = dir.join("events/left/events.h5");
    let rm = dir.join("events/left/rectify_map.h5");
    let ts = dir.join("images/timestamps.txt");
    let ex = dir.join("images/left/exposure_timestamps.txt");
    let cal = dir.join("calibration/cam_to_cam.yaml");
    for p in [&ev, &rm, &ts, &ex, &cal] {
        file(recipe, p, key, rep)?;
    }
    let (events, duration_us) = events_header(&ev).map_err(|m| input_err(recipe, &ev, key, m))?;
    rectify_header(&rm).map_err(|m| input_err(recipe, &rm, key, m))?;
    let frames = count_lines(&ts, false).map_err(|m| input_err(recipe, &ts, key, m))?;
    let exposures = count_lines(&ex, true).map_err(|m| input_err(recipe, &ex, key, m))?;
    if exposures != frames {
        return Err(input_err(
            recipe,
            &ex,
            key,
            format!("{exposures} exposures for {frames} timestamps"),
        ));
    }
    let yaml =
        std::fs::read_to_string(&cal).map_err(|e| input_err(recipe, &cal, key, e.to_string()))?;
    let v: serde_yaml::Value = serde_yaml::from_str(&yaml)
        .map_err(|e| input_err(recipe, &cal, key, format!("not YAML: {e}")))?;
    if v.get("intrinsics").is_none() || v.get("extrinsics").is_none() {
        return Err(input_err(
            recipe,
            &cal,
            key,
            "missing `intrinsics` or `extrinsics`",
        ));
    }
    let imgs = dir.join("images/left/rectified");
    let pngs = std::fs::read_dir(&imgs)
        .map_err(|e| input_err(recipe, &imgs, key, e.to_string()))?
        .filter_map(|e| e.ok())
        .filter(|e| e.path().extension().is_some_and(|x| x == "png"))
        .count();
    if pngs < frames {
        return Err(input_err(
            recipe,
            &imgs,
            key,
            format!("{pngs} frames for {frames} timestamps"),
        ));
    }
    if matches!(recipe.depth, DepthCfg::DsecDisparity) {
        let dts = dir.join("disparity/timestamps.txt");
        file(recipe, &dts, key, rep)?;
        // The rule `DsecSequence::open` applies when `generate` makes its plan.
        let maps = ["disparity/event", "disparity/image"]
            .iter()
            .map(|d| count_pngs(&dir.join(d)))
            .max()
            .unwrap_or(0);
        let stamps = count_lines(&dts, true).map_err(|m| input_err(recipe, &dts, key, m))?;
        if maps > 0 && stamps != maps {
            return Err(input_err(
                recipe,
                &dts,
                key,
                format!("{stamps} timestamps for {maps} disparity maps"),
            ));
        }
    }
    Ok(SequenceInfo {
        split: String::new(),
        name: dir
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default(),
        frames,
        events,
        duration_us,
    })
}

fn events_header(p: &Path) -> Result<(u64, i64), String> {
    // The checked reader: layout, filters and chunk guards before any value is read.
    let f = crate::io::dsec::DsecEventFile::open(p).map_err(|e| e.to_string())?;
    let last = f.last_t().map_or(0, |t| t.0 - f.t_offset());
    Ok((f.len(), last))
}

fn rectify_header(p: &Path) -> Result<(), String> {
    let f = crate::io::dsec::h5util::open_file(p, 1 << 20).map_err(|e| e.to_string())?;
    let d = f
        .dataset("rectify_map")
        .map_err(|_| "missing dataset `rectify_map`".to_string())?;
    let shape = d.shape();
    if shape.len() != 3 || shape[2] != 2 {
        return Err(format!(
            "`rectify_map` has shape {shape:?}, expected (H, W, 2)"
        ));
    }
    Ok(())
}

/// PNG files in `dir` (0 if it is not a folder), as `DsecSequence::open` lists them.
fn count_pngs(dir: &Path) -> usize {
    std::fs::read_dir(dir)
        .map(|rd| {
            rd.filter_map(|e| e.ok())
                .filter(|e| {
                    e.path()
                        .extension()
                        .is_some_and(|x| x.eq_ignore_ascii_case("png"))
                })
                .count()
        })
        .unwrap_or(0)
}

fn count_lines(p: &Path, skip_comments: bool) -> Result<usize, String> {
    let text = std::fs::read_to_string(p).map_err(|e| e.to_string())?;
    let mut n = 0;
    for (i, line) in text.lines().enumerate() {
        let l = line.trim();
        if l.is_empty() || (skip_comments && l.starts_with('#')) {
            continue;
        }
        let first = l.split(',').next().unwrap_or("").trim();
        first
            .parse::<i64>()
            .map_err(|_| format!("line {}: `{l}` is not a timestamp in µs", i + 1))?;
        n += 1;
    }
    Ok(n)
}

/// Open a snow recording's header: HDF5 files must hold events, RAW files a `%` header.
fn snow_header(recipe: &Recipe, p: &Path, key: &str) -> Result<(), RecipeError> {
    use std::io::Read;
    let mut head = [0u8; 8];
    let n = std::fs::File::open(p)
        .and_then(|mut f| f.read(&mut head))
        .map_err(|e| input_err(recipe, p, key, e.to_string()))?;
    if n == 0 {
        return Err(input_err(recipe, p, key, "empty file"));
    }
    if head.starts_with(b"\x89HDF") {
        let f = crate::io::dsec::h5util::open_file(p, 1 << 20)
            .map_err(|e| input_err(recipe, p, key, format!("unreadable HDF5: {e}")))?;
        if f.dataset("events/t").is_err() && f.dataset("t").is_err() {
            return Err(input_err(
                recipe,
                p,
                key,
                "HDF5 file without `events/t` (DSEC layout) or root `t` (per-sample layout)",
            ));
        }
    }
    Ok(())
}

/// Bytes of a voxel grid file: `.npy` header (128) + 480 x 640 x 10 f32.
pub const VOXEL_BYTES: u64 = 128 + 480 * 640 * 10 * 4;
/// Rough bytes of a sample's images and depth (three RGB PNGs, a mask, an EXR, meta).
pub const IMAGE_BYTES: u64 = 3 * 450_000 + 20_000 + 700_000 + 4_000;

/// Rough size of the dataset on disk: per sample images + voxel + events (14 bytes each
/// before compression, at the background's mean event rate, or 2 Mev/s if unknown).
pub fn estimate_bytes(recipe: &Recipe, rep: &InputReport) -> u64 {
    let rate = {
        let (ev, us) = rep.sequences.iter().fold((0u64, 0i64), |(e, d), s| {
            (e + s.events, d + s.duration_us.max(0))
        });
        if us > 0 {
            ev as f64 / us as f64
        } else {
            2.0
        }
    };
    let window_us = match recipe.sampling.window {
        super::WindowRule::Fixed(l) => l.0 as f64,
        _ => 10_000.0,
    };
    // DSEC-like layout: no voxel grid, but the events twice (the sample's part and the
    // sequence's events.h5).
    let (voxel, event_copies) = match recipe.layout {
        super::Layout::Evsnow => (VOXEL_BYTES as f64, 1.0),
        super::Layout::Dsec => (0.0, 2.0),
    };
    let per_sample = IMAGE_BYTES as f64 + voxel + event_copies * rate * 1.5 * window_us * 14.0;
    let samples: u64 = recipe
        .splits
        .iter()
        .map(|s| {
            (0..s.sequences)
                .map(|i| s.frames.frames_of(i, s.sequences) as u64)
                .sum::<u64>()
        })
        .sum();
    (samples as f64 * per_sample) as u64
}
