//! On-disk depth cache: one EXR (channel `Z`, the source's raw map) per key, the key being
//! `sha256(source identity || image content)`, the identity covering the model file's
//! content and the preset. Written atomically, so concurrent runs are safe.

use super::{DepthError, DepthMap, DepthSource};
use crate::io::images::{read_exr_z, write_exr_z, Rgb};
use crate::render::DepthKind;
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// A depth source with an on-disk cache in front of it.
pub struct CachedDepth<S> {
    inner: S,
    dir: PathBuf,
    /// Where new entries are written before the rename into `dir` (same file system).
    staging: Option<(PathBuf, PathBuf)>,
    hits: AtomicU64,
    misses: AtomicU64,
}

/// sha256 of an image's content (its size and the f64 bits of every sample).
pub fn image_sha256(image: &Rgb) -> String {
    let mut h = Sha256::new();
    h.update((image.width as u64).to_le_bytes());
    h.update((image.height as u64).to_le_bytes());
    for p in &image.planes {
        for v in p {
            h.update(v.to_bits().to_le_bytes());
        }
    }
    hex::encode(h.finalize())
}

impl<S: DepthSource> CachedDepth<S> {
    /// Cache `inner` in `dir` (created if missing).
    pub fn new(inner: S, dir: &Path) -> Result<Self, DepthError> {
        std::fs::create_dir_all(dir).map_err(|e| crate::io::IoError::os(dir, e))?;
        Ok(Self {
            inner,
            dir: dir.to_path_buf(),
            staging: None,
            hits: AtomicU64::new(0),
            misses: AtomicU64::new(0),
        })
    }

    /// Write new entries in `dir` first and rename them into the cache (a shared cache's
    /// per-process temporary folder, which a later run removes should this one be killed).
    /// `locks`: a map is computed under `locks/<entry>.lock`, so a concurrent process that
    /// needs the same map waits for it instead of computing it too.
    pub fn with_staging(mut self, dir: &Path, locks: &Path) -> Self {
        self.staging = Some((dir.to_path_buf(), locks.to_path_buf()));
        self
    }

    /// The cache file for `image`, if the source is cacheable.
    pub fn entry(&self, image: &Rgb) -> Option<PathBuf> {
        let id = self.inner.cache_identity()?;
        let mut h = Sha256::new();
        h.update(id.as_bytes());
        h.update([0u8]);
        h.update(image_sha256(image).as_bytes());
        Some(self.dir.join(format!("{}.exr", hex::encode(h.finalize()))))
    }

    /// `(hits, misses)` so far.
    pub fn stats(&self) -> (u64, u64) {
        (
            self.hits.load(Ordering::Relaxed),
            self.misses.load(Ordering::Relaxed),
        )
    }

    pub fn inner(&self) -> &S {
        &self.inner
    }
}

impl<S: DepthSource> CachedDepth<S> {
    /// The map at `path` if it is there and of `image`'s size (a hit).
    fn cached(&self, path: &Path, image: &Rgb) -> Result<Option<DepthMap>, DepthError> {
        if !path.is_file() {
            return Ok(None);
        }
        let m = read_exr_z(path)?;
        if (m.width, m.height) != image.dims() {
            return Ok(None);
        }
        self.hits.fetch_add(1, Ordering::Relaxed);
        Ok(Some(DepthMap {
            width: m.width,
            height: m.height,
            data: m.data,
            kind: self.inner.kind(),
        }))
    }
}

impl<S: DepthSource> DepthSource for CachedDepth<S> {
    fn depth(&self, image: &Rgb) -> Result<DepthMap, DepthError> {
        let Some(path) = self.entry(image) else {
            return self.inner.depth(image);
        };
        if let Some(m) = self.cached(&path, image)? {
            return Ok(m);
        }
        let _lock = match &self.staging {
            Some((_, locks)) => {
                let name = path.file_name().unwrap_or_default().to_string_lossy();
                std::fs::create_dir_all(locks).map_err(|e| crate::io::IoError::os(locks, e))?;
                let lp = locks.join(format!("{name}.lock"));
                let f = std::fs::File::create(&lp).map_err(|e| crate::io::IoError::os(&lp, e))?;
                crate::io::atomic::flock(&f, true).map_err(|e| crate::io::IoError::os(&lp, e))?;
                if let Some(m) = self.cached(&path, image)? {
                    return Ok(m);
                }
                Some(f)
            }
            None => None,
        };
        self.misses.fetch_add(1, Ordering::Relaxed);
        let map = self.inner.depth(image)?;
        match &self.staging {
            None => write_exr_z(&path, map.width, map.height, &map.data)?,
            Some((dir, _)) => {
                let name = path.file_name().unwrap_or_default().to_string_lossy();
                let tmp = dir.join(format!("{:016x}-{name}", rand::random::<u64>()));
                write_exr_z(&tmp, map.width, map.height, &map.data)?;
                std::fs::rename(&tmp, &path).map_err(|e| crate::io::IoError::os(&path, e))?;
            }
        }
        Ok(map)
    }

    fn cache_identity(&self) -> Option<String> {
        self.inner.cache_identity()
    }

    fn kind(&self) -> DepthKind {
        self.inner.kind()
    }

    fn describe(&self) -> String {
        format!(
            "{} (cached in {})",
            self.inner.describe(),
            self.dir.display()
        )
    }
}
