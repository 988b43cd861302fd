//! Writing a sequence folder in DSEC's layout: the output goes to a hidden temporary
//! folder next to the destination and is renamed into place only when complete.

use super::SceneError;
use crate::events::Micros;
use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use image::{ExtendedColorType, ImageEncoder};
use std::path::{Path, PathBuf};

/// Relative paths inside a DSEC sequence folder.
pub const EVENTS: &str = "events/left/events.h5";
pub const RECTIFY_MAP: &str = "events/left/rectify_map.h5";
pub const FRAMES_DIR: &str = "images/left/rectified";
pub const TIMESTAMPS: &str = "images/timestamps.txt";
pub const EXPOSURES: &str = "images/left/exposure_timestamps.txt";
pub const CALIBRATION: &str = "calibration/cam_to_cam.yaml";
pub const DEPTH_DIR: &str = "depth/event";

/// A sequence folder being written: `tmp` until [`Staging::commit`] moves it to `dest`.
pub struct Staging {
    dest: PathBuf,
    tmp: Option<tempfile::TempDir>,
    force: bool,
}

fn os(path: &Path, e: std::io::Error) -> SceneError {
    SceneError::Os {
        path: path.to_path_buf(),
        source: e,
    }
}

impl Staging {
    /// Check `dest` and create the temporary folder with the layout's sub-folders.
    pub fn new(dest: &Path, force: bool) -> Result<Self, SceneError> {
        match std::fs::metadata(dest) {
            Ok(m) if !m.is_dir() => {
                return Err(SceneError::Exists {
                    path: dest.to_path_buf(),
                    what: "is a file, not a folder",
                })
            }
            Ok(_) => {
                let non_empty = std::fs::read_dir(dest)
                    .map_err(|e| os(dest, e))?
                    .next()
                    .is_some();
                if non_empty && !force {
                    return Err(SceneError::Exists {
                        path: dest.to_path_buf(),
                        what: "exists and is not empty (pass --force to replace it)",
                    });
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(os(dest, e)),
        }
        let parent = match dest.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        std::fs::create_dir_all(&parent).map_err(|e| os(&parent, e))?;
        let name = dest
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "sequence".into());
        let tmp = tempfile::Builder::new()
            .prefix(&format!(".{name}.tmp-"))
            .tempdir_in(&parent)
            .map_err(|e| os(&parent, e))?;
        for d in ["events/left", FRAMES_DIR, "calibration", DEPTH_DIR] {
            let p = tmp.path().join(d);
            std::fs::create_dir_all(&p).map_err(|e| os(&p, e))?;
        }
        Ok(Self {
            dest: dest.to_path_buf(),
            tmp: Some(tmp),
            force,
        })
    }

    /// Path of `rel` inside the temporary folder.
    pub fn path(&self, rel: &str) -> PathBuf {
        match &self.tmp {
            Some(t) => t.path().join(rel),
            None => self.dest.join(rel),
        }
    }

    /// Move the finished folder into place (replacing `dest` when forced).
    pub fn commit(mut self) -> Result<PathBuf, SceneError> {
        let Some(tmp) = self.tmp.take() else {
            return Ok(self.dest.clone());
        };
        if self.force && self.dest.exists() {
            std::fs::remove_dir_all(&self.dest).map_err(|e| os(&self.dest, e))?;
        }
        let tmp_path = tmp.keep();
        if let Err(e) = std::fs::rename(&tmp_path, &self.dest) {
            let _ = std::fs::remove_dir_all(&tmp_path);
            return Err(os(&self.dest, e));
        }
        Ok(self.dest.clone())
    }
}

/// Write a small text file.
pub fn write_text(path: &Path, text: &str) -> Result<(), SceneError> {
    std::fs::write(path, text).map_err(|e| os(path, e))
}

/// `images/timestamps.txt`: one mid-exposure time per line.
pub fn timestamps_text(mid: &[Micros]) -> String {
    mid.iter().map(|t| format!("{}\n", t.0)).collect()
}

/// `images/left/exposure_timestamps.txt` with DSEC's header.
pub fn exposures_text(windows: &[(Micros, Micros)]) -> String {
    let mut s = String::from("# exposure_start_timestamp_us, exposure_end_timestamp_us\n");
    for (a, b) in windows {
        s.push_str(&format!("{}, {}\n", a.0, b.0));
    }
    s
}

/// Write an 8-bit RGB PNG (interleaved `rgb`, `w * h * 3` bytes).
pub fn write_png(path: &Path, w: u32, h: u32, rgb: &[u8]) -> Result<(), SceneError> {
    let mut buf = Vec::with_capacity(rgb.len() / 2);
    PngEncoder::new_with_quality(&mut buf, CompressionType::Fast, FilterType::Adaptive)
        .write_image(rgb, w, h, ExtendedColorType::Rgb8)
        .map_err(|e| SceneError::Png {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
    std::fs::write(path, &buf).map_err(|e| os(path, e))
}

/// File name of frame `i`: `000000.png` style.
pub fn frame_name(i: usize, ext: &str) -> String {
    format!("{i:06}.{ext}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refuses_non_empty_folder_without_force() {
        let d = tempfile::tempdir().unwrap();
        let dest = d.path().join("seq");
        std::fs::create_dir(&dest).unwrap();
        std::fs::write(dest.join("x"), "1").unwrap();
        let err = Staging::new(&dest, false).err().unwrap();
        assert!(err.to_string().contains("--force"), "{err}");
        let s = Staging::new(&dest, true).unwrap();
        write_text(&s.path("calibration/a.txt"), "hi").unwrap();
        let out = s.commit().unwrap();
        assert!(out.join("calibration/a.txt").is_file());
        assert!(!out.join("x").exists());
    }

    #[test]
    fn dropped_staging_leaves_nothing() {
        let d = tempfile::tempdir().unwrap();
        let dest = d.path().join("seq");
        {
            let s = Staging::new(&dest, false).unwrap();
            write_text(&s.path(TIMESTAMPS), "1\n").unwrap();
        }
        assert!(!dest.exists());
        assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 0);
    }

    #[test]
    fn text_files_follow_dsec() {
        assert_eq!(timestamps_text(&[Micros(5), Micros(7)]), "5\n7\n");
        let e = exposures_text(&[(Micros(1), Micros(3))]);
        assert!(e.starts_with('#'));
        assert!(e.ends_with("1, 3\n"));
    }
}
