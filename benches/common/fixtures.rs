//! Where the shared fixtures are, for the benches: `SNOWKEY_FIXTURES` (set by the
//! Makefile), else `shared/fixtures` next to the repository or one level further up.

use std::path::{Path, PathBuf};

pub fn fixtures() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("SNOWKEY_FIXTURES") {
        return Some(PathBuf::from(p));
    }
    let root = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
    [
        root.join("../shared/fixtures"),
        root.join("../../shared/fixtures"),
    ]
    .into_iter()
    .find(|p| p.is_dir())
}
