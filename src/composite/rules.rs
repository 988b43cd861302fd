//! The per-pixel rules of Algorithm 2 (spec/compositing.md §5–§6): occluded luminance,
//! the contrast rule, the physical polarity, and the seeded uniforms of haze thinning.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

/// `eps` of the contrast rule.
pub const CONTRAST_EPS: f64 = 1e-3;

/// How the flake is blended over the hazy image.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Blend {
    /// `Z = (1 - alpha c) I + alpha c b`.
    #[default]
    Over,
    /// `Z = clip(I + alpha c b, 0, 1)` (the paper's Eq. 9).
    Additive,
}

impl std::str::FromStr for Blend {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "over" => Ok(Blend::Over),
            "additive" => Ok(Blend::Additive),
            _ => Err(format!("blend `{s}` is not `over` or `additive`")),
        }
    }
}

/// Polarity of kept snow events.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Polarity {
    /// As recorded in front of the black screen.
    #[default]
    Recorded,
    /// Inverted where the flake is darker than the background (`L_occ < L_haze`).
    Physical,
}

impl std::str::FromStr for Polarity {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "recorded" => Ok(Polarity::Recorded),
            "physical" => Ok(Polarity::Physical),
            _ => Err(format!("polarity `{s}` is not `recorded` or `physical`")),
        }
    }
}

/// Luminance of a fully covered pixel (§5).
#[inline]
pub fn occluded_luminance(l_haze: f64, b: f64, alpha: f64, blend: Blend) -> f64 {
    match blend {
        Blend::Over => (1.0 - alpha) * l_haze + alpha * b,
        Blend::Additive => (l_haze + alpha * b).min(1.0),
    }
}

/// The contrast rule (§6.1): the sensor sees a flake iff the log change exceeds `C`.
#[inline]
pub fn snow_visible(l_haze: f64, l_occ: f64, contrast: f64) -> bool {
    ((l_occ + CONTRAST_EPS).ln() - (l_haze + CONTRAST_EPS).ln()).abs() > contrast
}

/// Per-pixel flag: a snow event here is kept by the contrast rule.
pub const KEEP: u8 = 1;
/// Per-pixel flag: a kept snow event here has its polarity inverted.
pub const INVERT: u8 = 2;

/// Flags ([`KEEP`], [`INVERT`]) of one pixel.
#[inline]
pub fn pixel_flags(
    l_haze: f64,
    b: f64,
    alpha: f64,
    blend: Blend,
    contrast: f64,
    polarity: Polarity,
) -> u8 {
    let l_occ = occluded_luminance(l_haze, b, alpha, blend);
    if !snow_visible(l_haze, l_occ, contrast) {
        return 0;
    }
    if polarity == Polarity::Physical && l_occ < l_haze {
        KEEP | INVERT
    } else {
        KEEP
    }
}

/// Keep probability of haze thinning from clean luminance `j`, transmission `t` and
/// atmospheric light `a`: `k = J t / (J t + A (1 - t))`, 1 where the denominator is 0.
pub fn thinning_keep_probability(j: f64, t: f64, a: f64) -> f64 {
    let num = j * t;
    let den = num + a * (1.0 - t);
    if den == 0.0 {
        1.0
    } else {
        (num / den).clamp(0.0, 1.0)
    }
}

/// Identifies the seeded stream of haze-thinning uniforms of one sample:
/// (recipe seed, sequence, sample, "thinning").
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ThinningKey {
    pub seed: u64,
    pub sequence: String,
    pub sample: String,
}

impl ThinningKey {
    pub fn new(seed: u64, sequence: impl Into<String>, sample: impl Into<String>) -> Self {
        Self {
            seed,
            sequence: sequence.into(),
            sample: sample.into(),
        }
    }

    /// The 64-bit stream key: the first 8 bytes (little-endian) of
    /// `sha256(seed_le || len_le(sequence) || sequence || len_le(sample) || sample || "thinning")`.
    pub fn stream(&self) -> ThinningStream {
        let mut h = Sha256::new();
        h.update(self.seed.to_le_bytes());
        for s in [&self.sequence, &self.sample] {
            h.update((s.len() as u64).to_le_bytes());
            h.update(s.as_bytes());
        }
        h.update(b"thinning");
        let d = h.finalize();
        let mut k = [0u8; 8];
        k.copy_from_slice(&d[..8]);
        ThinningStream {
            key: u64::from_le_bytes(k),
        }
    }
}

/// Counter-based uniform generator: `u(index)` is a pure function of key and index.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ThinningStream {
    key: u64,
}

#[inline]
fn splitmix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl ThinningStream {
    /// `u` in `[0, 1)` for the background event at `index` of the background input.
    #[inline]
    pub fn uniform(&self, index: u64) -> f64 {
        let z = splitmix64(
            self.key
                .wrapping_add(index.wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15)),
        );
        let z = splitmix64(z ^ self.key.rotate_left(17));
        (z >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

/// The uniform drawn for background event `index` of the sample `key` (§6, haze thinning).
pub fn thinning_uniform(key: &ThinningKey, index: u64) -> f64 {
    key.stream().uniform(index)
}
