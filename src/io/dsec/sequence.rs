//! A DSEC sequence folder: where its files are, frame and disparity timestamps, exposure
//! windows, and disparity PNGs.

use super::reader::DsecEventFile;
use super::rectify::{read_rectify_map, RectifyMap};
use crate::events::Micros;
use crate::io::IoError;
use std::path::{Path, PathBuf};

/// Exposure window of one frame, `[start, end]` in absolute µs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Exposure {
    pub start: Micros,
    pub end: Micros,
}

/// Paths and small metadata of a DSEC sequence folder (nothing large is read).
#[derive(Debug, Clone, PartialEq)]
pub struct DsecSequence {
    pub root: PathBuf,
    /// Folder name, e.g. `zurich_city_00_a`.
    pub name: String,
    /// `events/left/events.h5` (required).
    pub events_path: PathBuf,
    /// `events/left/rectify_map.h5`, if present.
    pub rectify_map_path: Option<PathBuf>,
    /// `images/left/rectified/*.png`, sorted by name.
    pub frames: Vec<PathBuf>,
    /// `images/timestamps.txt`: one per frame (mid-exposure).
    pub frame_timestamps: Vec<Micros>,
    /// `images/left/exposure_timestamps.txt`: one per frame.
    pub exposures: Vec<Exposure>,
    /// `disparity/event/*.png` (640 x 480, camRect0), sorted.
    pub disparity_event: Vec<PathBuf>,
    /// `disparity/image/*.png` (camRect1), sorted.
    pub disparity_image: Vec<PathBuf>,
    /// `disparity/timestamps.txt`.
    pub disparity_timestamps: Vec<Micros>,
    /// `calibration/cam_to_cam.yaml`, if present (parsed by `calib`).
    pub calibration_path: Option<PathBuf>,
}

impl DsecSequence {
    /// Look at `root` and collect its files; checks counts of frames against timestamps.
    pub fn open(root: impl AsRef<Path>) -> Result<Self, IoError> {
        let root = root.as_ref();
        let meta = std::fs::metadata(root).map_err(|e| IoError::os(root, e))?;
        if !meta.is_dir() {
            return Err(IoError::format(
                root,
                "not a folder (a DSEC sequence is a folder)",
            ));
        }
        let events_path = root.join("events/left/events.h5");
        if !events_path.is_file() {
            return Err(IoError::format(
                &events_path,
                "missing: a DSEC sequence folder holds events/left/events.h5",
            ));
        }
        let opt = |p: PathBuf| p.is_file().then_some(p);
        let frames = list_png(&root.join("images/left/rectified"))?;
        let frame_timestamps = read_opt(&root.join("images/timestamps.txt"), read_timestamps)?;
        let exposures = read_opt(
            &root.join("images/left/exposure_timestamps.txt"),
            read_exposures,
        )?;
        let seq = Self {
            root: root.to_path_buf(),
            name: root
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
            rectify_map_path: opt(root.join("events/left/rectify_map.h5")),
            events_path,
            frames,
            frame_timestamps,
            exposures,
            disparity_event: list_png(&root.join("disparity/event"))?,
            disparity_image: list_png(&root.join("disparity/image"))?,
            disparity_timestamps: read_opt(
                &root.join("disparity/timestamps.txt"),
                read_timestamps,
            )?,
            calibration_path: opt(root.join("calibration/cam_to_cam.yaml")),
        };
        seq.check_counts()?;
        Ok(seq)
    }

    fn check_counts(&self) -> Result<(), IoError> {
        let n = self.frames.len();
        let ts = self.root.join("images/timestamps.txt");
        if n > 0 && self.frame_timestamps.len() != n {
            return Err(IoError::format(
                &ts,
                format!(
                    "{} timestamps for {n} frames in images/left/rectified",
                    self.frame_timestamps.len()
                ),
            ));
        }
        let ex = self.root.join("images/left/exposure_timestamps.txt");
        if !self.exposures.is_empty()
            && !self.frame_timestamps.is_empty()
            && self.exposures.len() != self.frame_timestamps.len()
        {
            return Err(IoError::format(
                &ex,
                format!(
                    "{} exposure windows for {} frame timestamps",
                    self.exposures.len(),
                    self.frame_timestamps.len()
                ),
            ));
        }
        let nd = self.disparity_event.len().max(self.disparity_image.len());
        if nd > 0 && self.disparity_timestamps.len() != nd {
            return Err(IoError::format(
                &self.root.join("disparity/timestamps.txt"),
                format!(
                    "{} timestamps for {nd} disparity maps",
                    self.disparity_timestamps.len()
                ),
            ));
        }
        Ok(())
    }

    /// Open `events/left/events.h5`.
    pub fn open_events(&self) -> Result<DsecEventFile, IoError> {
        DsecEventFile::open(&self.events_path)
    }

    /// Read `events/left/rectify_map.h5` (error if the sequence has none).
    pub fn read_rectify_map(&self) -> Result<RectifyMap, IoError> {
        match &self.rectify_map_path {
            Some(p) => read_rectify_map(p),
            None => Err(IoError::format(
                &self.root.join("events/left/rectify_map.h5"),
                "missing: needed to rectify the events",
            )),
        }
    }
}

fn read_opt<T>(
    path: &Path,
    f: impl Fn(&Path) -> Result<Vec<T>, IoError>,
) -> Result<Vec<T>, IoError> {
    if path.exists() {
        f(path)
    } else {
        Ok(Vec::new())
    }
}

/// Sorted `*.png` files of a folder; empty when the folder does not exist.
fn list_png(dir: &Path) -> Result<Vec<PathBuf>, IoError> {
    if !dir.is_dir() {
        return Ok(Vec::new());
    }
    let mut v = Vec::new();
    for e in std::fs::read_dir(dir).map_err(|e| IoError::os(dir, e))? {
        let p = e.map_err(|e| IoError::os(dir, e))?.path();
        if p.extension().is_some_and(|x| x.eq_ignore_ascii_case("png")) {
            v.push(p);
        }
    }
    v.sort();
    Ok(v)
}

/// Lines of a text file with their 1-based numbers, skipping blanks and `#` comments.
fn data_lines(path: &Path) -> Result<Vec<(usize, String)>, IoError> {
    let text = std::fs::read_to_string(path).map_err(|e| IoError::os(path, e))?;
    Ok(text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim().to_string()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'))
        .collect())
}

fn parse_us(path: &Path, line: usize, s: &str) -> Result<Micros, IoError> {
    s.trim().parse::<i64>().map(Micros).map_err(|_| {
        IoError::format(
            path,
            format!("line {line}: `{s}` is not an integer time in microseconds"),
        )
    })
}

/// `timestamps.txt`: one i64 µs per line, non-decreasing.
pub(crate) fn read_timestamps(path: &Path) -> Result<Vec<Micros>, IoError> {
    let mut out: Vec<Micros> = Vec::new();
    for (n, l) in data_lines(path)? {
        let t = parse_us(path, n, &l)?;
        if let Some(&prev) = out.last() {
            if t < prev {
                return Err(IoError::format(
                    path,
                    format!("line {n}: {} goes back in time (after {})", t.0, prev.0),
                ));
            }
        }
        out.push(t);
    }
    Ok(out)
}

/// `exposure_timestamps.txt`: header `#...`, then `start_us, end_us` per line.
pub(crate) fn read_exposures(path: &Path) -> Result<Vec<Exposure>, IoError> {
    let mut out = Vec::new();
    for (n, l) in data_lines(path)? {
        let parts: Vec<&str> = l.split(',').collect();
        if parts.len() != 2 {
            return Err(IoError::format(
                path,
                format!("line {n}: `{l}` is not `start_us, end_us`"),
            ));
        }
        let (start, end) = (parse_us(path, n, parts[0])?, parse_us(path, n, parts[1])?);
        if end < start {
            return Err(IoError::format(
                path,
                format!(
                    "line {n}: exposure ends ({}) before it starts ({})",
                    end.0, start.0
                ),
            ));
        }
        out.push(Exposure { start, end });
    }
    Ok(out)
}

/// A DSEC disparity PNG (16-bit grey): returns `(width, height, disparity)` with
/// `disparity = value / 256`; `0.0` marks an invalid pixel (DSEC's convention).
pub fn read_disparity_png(path: impl AsRef<Path>) -> Result<(u32, u32, Vec<f32>), IoError> {
    let path = path.as_ref();
    let img = image::ImageReader::open(path)
        .map_err(|e| IoError::os(path, e))?
        .with_guessed_format()
        .map_err(|e| IoError::os(path, e))?
        .decode()
        .map_err(|e| IoError::format(path, format!("cannot decode PNG: {e}")))?;
    if img.color() != image::ColorType::L16 {
        return Err(IoError::format(
            path,
            format!(
                "is {:?}; a DSEC disparity map is a 16-bit grey PNG",
                img.color()
            ),
        ));
    }
    let g = img.into_luma16();
    let (w, h) = g.dimensions();
    let d = g.into_raw().into_iter().map(|v| v as f32 / 256.0).collect();
    Ok((w, h, d))
}
