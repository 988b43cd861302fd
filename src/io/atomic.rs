//! Output files written under a temporary name in the destination folder and renamed into
//! place on success, so a failed or interrupted write leaves nothing behind.

use crate::io::IoError;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use tempfile::NamedTempFile;

/// A buffered temporary file that becomes `path` on [`AtomicFile::commit`]. Dropping it
/// without committing deletes the temporary file.
pub struct AtomicFile {
    path: PathBuf,
    writer: BufWriter<NamedTempFile>,
}

impl AtomicFile {
    pub fn create(path: &Path) -> Result<Self, IoError> {
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let tmp = tempfile::Builder::new()
            .prefix(&format!(".{name}."))
            .suffix(".tmp")
            .tempfile_in(dir)
            .map_err(|e| IoError::os(path, e))?;
        Ok(Self {
            path: path.to_path_buf(),
            writer: BufWriter::with_capacity(1 << 20, tmp),
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The buffered writer (errors carry no path: wrap them with [`AtomicFile::err`]).
    pub fn writer(&mut self) -> &mut BufWriter<NamedTempFile> {
        &mut self.writer
    }

    pub fn write_all(&mut self, bytes: &[u8]) -> Result<(), IoError> {
        self.writer
            .write_all(bytes)
            .map_err(|e| IoError::os(&self.path, e))
    }

    pub fn err(&self, e: std::io::Error) -> IoError {
        IoError::os(&self.path, e)
    }

    /// The underlying file, flushed, for seeking back (e.g. to patch a header).
    pub fn file_mut(&mut self) -> Result<&mut File, IoError> {
        self.writer
            .flush()
            .map_err(|e| IoError::os(&self.path, e))?;
        Ok(self.writer.get_mut().as_file_mut())
    }

    /// Flush, sync and rename into place.
    pub fn commit(self) -> Result<(), IoError> {
        let path = self.path;
        let tmp = self
            .writer
            .into_inner()
            .map_err(|e| IoError::os(&path, e.into_error()))?;
        tmp.as_file()
            .sync_all()
            .map_err(|e| IoError::os(&path, e))?;
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::Permissions::from_mode(0o644);
            tmp.as_file()
                .set_permissions(mode)
                .map_err(|e| IoError::os(&path, e))?;
        }
        tmp.persist(&path)
            .map_err(|e| IoError::os(&path, e.error))?;
        Ok(())
    }
}

/// An exclusive `flock(2)` on `f` (released when the file is closed, also when the
/// process is killed). `wait`: block until granted; otherwise `Ok(false)` when another
/// process holds it.
pub fn flock(f: &File, wait: bool) -> std::io::Result<bool> {
    use std::os::unix::io::AsRawFd;
    let op = libc::LOCK_EX | if wait { 0 } else { libc::LOCK_NB };
    // SAFETY: flock on the descriptor of an open `File`, which outlives the call.
    let r = unsafe { libc::flock(f.as_raw_fd(), op) };
    if r == 0 {
        return Ok(true);
    }
    let e = std::io::Error::last_os_error();
    if e.raw_os_error() == Some(libc::EWOULDBLOCK) {
        Ok(false)
    } else {
        Err(e)
    }
}
