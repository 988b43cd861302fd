//! The shared cache of `generate --cache DIR` (default `<out>/.snowkey/cache`): results
//! that are pure functions of their inputs, so shards (and later runs) share them.
//!
//! ```text
//! DIR/CACHE.json                 {"snowkey_cache_format": 1}; another format: refused
//! DIR/<snowkey version>/         entries of one snowkey version (others are ignored)
//!   scenes/<sha256 of the scene config>/      prepared synthetic scenes (DSEC layout)
//!   clips/<sha256 of the simulator params>.h5 simulated snow clips (DSEC events.h5)
//!   depth/<sha256 of model, preset, image>.exr depth maps per frame and model
//!   owners/<token>.lock          held (flock) by each live process using the cache
//!   locks/<entry>.lock           held while an entry is computed (others wait for it)
//!   tmp/<token>/                 that process's temporaries
//! ```
//!
//! An entry is computed in the process's own `tmp/<token>/` and renamed into place, so no
//! one ever reads a partial entry. Two processes that need one entry at once: the second
//! waits on the entry's lock and then finds it made. Without working locks they would both
//! compute it (same bytes: entries are deterministic); the second rename replaces a file
//! with an equal one, or, for a scene folder, finds the folder there and discards its copy. A killed
//! process leaves its `tmp/<token>/`: the next process to open the cache removes every
//! temporary folder whose owner's lock is free (the owner is gone), never a live one's.

use super::PipelineError;
use crate::io::atomic::flock;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Layout version of the cache folder (`CACHE.json`).
pub const FORMAT: u32 = 1;
const MARKER: &str = "CACHE.json";

/// Hits and misses of one kind of entry in this process.
#[derive(Debug, Default)]
pub struct Counter {
    pub hits: AtomicU64,
    pub misses: AtomicU64,
}

impl Counter {
    pub fn hit(&self) {
        self.hits.fetch_add(1, Ordering::Relaxed);
    }
    pub fn miss(&self) {
        self.misses.fetch_add(1, Ordering::Relaxed);
    }
    pub fn get(&self) -> (u64, u64) {
        (
            self.hits.load(Ordering::Relaxed),
            self.misses.load(Ordering::Relaxed),
        )
    }
}

/// An open cache folder (one per run).
pub struct Cache {
    root: PathBuf,
    dir: PathBuf,
    tmp: PathBuf,
    lock_path: PathBuf,
    _lock: File,
    pub scenes: Counter,
    pub clips: Counter,
    /// Temporaries of killed processes removed when opening.
    pub swept: usize,
}

fn io(p: &Path, e: std::io::Error) -> PipelineError {
    PipelineError::io(p, e)
}

impl Cache {
    /// Open (creating it if needed) the cache at `root`. Refuses a folder that is not a
    /// snowkey cache or is of another cache format.
    pub fn open(root: &Path) -> Result<Self, PipelineError> {
        let marker = root.join(MARKER);
        match std::fs::read(&marker) {
            Ok(b) => {
                let v: serde_json::Value =
                    serde_json::from_slice(&b).map_err(|e| PipelineError::Output {
                        path: marker.clone(),
                        message: format!("not a snowkey cache marker: {e}"),
                    })?;
                let f = v.get("snowkey_cache_format").and_then(|f| f.as_u64());
                if f != Some(FORMAT as u64) {
                    return Err(PipelineError::Output {
                        path: root.to_path_buf(),
                        message: format!(
                            "is a cache of another snowkey (cache format {}, this snowkey {} uses {FORMAT}); choose another --cache or remove it",
                            f.map_or("unknown".into(), |f| f.to_string()),
                            crate::VERSION
                        ),
                    });
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                let non_empty = std::fs::read_dir(root)
                    .map(|mut d| d.next().is_some())
                    .unwrap_or(false);
                if non_empty {
                    return Err(PipelineError::Output {
                        path: root.to_path_buf(),
                        message: format!(
                            "is not empty and has no {MARKER}: not a snowkey cache; choose another --cache"
                        ),
                    });
                }
                let bytes = format!("{{\"snowkey_cache_format\": {FORMAT}}}\n");
                super::write_file_atomic(&marker, bytes.as_bytes())?;
            }
            Err(e) => return Err(io(&marker, e)),
        }
        let dir = entries_dir(root);
        let owners = dir.join("owners");
        std::fs::create_dir_all(&owners).map_err(|e| io(&owners, e))?;
        let token = format!(
            "{}-{}-{:016x}",
            hostname(),
            std::process::id(),
            rand::random::<u64>()
        );
        let lock_path = owners.join(format!("{token}.lock"));
        let lock = File::create(&lock_path).map_err(|e| io(&lock_path, e))?;
        flock(&lock, true).map_err(|e| io(&lock_path, e))?;
        let swept = sweep(&dir)?;
        let tmp = dir.join("tmp").join(&token);
        std::fs::create_dir_all(&tmp).map_err(|e| io(&tmp, e))?;
        Ok(Self {
            root: root.to_path_buf(),
            dir,
            tmp,
            lock_path,
            _lock: lock,
            scenes: Counter::default(),
            clips: Counter::default(),
            swept,
        })
    }

    /// The folder given (`--cache`).
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The folder of this version's entries.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    pub fn scenes_dir(&self) -> PathBuf {
        self.dir.join("scenes")
    }
    pub fn clips_dir(&self) -> PathBuf {
        self.dir.join("clips")
    }
    pub fn depth_dir(&self) -> PathBuf {
        self.dir.join("depth")
    }

    /// This process's temporary folder (same file system as the entries).
    pub fn tmp(&self) -> &Path {
        &self.tmp
    }

    /// A fresh temporary path in this process's folder.
    pub fn tmp_path(&self, name: &str) -> PathBuf {
        self.tmp
            .join(format!("{:016x}-{name}", rand::random::<u64>()))
    }

    /// Make sure the entry `dest` exists: a hit if it does; otherwise, under the entry's
    /// lock (`locks/<name>.lock`, so a concurrent shard waits instead of computing it too),
    /// `make` writes it into a temporary path, which is then renamed to `dest`.
    pub fn entry<F>(&self, dest: &Path, counter: &Counter, make: F) -> Result<(), PipelineError>
    where
        F: FnOnce(&Path) -> Result<(), PipelineError>,
    {
        if dest.exists() {
            counter.hit();
            return Ok(());
        }
        let name = dest
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let locks = self.dir.join("locks");
        std::fs::create_dir_all(&locks).map_err(|e| io(&locks, e))?;
        let lp = locks.join(format!("{name}.lock"));
        let lock = File::create(&lp).map_err(|e| io(&lp, e))?;
        flock(&lock, true).map_err(|e| io(&lp, e))?;
        if dest.exists() {
            counter.hit();
            return Ok(());
        }
        counter.miss();
        let tmp = self.tmp_path(&name);
        make(&tmp)?;
        self.publish(&tmp, dest)
    }

    /// The folder of per-entry locks (for entries made outside [`Cache::entry`]).
    pub fn locks_dir(&self) -> PathBuf {
        self.dir.join("locks")
    }

    /// Rename the finished temporary `tmp` (file or folder) to the entry `dest`. When
    /// another process got there first (a folder entry exists), `tmp` is discarded.
    pub fn publish(&self, tmp: &Path, dest: &Path) -> Result<(), PipelineError> {
        if let Some(p) = dest.parent() {
            std::fs::create_dir_all(p).map_err(|e| io(p, e))?;
        }
        match std::fs::rename(tmp, dest) {
            Ok(()) => Ok(()),
            Err(e) if tmp.is_dir() && dest.is_dir() => {
                // Lost the race (ENOTEMPTY / EEXIST): the other copy has the same bytes.
                let _ = e;
                std::fs::remove_dir_all(tmp).map_err(|e| io(tmp, e))
            }
            Err(e) => Err(io(dest, e)),
        }
    }

    /// A path as written into sample meta: `$CACHE/<version>/...`, independent of where
    /// the cache folder is.
    pub fn display(&self, p: &Path) -> Option<String> {
        p.strip_prefix(&self.root)
            .ok()
            .map(|r| format!("$CACHE/{}", r.display()))
    }
}

impl Drop for Cache {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.tmp);
        let _ = std::fs::remove_file(&self.lock_path);
    }
}

fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_string())
        .ok()
        .filter(|s| {
            !s.is_empty()
                && s.chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '.')
        })
        .unwrap_or_else(|| "host".into())
}

/// Remove the temporary folders of processes that are gone (their lock is free).
fn sweep(dir: &Path) -> Result<usize, PipelineError> {
    let tmp = dir.join("tmp");
    let Ok(rd) = std::fs::read_dir(&tmp) else {
        return Ok(0);
    };
    let mut n = 0;
    for e in rd.flatten() {
        let token = e.file_name().to_string_lossy().into_owned();
        let lock_path = dir.join("owners").join(format!("{token}.lock"));
        // The owner creates and locks its lock file before its temporary folder, so a
        // folder without a lock file is an orphan.
        let lock = File::open(&lock_path).ok();
        let free = match &lock {
            None => true,
            Some(f) => flock(f, false).unwrap_or(false),
        };
        if free {
            std::fs::remove_dir_all(e.path()).map_err(|er| io(&e.path(), er))?;
            let _ = std::fs::remove_file(&lock_path);
            n += 1;
        }
    }
    // Lock files of processes gone before they made a temporary folder (older than a
    // minute: a process that has just created its lock file has not locked it yet).
    if let Ok(rd) = std::fs::read_dir(dir.join("owners")) {
        for e in rd.flatten() {
            let old = e
                .metadata()
                .and_then(|m| m.modified())
                .ok()
                .and_then(|t| t.elapsed().ok())
                .is_some_and(|d| d.as_secs() > 60);
            if let (true, Ok(f)) = (old, File::open(e.path())) {
                let token = e.file_name().to_string_lossy().replace(".lock", "");
                if !tmp.join(&token).exists() && flock(&f, false).unwrap_or(false) {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
    }
    Ok(n)
}

/// The folder of this snowkey version's entries in the cache at `root`.
pub fn entries_dir(root: &Path) -> PathBuf {
    root.join(crate::VERSION)
}

/// sha256 (hex) of `parts`, each followed by a 0 byte.
pub fn key(parts: &[&[u8]]) -> String {
    use sha2::{Digest, Sha256};
    let mut h = Sha256::new();
    for p in parts {
        h.update(p);
        h.update([0u8]);
    }
    hex::encode(h.finalize())
}

/// Whether a file or folder name is a temporary of snowkey's atomic writers
/// (`.<name>.tmp-*` folders, `.<name>.*.tmp` and `.<name>.*.partial` files,
/// `.stats-tmp-*` / `.stats-old-*`, `.desnow-tmp-*` / `.desnow-old-*`).
pub fn is_temporary(name: &str) -> bool {
    name.starts_with('.')
        && (name.ends_with(".tmp")
            || name.ends_with(".partial")
            || name.contains(".tmp-")
            || name.starts_with(".stats-tmp-")
            || name.starts_with(".stats-old-")
            || name.starts_with(".desnow-tmp-")
            || name.starts_with(".desnow-old-"))
}

/// Remove every temporary under `root` (recursively), except under `skip` (a shared
/// cache, swept by [`Cache::open`] instead). Returns how many were removed.
pub fn sweep_temporaries(root: &Path, skip: &[&Path]) -> Result<usize, PipelineError> {
    let mut n = 0;
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in rd.flatten() {
            let p = e.path();
            if skip.iter().any(|s| p == *s) {
                continue;
            }
            let name = e.file_name().to_string_lossy().into_owned();
            let is_dir = e.file_type().map(|t| t.is_dir()).unwrap_or(false);
            if is_temporary(&name) {
                let r = if is_dir {
                    std::fs::remove_dir_all(&p)
                } else {
                    std::fs::remove_file(&p)
                };
                r.map_err(|er| io(&p, er))?;
                n += 1;
            } else if is_dir {
                stack.push(p);
            }
        }
    }
    Ok(n)
}
