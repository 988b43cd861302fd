//! The recipe as written: serde structs with `deny_unknown_fields`. Fields that resolution
//! checks keep their [`Spanned`] position so errors can point at `line:column`.

use super::dist::Dist;
use serde::Deserialize;
use std::collections::BTreeMap;
use toml::Spanned;

pub type S<T> = Spanned<T>;
pub type PerSplit<T> = BTreeMap<String, T>;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawRecipe {
    pub version: S<i64>,
    pub name: Option<S<String>>,
    pub seed: S<u64>,
    pub splits: S<PerSplit<S<RawSplit>>>,
    pub background: S<RawBackground>,
    pub snow: S<RawSnow>,
    #[serde(default)]
    pub sampling: RawSampling,
    #[serde(default)]
    pub haze: RawHaze,
    #[serde(default)]
    pub augment: RawAugment,
    #[serde(default)]
    pub lighting: RawLighting,
    #[serde(default)]
    pub composite: RawComposite,
    #[serde(default)]
    pub output: RawOutput,
    #[serde(default)]
    pub depth: Option<S<RawDepth>>,
    #[serde(default)]
    pub report: Option<S<RawReport>>,
}

/// `[report]`: reference bands of the occluded-pixel percentage shown in the stats report.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawReport {
    pub bands: Vec<S<RawBand>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawBand {
    pub name: S<String>,
    pub min_pct: S<f64>,
    pub max_pct: S<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSplit {
    /// Output sequences of this split.
    pub sequences: S<i64>,
    /// Frames (samples) per output sequence; or give `samples` (total, spread evenly).
    pub frames_per_sequence: Option<S<i64>>,
    pub samples: Option<S<i64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawBackground {
    /// "dsec" or "synthetic".
    pub source: S<String>,
    /// DSEC: folder that the sequence entries are relative to (relative to the recipe).
    pub root: Option<S<String>>,
    /// DSEC: per split, the sequence folders (relative to `root`).
    pub sequences: Option<S<PerSplit<Vec<S<String>>>>>,
    /// Synthetic driving scenes (the scene generator).
    pub synthetic: Option<S<RawSynthetic>>,
    /// DSEC: per sequence (background name), its lighting "day" / "night"; wins over
    /// `[lighting] mode`.
    pub lighting: Option<S<BTreeMap<String, S<String>>>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSynthetic {
    /// Per split, how many distinct synthetic scenes to generate.
    pub scenes: S<PerSplit<S<i64>>>,
    pub frames: Option<S<i64>>,
    pub fps: Option<S<f64>>,
    pub exposure_us: Option<S<i64>>,
    pub speed_mps: Option<S<f64>>,
    /// "day", "night" or "lighting" (follow the per-sequence lighting draw).
    pub lighting: Option<S<String>>,
    /// The shared cache folder: scenes, simulated clips, depth maps (default: `<out>/.snowkey/cache`).
    pub cache: Option<S<String>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSnow {
    /// "recordings" or "simulated".
    pub source: S<String>,
    /// Recordings: per split, clips `{ path, start_ms, end_ms }`.
    pub recordings: Option<S<PerSplit<Vec<S<RawClip>>>>>,
    /// The snowfall simulator.
    pub simulator: Option<S<RawSnowSim>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawClip {
    pub path: S<String>,
    pub start_ms: Option<S<i64>>,
    pub end_ms: Option<S<i64>>,
    /// Override the sensor geometry of a RAW file without one.
    pub width: Option<S<i64>>,
    pub height: Option<S<i64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSnowSim {
    /// Per split, how many distinct simulated snowfall clips.
    pub clips: S<PerSplit<S<i64>>>,
    pub width: Option<S<i64>>,
    pub height: Option<S<i64>>,
    pub duration_ms: Option<S<i64>>,
    /// Mean number of flakes in view.
    pub flakes: Option<S<f64>>,
    /// Fall speed at depth 1, px/s.
    pub fall_speed_px_s: Option<S<f64>>,
    /// Contrast threshold of the simulated camera (log intensity).
    pub contrast: Option<S<f64>>,
    /// Snowfall from physics: a preset name (light, moderate, heavy, blizzard).
    pub snowfall: Option<S<String>>,
    /// Snowfall rate, mm/h water equivalent, drawn per clip.
    pub snowfall_mm_h: Option<S<Dist<f64>>>,
    /// Mean horizontal wind, m/s, drawn per clip.
    pub wind_m_s: Option<S<Dist<f64>>>,
    /// Set-up: lens focal length (px), aperture (mm), screen and near distances (m).
    pub focal_px: Option<S<f64>>,
    pub aperture_mm: Option<S<f64>>,
    pub screen_m: Option<S<f64>>,
    pub near_m: Option<S<f64>>,
    /// Intensity of the black screen relative to a lit flake, in [0, 1).
    pub black_level: Option<S<f64>>,
    /// How the flakes are lit: "flood" or "camera".
    pub light: Option<S<String>>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSampling {
    pub frames_per_sequence: Option<S<i64>>,
    pub frame_stride: Option<S<i64>>,
    /// "default" (exposure start, max(exposure, 10 ms)), "exposure" or "fixed".
    pub window: Option<S<String>>,
    /// Length of a "fixed" window, ending at the frame time.
    pub window_ms: Option<S<f64>>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawHaze {
    #[serde(rename = "A")]
    pub a: Option<S<Dist<f64>>>,
    pub beta: Option<S<Dist<f64>>>,
    pub z_far_m: Option<S<f64>>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawAugment {
    pub speed: Option<S<Dist<f64>>>,
    pub density: Option<S<Dist<u32>>>,
    pub flip: Option<S<Dist<bool>>>,
    pub rotation_deg: Option<S<Dist<f64>>>,
    pub scale: Option<S<Dist<f64>>>,
    pub translate_px: Option<S<Dist<f64>>>,
    pub alpha: Option<S<Dist<f64>>>,
    pub blend: Option<S<String>>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawLighting {
    pub mode: Option<S<Dist<String>>>,
    #[serde(rename = "night_A")]
    pub night_a: Option<S<Dist<f64>>>,
    pub a_amb: Option<S<Dist<f64>>>,
    pub a_loc: Option<S<Dist<f64>>>,
    /// `a_loc` of night sequences.
    pub night_a_loc: Option<S<Dist<f64>>>,
    pub light_sigma_px: Option<S<f64>>,
    /// `mode = "auto"`: the luma threshold below which a sequence is night.
    pub auto_threshold: Option<S<f64>>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawComposite {
    pub contrast: Option<S<f64>>,
    pub overlap_window_us: Option<S<i64>>,
    pub max_occlusion_us: Option<S<i64>>,
    pub polarity: Option<S<String>>,
    pub haze_thinning: Option<bool>,
    pub refractory_us: Option<S<i64>>,
    pub mask_threshold: Option<S<f64>>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawOutput {
    /// "evsnow" (default) or "dsec".
    pub layout: Option<S<String>>,
    /// "zstd[:LEVEL]", "lz4[:LEVEL]", "gzip[:LEVEL]" or "none" (`recipe::output`).
    pub compression: Option<S<String>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawDepth {
    /// "known", "onnx" or "dsec-disparity".
    pub source: S<String>,
    pub model: Option<S<String>>,
    pub preset: Option<S<String>>,
    pub threads: Option<S<i64>>,
}
