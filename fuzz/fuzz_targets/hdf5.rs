//! DSEC / EVSnow HDF5 event files: the bytes are written to a scratch file and opened the
//! way `snowkey inspect` and the pipeline do (format sniffing, `ms_to_idx`, `t_offset`,
//! direct chunk reads with Blosc, windowed reads). No panics; events stay inside the
//! declared sensor. The HDF5 parser itself is libhdf5 (C): a crash inside it is reported
//! by libFuzzer like any other.
#![no_main]

use libfuzzer_sys::fuzz_target;
use snowkey::io::dsec::DsecEventFile;
use snowkey::io::{open_events, OpenOptions};
use snowkey::Micros;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let path = std::env::temp_dir().join(format!("snowkey-fuzz-{}.h5", std::process::id()));
    if std::fs::write(&path, data).is_err() {
        return;
    }
    if let Ok(src) = open_events(&path, &OpenOptions::default()) {
        common::drain(src);
    }
    if let Ok(f) = DsecEventFile::open(&path) {
        if let (Some(a), Some(b)) = (f.first_t(), f.last_t()) {
            let mid = a.0 + (b.0 - a.0) / 2;
            if let Ok(ev) = f.read_window(Micros(a.0), Micros(mid.saturating_add(1))) {
                assert!(ev.t.windows(2).all(|w| w[0] <= w[1]), "window not sorted");
            }
        }
    }
});
