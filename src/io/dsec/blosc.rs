//! Blosc 1 buffer decoding. Buffers whose blocks are zstd-compressed with byte shuffle (or
//! none) — what DSEC and snowkey write — are decoded here with one reused zstd context per
//! thread: c-blosc calls `ZSTD_decompress` per block, which builds a fresh context each
//! time (an allocation plus a `cpuid`, slow in a VM). Every other flavour (lz4, bitshuffle,
//! delta, ...) goes to c-blosc's own `blosc_decompress_ctx`.

const HEADER: usize = 16;
const FLAG_SHUFFLE: u8 = 0x1;
const FLAG_MEMCPYED: u8 = 0x2;
const FLAG_BITSHUFFLE: u8 = 0x4;
const FLAG_DELTA: u8 = 0x8;
const FLAG_DONT_SPLIT: u8 = 0x10;
const CODEC_ZSTD: u8 = 4;
const MAX_SPLITS: usize = 16;
const MIN_BUFFERSIZE: usize = 128;

/// A zstd decompression context owned by one thread.
struct Dctx(*mut zstd_sys::ZSTD_DCtx);

impl Drop for Dctx {
    fn drop(&mut self) {
        // SAFETY: created by ZSTD_createDCtx, freed once.
        unsafe {
            zstd_sys::ZSTD_freeDCtx(self.0);
        }
    }
}

thread_local! {
    static DCTX: Dctx = Dctx(unsafe { zstd_sys::ZSTD_createDCtx() });
    static TMP: std::cell::RefCell<Vec<u8>> = const { std::cell::RefCell::new(Vec::new()) };
}

fn rd32(b: &[u8], at: usize) -> Option<usize> {
    let s = b.get(at..at + 4)?;
    let v = i32::from_le_bytes([s[0], s[1], s[2], s[3]]);
    usize::try_from(v).ok()
}

/// Decompress the Blosc buffer `raw` into `dest` (exactly its uncompressed size).
pub fn decode(raw: &[u8], dest: &mut [u8]) -> Result<(), String> {
    let nbytes = dest.len();
    let mut n: usize = 0;
    // SAFETY: `raw` is a live buffer of `raw.len()` bytes; validate only reads the header.
    let ok = unsafe { blosc_src::blosc_cbuffer_validate(raw.as_ptr().cast(), raw.len(), &mut n) };
    if ok != 0 || n != nbytes {
        return Err(format!(
            "not a valid Blosc buffer of {nbytes} bytes (header says {n}; corrupt file)"
        ));
    }
    let flags = raw[2];
    let codec = (flags >> 5) & 0x7;
    let simple = flags & (FLAG_BITSHUFFLE | FLAG_DELTA) == 0;
    if flags & FLAG_MEMCPYED == 0 && codec == CODEC_ZSTD && simple {
        return decode_zstd(raw, dest).ok_or_else(|| "corrupt Blosc/zstd data".to_string());
    }
    // SAFETY: validated above that decompressing `raw` gives `nbytes` bytes, and `dest`
    // holds exactly `nbytes`; blosc_decompress_ctx uses no global state.
    let got = unsafe {
        blosc_src::blosc_decompress_ctx(raw.as_ptr().cast(), dest.as_mut_ptr().cast(), nbytes, 1)
    };
    if got < 0 || got as usize != nbytes {
        return Err(format!(
            "Blosc decompression failed (code {got}; corrupt file)"
        ));
    }
    Ok(())
}

/// The zstd path of c-blosc's `blosc_d`, block by block; `None` on any inconsistency.
fn decode_zstd(raw: &[u8], dest: &mut [u8]) -> Option<()> {
    let flags = raw[2];
    let typesize = raw[3] as usize;
    let nbytes = dest.len();
    let blocksize = rd32(raw, 8)?;
    // Blosc never makes blocks larger than the buffer; a header that says so is corrupt
    // (and would size the scratch buffer from the file: a fuzz finding).
    if blocksize == 0 || typesize == 0 || blocksize > nbytes {
        return None;
    }
    let nblocks = nbytes.div_ceil(blocksize);
    let shuffle = flags & FLAG_SHUFFLE != 0 && typesize > 1;
    TMP.with(|tmp| {
        let mut tmp = tmp.borrow_mut();
        tmp.resize(blocksize, 0);
        for j in 0..nblocks {
            let start = rd32(raw, HEADER + 4 * j)?;
            let bsize = blocksize.min(nbytes - j * blocksize);
            let leftover = bsize < blocksize;
            let out = &mut dest[j * blocksize..j * blocksize + bsize];
            let split = flags & FLAG_DONT_SPLIT == 0
                && typesize <= MAX_SPLITS
                && blocksize / typesize >= MIN_BUFFERSIZE
                && !leftover;
            let nsplits = if split { typesize } else { 1 };
            let neblock = bsize / nsplits;
            let target: &mut [u8] = if shuffle { &mut tmp[..bsize] } else { out };
            let mut off = start;
            for s in 0..nsplits {
                let cbytes = rd32(raw, off)?;
                off += 4;
                let src = raw.get(off..off + cbytes)?;
                let dst = &mut target[s * neblock..(s + 1) * neblock];
                if cbytes == neblock {
                    dst.copy_from_slice(src);
                } else {
                    let got = DCTX.with(|d| {
                        // SAFETY: `src`/`dst` are live slices of the lengths passed; the
                        // context belongs to this thread.
                        unsafe {
                            zstd_sys::ZSTD_decompressDCtx(
                                d.0,
                                dst.as_mut_ptr().cast(),
                                dst.len(),
                                src.as_ptr().cast(),
                                src.len(),
                            )
                        }
                    });
                    // SAFETY: a pure function of its argument.
                    if unsafe { zstd_sys::ZSTD_isError(got) } != 0 || got != neblock {
                        return None;
                    }
                }
                off += cbytes;
            }
            if shuffle {
                unshuffle(typesize, &tmp[..bsize], out);
            }
        }
        Some(())
    })
}

/// Blosc's byte unshuffle: `src` holds byte `k` of every element, then byte `k + 1`, ...;
/// trailing bytes that do not fill an element are copied as they are.
fn unshuffle(typesize: usize, src: &[u8], dest: &mut [u8]) {
    let n = src.len() / typesize;
    match typesize {
        2 => {
            let (a, b) = src[..2 * n].split_at(n);
            for (i, d) in dest[..2 * n].chunks_exact_mut(2).enumerate() {
                d[0] = a[i];
                d[1] = b[i];
            }
        }
        4 => {
            let (a, r) = src[..4 * n].split_at(n);
            let (b, r) = r.split_at(n);
            let (c, e) = r.split_at(n);
            // Zipped iterators (no index bounds checks) so that the compiler vectorises.
            let it = a.iter().zip(b).zip(c).zip(e);
            for (d, (((&a, &b), &c), &e)) in dest[..4 * n].chunks_exact_mut(4).zip(it) {
                let v = u32::from(a) | u32::from(b) << 8 | u32::from(c) << 16 | u32::from(e) << 24;
                d.copy_from_slice(&v.to_le_bytes());
            }
        }
        8 if n > 0 => {
            let lanes: Vec<&[u8]> = src[..8 * n].chunks_exact(n).collect();
            for (i, d) in dest[..8 * n].chunks_exact_mut(8).enumerate() {
                let mut v = 0u64;
                for (k, lane) in lanes.iter().enumerate() {
                    v |= u64::from(lane[i]) << (8 * k);
                }
                d.copy_from_slice(&v.to_le_bytes());
            }
        }
        _ => {
            for i in 0..n {
                for k in 0..typesize {
                    dest[i * typesize + k] = src[k * n + i];
                }
            }
        }
    }
    let tail = n * typesize;
    dest[tail..].copy_from_slice(&src[tail..]);
}

#[cfg(test)]
mod tests {
    use super::{decode, unshuffle};

    /// zstd + shuffle, as DSEC and snowkey write it.
    fn compress(src: &[u8], typesize: usize) -> Vec<u8> {
        let mut out = vec![0u8; src.len() + 64];
        // SAFETY: live buffers of the lengths passed, a NUL-terminated compressor name.
        let n = unsafe {
            blosc_src::blosc_compress_ctx(
                5,
                1,
                typesize,
                src.len(),
                src.as_ptr().cast(),
                out.as_mut_ptr().cast(),
                out.len(),
                c"zstd".as_ptr(),
                0,
                1,
            )
        };
        assert!(n > 0);
        out.truncate(n as usize);
        out
    }

    #[test]
    fn zstd_round_trip_and_corrupt_headers() {
        let src: Vec<u8> = (0..40_000u32).flat_map(|i| (i / 7).to_le_bytes()).collect();
        let raw = compress(&src, 4);
        let mut got = vec![0u8; src.len()];
        decode(&raw, &mut got).unwrap();
        assert_eq!(got, src);
        // A block size beyond the buffer (a fuzz finding: it sized a scratch buffer from
        // the file) and a zero block size are errors, not allocations.
        for bs in [u32::MAX >> 1, src.len() as u32 + 1, 0] {
            let mut bad = raw.clone();
            bad[8..12].copy_from_slice(&bs.to_le_bytes());
            assert!(decode(&bad, &mut got).is_err(), "block size {bs}");
        }
        // Truncated anywhere: an error.
        for cut in [0, 15, 16, raw.len() / 2, raw.len() - 1] {
            assert!(decode(&raw[..cut], &mut got).is_err(), "cut at {cut}");
        }
    }

    #[test]
    fn unshuffle_matches_definition() {
        // Lengths with whole elements plus a tail, and shorter than one element.
        for (ts, len) in [1usize, 2, 3, 4, 8]
            .iter()
            .flat_map(|&ts| [(ts, 37 * ts + 3), (ts, ts - 1)])
        {
            let src: Vec<u8> = (0..len).map(|i| (i * 7 % 251) as u8).collect();
            let mut got = vec![0u8; len];
            unshuffle(ts, &src, &mut got);
            let n = len / ts;
            for i in 0..n {
                for k in 0..ts {
                    assert_eq!(got[i * ts + k], src[k * n + i]);
                }
            }
            assert_eq!(got[n * ts..], src[n * ts..]);
        }
    }
}
