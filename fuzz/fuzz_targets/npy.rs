//! .npy / .npz readers: no panics, no allocation from header sizes; sorted output.
#![no_main]

use libfuzzer_sys::fuzz_target;
use snowkey::io::{npy_header, open_bytes, Format, OpenOptions};
use std::path::Path;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    if data.is_empty() {
        return;
    }
    let _ = npy_header::parse(&data[1..]);
    let format = if data[0] & 1 == 0 { Format::Npy } else { Format::Npz };
    let mut bytes = Vec::new();
    if format == Format::Npy && data[0] & 2 == 0 {
        // Give the fuzzer a valid header to start from half of the time.
        bytes = npy_header::build(
            "[('t', '<i8'), ('x', '<u2'), ('y', '<u2'), ('p', '|u1')]",
            &format!("({},)", data.len() / 13),
            None,
        );
    }
    bytes.extend_from_slice(&data[1..]);
    let opts = OpenOptions {
        format: Some(format),
        ..Default::default()
    };
    if let Ok(src) = open_bytes(Path::new("fuzz.npy"), bytes, &opts) {
        let all = common::drain(src);
        assert!(all.t.windows(2).all(|w| w[0] <= w[1]), "NumPy output not sorted");
    }
});
