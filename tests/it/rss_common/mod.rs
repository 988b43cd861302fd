//! Peak memory of a `snowkey` child process: the `VmHWM` (high-water mark of resident
//! memory) that `/usr/bin/time` reports from the child's `getrusage`.
#![allow(dead_code)]

use std::ffi::OsStr;
use std::path::Path;

/// Run `snowkey ARGS` under `/usr/bin/time`; its peak RSS in kB (success required).
pub fn peak_rss_kb(args: &[&OsStr]) -> u64 {
    peak_rss_kb_in(None, args)
}

/// [`peak_rss_kb`] with the child's working directory `dir`.
pub fn peak_rss_kb_in(dir: Option<&Path>, args: &[&OsStr]) -> u64 {
    let mut cmd = std::process::Command::new("/usr/bin/time");
    cmd.args(["-f", "peak_rss_kb=%M"])
        .arg(assert_cmd::cargo::cargo_bin("snowkey"))
        .args(args);
    if let Some(d) = dir {
        cmd.current_dir(d);
    }
    let out = cmd.output().expect("/usr/bin/time (Debian package `time`)");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    err.lines()
        .find_map(|l| l.strip_prefix("peak_rss_kb="))
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or_else(|| panic!("no peak RSS in {err}"))
}
