//! Seeds: every random draw of a dataset comes from a generator seeded by
//! (recipe seed, sequence id, sample id, stage name), hashed with sha2. Nothing depends on
//! thread count, shard or order of execution.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sha2::{Digest, Sha256};

/// The sample id of sequence-level draws (one per output sequence).
pub const SEQUENCE_LEVEL: &str = "";

/// A 64-bit seed from the recipe seed and a path of names (length-prefixed, so that
/// `("ab", "c")` and `("a", "bc")` differ).
pub fn derive(recipe_seed: u64, sequence: &str, sample: &str, stage: &str) -> u64 {
    let mut h = Sha256::new();
    h.update(b"snowkey-seed-v1");
    h.update(recipe_seed.to_le_bytes());
    for part in [sequence, sample, stage] {
        h.update((part.len() as u64).to_le_bytes());
        h.update(part.as_bytes());
    }
    let d = h.finalize();
    let mut b = [0u8; 8];
    b.copy_from_slice(&d[..8]);
    u64::from_le_bytes(b)
}

/// A generator for one stage of one sample (or of a sequence: `sample = SEQUENCE_LEVEL`).
pub fn rng(recipe_seed: u64, sequence: &str, sample: &str, stage: &str) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(derive(recipe_seed, sequence, sample, stage))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_differ_by_every_part_and_are_stable() {
        let a = derive(7, "seq", "000000", "haze");
        assert_eq!(a, derive(7, "seq", "000000", "haze"));
        assert_ne!(a, derive(8, "seq", "000000", "haze"));
        assert_ne!(a, derive(7, "seq2", "000000", "haze"));
        assert_ne!(a, derive(7, "seq", "000001", "haze"));
        assert_ne!(a, derive(7, "seq", "000000", "snow"));
        assert_ne!(derive(7, "ab", "c", "x"), derive(7, "a", "bc", "x"));
    }
}
