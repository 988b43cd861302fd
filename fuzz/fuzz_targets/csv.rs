//! CSV reader: no panics; output sorted (backward times are errors) and well formed.
#![no_main]

use libfuzzer_sys::fuzz_target;
use snowkey::io::{open_bytes, CsvHeader, CsvOptions, Format, OpenOptions, TimeUnit};
use std::path::Path;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    if data.is_empty() {
        return;
    }
    let o = data[0];
    let opts = OpenOptions {
        format: Some(Format::Csv),
        size: (o & 1 == 1).then(|| common::size_from(o, o >> 1)),
        csv: CsvOptions {
            columns: None,
            header: [CsvHeader::Auto, CsvHeader::Yes, CsvHeader::No][(o as usize >> 1) % 3],
            time_unit: [TimeUnit::Auto, TimeUnit::Micros, TimeUnit::Seconds][(o as usize >> 3) % 3],
        },
        clamp_backwards: false,
    };
    if let Ok(src) = open_bytes(Path::new("fuzz.csv"), data[1..].to_vec(), &opts) {
        let all = common::drain(src);
        assert!(all.t.windows(2).all(|w| w[0] <= w[1]), "CSV output not sorted");
    }
});
