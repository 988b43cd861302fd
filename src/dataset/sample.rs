//! Atomic sample output: every file of a sample is written into a temporary folder inside
//! the output folder, hashed, then renamed into place one by one with `meta/<name>.json`
//! renamed LAST: a sample whose meta exists is complete.

use super::DatasetError;
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// sha256 of a file's content, hex.
pub fn sha256_file(path: &Path) -> Result<String, DatasetError> {
    use std::io::Read;
    let mut f = std::fs::File::open(path).map_err(|e| DatasetError::io(path, e))?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = f.read(&mut buf).map_err(|e| DatasetError::io(path, e))?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(hex::encode(h.finalize()))
}

/// The staging folder of one sample.
pub struct SampleStage {
    tmp: tempfile::TempDir,
    files: Vec<String>,
}

impl SampleStage {
    /// A fresh staging folder under `work` (which must be on the output's filesystem).
    pub fn new(work: &Path) -> Result<Self, DatasetError> {
        std::fs::create_dir_all(work).map_err(|e| DatasetError::io(work, e))?;
        let tmp = tempfile::Builder::new()
            .prefix("sample.")
            .tempdir_in(work)
            .map_err(|e| DatasetError::io(work, e))?;
        Ok(Self {
            tmp,
            files: Vec::new(),
        })
    }

    /// Where to write the output `rel` (relative to the sequence folder, e.g.
    /// `masked_images/000000.png`); registers it.
    pub fn path(&mut self, rel: &str) -> Result<PathBuf, DatasetError> {
        let p = self.tmp.path().join(rel);
        if let Some(d) = p.parent() {
            std::fs::create_dir_all(d).map_err(|e| DatasetError::io(d, e))?;
        }
        if !self.files.iter().any(|f| f == rel) {
            self.files.push(rel.to_string());
        }
        Ok(p)
    }

    /// sha256 of every registered file.
    pub fn hashes(&self) -> Result<BTreeMap<String, String>, DatasetError> {
        let mut out = BTreeMap::new();
        for rel in &self.files {
            let p = self.tmp.path().join(rel);
            if !p.is_file() {
                return Err(DatasetError::Missing { path: p });
            }
            out.insert(rel.clone(), sha256_file(&p)?);
        }
        Ok(out)
    }

    /// Write `meta_bytes` as `meta_rel`, move every file into `seq_dir`, the meta last.
    /// `crash_after` (failure injection for tests) aborts the process after that many
    /// renames, leaving a partial sample behind as a kill would.
    pub fn commit(
        self,
        seq_dir: &Path,
        meta_rel: &str,
        meta_bytes: &[u8],
        crash_after: Option<usize>,
    ) -> Result<(), DatasetError> {
        let meta_tmp = self.tmp.path().join(meta_rel);
        if let Some(d) = meta_tmp.parent() {
            std::fs::create_dir_all(d).map_err(|e| DatasetError::io(d, e))?;
        }
        std::fs::write(&meta_tmp, meta_bytes).map_err(|e| DatasetError::io(&meta_tmp, e))?;
        let mut order: Vec<&str> = self.files.iter().map(String::as_str).collect();
        order.push(meta_rel);
        for (i, rel) in order.iter().enumerate() {
            if crash_after == Some(i) {
                std::process::abort();
            }
            let from = self.tmp.path().join(rel);
            let to = seq_dir.join(rel);
            if let Some(d) = to.parent() {
                std::fs::create_dir_all(d).map_err(|e| DatasetError::io(d, e))?;
            }
            std::fs::rename(&from, &to).map_err(|e| DatasetError::io(&to, e))?;
        }
        Ok(())
    }
}

/// sha256 of bytes, hex.
pub fn sha256_bytes(b: &[u8]) -> String {
    hex::encode(Sha256::digest(b))
}
