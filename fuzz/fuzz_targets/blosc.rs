//! Blosc chunk decoder (snowkey's own zstd + shuffle path, c-blosc for the rest): any bytes
//! as a stored chunk give the right length or an error, never a panic or an out-of-bounds
//! access. Input: 3 bytes of uncompressed size (capped at 1 MiB), then the chunk.
#![no_main]

use libfuzzer_sys::fuzz_target;
use snowkey::io::dsec::blosc_decode;

fuzz_target!(|data: &[u8]| {
    if data.len() < 3 {
        return;
    }
    let n = (u32::from_le_bytes([data[0], data[1], data[2], 0]) as usize).min(1 << 20);
    let mut dest = vec![0u8; n];
    let _ = blosc_decode(&data[3..], &mut dest);
});
