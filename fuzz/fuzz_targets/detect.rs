//! RAW/DAT header parsing, format detection and the whole in-memory open path: no panics,
//! events inside the declared geometry.
#![no_main]

use libfuzzer_sys::fuzz_target;
use snowkey::io::detect::sniff;
use snowkey::io::prophesee::RawHeader;
use snowkey::io::{open_bytes, OpenOptions};
use std::path::Path;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    if let Some(h) = RawHeader::parse(data) {
        assert!(h.data_offset <= data.len());
        let _ = h.encoding();
        let _ = h.geometry();
    }
    let _ = sniff(data);
    if let Ok(src) = open_bytes(Path::new("fuzz.raw"), data.to_vec(), &OpenOptions::default()) {
        common::drain(src);
    }
});
