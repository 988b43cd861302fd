//! `meta/<name>.json`: everything needed to regenerate one sample (PROTOCOL.md schema).

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleMeta {
    pub snowkey_version: String,
    pub recipe_hash: String,
    pub split: String,
    pub sequence: String,
    pub name: String,
    pub seed_path: SeedPath,
    pub sources: Sources,
    pub window: Span,
    pub exposure: Span,
    pub frame: FrameRef,
    pub haze: HazeMeta,
    pub snow: SnowMeta,
    pub lighting: String,
    /// Why the sample has its lighting (absent in datasets of older snowkey versions).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lighting_basis: Option<LightingBasis>,
    pub composite: CompositeMeta,
    pub counts: CountsMeta,
    pub occluded_fraction: f64,
    pub metrics: Metrics,
    /// sha256 of every output file of the sample except the meta itself, keyed by the
    /// path relative to the sequence folder.
    pub hashes: BTreeMap<String, String>,
}

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SeedPath {
    pub recipe_seed: u64,
    pub sequence: String,
    pub sample: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sources {
    pub background: BackgroundRef,
    pub snow: Vec<SnowRef>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BackgroundRef {
    pub path: String,
    pub t0: i64,
    pub t1: i64,
}

/// One density layer: the snow clip, the layer's offset into it, and the source-time
/// range that the sample read.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SnowRef {
    pub path: String,
    pub layer: u32,
    pub offset_us: i64,
    pub t0: i64,
    pub t1: i64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Span {
    pub t0: i64,
    pub t1: i64,
}

/// The background frame of the sample.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameRef {
    pub index: usize,
    pub t: i64,
    pub path: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HazeMeta {
    #[serde(rename = "A")]
    pub a: f64,
    pub beta: f64,
    pub z_far_m: f64,
    pub depth_source: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SnowMeta {
    pub speed: f64,
    pub density: u32,
    pub flip: bool,
    pub alpha: f64,
    pub blend: String,
    pub a_amb: f64,
    pub a_loc: f64,
    pub light_sigma_px: f64,
    pub rotation_deg: f64,
    pub scale: f64,
    pub translate_px: [f64; 2],
    pub clip: String,
    /// Snowfall rate of a simulated clip by physics, mm/h water equivalent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub snowfall_mm_h: Option<f64>,
    /// The whole drawn augmentation as `augment` applies it: speed, flip and per layer
    /// the offset into the clip and the jitter (rotation in radians).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub augment: Option<crate::augment::SnowAugment>,
}

/// Where the lighting of a sample comes from: its background and the rule that decided.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LightingBasis {
    /// The background sequence (DSEC folder name or synthetic scene name).
    pub background: String,
    /// `"auto"` (classified from the background's frames), `"table"`
    /// (`[background.lighting]`), `"drawn"` (the `[lighting] mode` draw, a forced mode) or
    /// `"scene"` (a synthetic scene's own lighting).
    pub source: String,
    /// What `auto` saw in the background (source `auto`, and `drawn` over DSEC).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub auto: Option<AutoLightingMeta>,
}

/// `auto`'s classification of a background: the lighting, the value it is based on (the
/// median over a few frames of each frame's upper-half median luma) and the threshold.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AutoLightingMeta {
    pub lighting: String,
    pub value: f64,
    pub threshold: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CompositeMeta {
    pub contrast: f64,
    pub overlap_window_us: i64,
    pub max_occlusion_us: i64,
    pub polarity: String,
    pub haze_thinning: bool,
    pub refractory_us: i64,
    pub mask_threshold: f64,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct CountsMeta {
    pub background_kept: u64,
    pub background_dropped: u64,
    pub snow_kept: u64,
    pub snow_dropped: u64,
    /// Background events outside camRect0 after rectification (not counted above).
    pub background_outside: u64,
    /// Placed snow events outside the target frame (not counted above).
    pub snow_outside: u64,
}

/// Snowy image against the ground truth (EVSnow conventions); PSNR `null` if infinite.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    pub psnr: Option<f64>,
    pub ssim: Option<f64>,
}
