//! Recipes: a versioned TOML file (`version = 1`) -> a validated, resolved [`Recipe`].
//!
//! Two stages as in ripgrep's argument handling: [`raw`] is the file as written (serde,
//! `deny_unknown_fields`, positions kept), [`resolve`] turns it into [`Recipe`] (paths made
//! relative to the recipe file, defaults filled, distributions checked, split leakage
//! rejected). [`inputs`] then checks that every input exists and opens its header.
//! Every error names the recipe key with `line:column`, or the input file.

pub mod dist;
pub mod inputs;
pub mod lighting;
mod output;
pub mod raw;
mod resolve;
pub mod seed;
mod snow;
mod span;

pub use dist::Dist;
pub use lighting::{LightingCfg, LightingMode};
pub use resolve::{load, parse_str};

use crate::events::{Micros, SensorSize};
use serde::Serialize;
use std::path::PathBuf;
use thiserror::Error;

/// The only recipe version this build reads.
pub const RECIPE_VERSION: i64 = 1;

#[derive(Debug, Error)]
pub enum RecipeError {
    #[error("{path}: cannot read the recipe: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}:{line}:{col}: key `{key}`: {message}")]
    Key {
        path: PathBuf,
        line: usize,
        col: usize,
        key: String,
        message: String,
    },
    #[error("{path}:{line}:{col}: {message}")]
    Syntax {
        path: PathBuf,
        line: usize,
        col: usize,
        message: String,
    },
    #[error("{path}: {message} (named by `{key}` in {recipe})")]
    Input {
        path: PathBuf,
        key: String,
        recipe: PathBuf,
        message: String,
    },
}

/// A resolved recipe: everything the planner needs, with defaults filled in.
#[derive(Debug, Clone, Serialize)]
pub struct Recipe {
    /// The recipe file.
    pub path: PathBuf,
    /// Its text, exactly as read (copied to the dataset root as `recipe.toml`).
    #[serde(skip)]
    pub text: String,
    /// sha256 of the text: identifies the recipe of a dataset (resume, --force).
    pub hash: String,
    pub name: String,
    pub seed: u64,
    pub splits: Vec<Split>,
    pub background: BackgroundSource,
    pub snow: SnowSource,
    pub sampling: Sampling,
    pub params: Params,
    pub composite: CompositeCfg,
    pub layout: Layout,
    /// `[output] compression` of the event files; `None`: the layout's default.
    pub compression: Option<crate::io::Compression>,
    pub depth: DepthCfg,
    /// How each background's lighting is chosen (`[lighting] mode`, `[background.lighting]`).
    pub lighting: LightingCfg,
    /// `[report] bands`: reference bands of occluded pixels for the stats report.
    pub report_bands: Vec<ReportBand>,
}

/// A reference band of the occluded-pixel percentage (`[report] bands`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReportBand {
    pub name: String,
    pub min_pct: f64,
    pub max_pct: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Split {
    pub name: String,
    /// Output sequences.
    pub sequences: u32,
    pub frames: FramesRule,
    pub backgrounds: Vec<Background>,
    pub snow: Vec<SnowClip>,
}

/// How many frames each output sequence of a split gets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FramesRule {
    PerSequence(u32),
    /// A total spread evenly; the first `total % sequences` sequences get one more.
    Total(u32),
}

impl FramesRule {
    pub fn frames_of(self, sequence_index: u32, sequences: u32) -> u32 {
        match self {
            FramesRule::PerSequence(n) => n,
            FramesRule::Total(t) => {
                let s = sequences.max(1);
                t / s + u32::from(sequence_index < t % s)
            }
        }
    }
}

#[derive(Debug, Clone, Serialize)]
#[serde(tag = "source", rename_all = "snake_case")]
pub enum BackgroundSource {
    Dsec { root: PathBuf },
    Synthetic(SyntheticCfg),
}

#[derive(Debug, Clone, Serialize)]
pub struct SyntheticCfg {
    pub frames: u32,
    pub fps: f64,
    pub exposure_us: i64,
    pub speed_mps: f64,
    /// "day", "night" or "lighting" (follow the per-sequence lighting draw).
    pub lighting: String,
    /// The shared cache folder (scenes, simulated clips, depth maps); `None`: `<out>/.snowkey/cache`.
    pub cache: Option<PathBuf>,
}

/// One background clip of a split.
#[derive(Debug, Clone, Serialize)]
pub struct Background {
    /// Name used in output sequence names (checked to be a plain file name).
    pub name: String,
    pub kind: BackgroundKind,
}

#[derive(Debug, Clone, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BackgroundKind {
    /// A DSEC sequence folder.
    Dsec { dir: PathBuf },
    /// The `index`-th synthetic scene of the split.
    Synthetic { index: u32 },
}

#[derive(Debug, Clone, Serialize)]
#[serde(tag = "source", rename_all = "snake_case")]
pub enum SnowSource {
    Recordings,
    Simulated(Box<SnowSimCfg>),
}

#[derive(Debug, Clone, Serialize)]
pub struct SnowSimCfg {
    pub size: SensorSize,
    pub duration: Micros,
    /// Mean number of flakes in view.
    pub flakes: f64,
    /// Fall speed at depth 1, px/s.
    pub fall_speed_px_s: f64,
    pub contrast: f64,
    /// Intensity of the black screen.
    pub black_level: f64,
    /// Snowfall from physics (then `flakes` and `fall_speed_px_s` are not used).
    pub physics: Option<SnowPhysicsCfg>,
}

/// `[snow.simulator]` by snowfall: the set-up, and the rate and wind drawn per clip.
#[derive(Debug, Clone, Serialize)]
pub struct SnowPhysicsCfg {
    /// The set-up (and the preset's rate and wind when no distribution is given).
    pub base: crate::simulate::snow::Physics,
    pub rate_mm_h: Dist<f64>,
    pub wind_m_s: Dist<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct SnowClip {
    pub name: String,
    pub kind: ClipKind,
}

#[derive(Debug, Clone, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ClipKind {
    Recording {
        path: PathBuf,
        start: Option<Micros>,
        end: Option<Micros>,
        size: Option<SensorSize>,
    },
    Simulated {
        index: u32,
    },
}

#[derive(Debug, Clone, Serialize)]
pub struct Sampling {
    pub frame_stride: u32,
    pub window: WindowRule,
}

/// The event window of a sample with exposure `[t0, t1]` and frame time `tf`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum WindowRule {
    /// `[t0, t0 + max(t1 - t0, 10 ms))`.
    Default,
    /// `[t0, t1)`.
    Exposure,
    /// `[tf - len, tf)`.
    Fixed(Micros),
}

impl WindowRule {
    pub fn window(self, t0: Micros, t1: Micros, frame_t: Micros) -> (Micros, Micros) {
        match self {
            WindowRule::Default => (t0, t0 + Micros((t1 - t0).0.max(10_000))),
            WindowRule::Exposure => (t0, t1),
            WindowRule::Fixed(len) => (frame_t - len, frame_t),
        }
    }
}

/// Per-sequence parameter distributions.
#[derive(Debug, Clone, Serialize)]
pub struct Params {
    pub haze_a: Dist<f64>,
    pub haze_beta: Dist<f64>,
    pub z_far_m: f64,
    pub speed: Dist<f64>,
    pub density: Dist<u32>,
    pub flip: Dist<bool>,
    pub rotation_deg: Dist<f64>,
    pub scale: Dist<f64>,
    pub translate_px: Dist<f64>,
    pub alpha: Dist<f64>,
    pub blend: String,
    /// `[lighting] mode`: the day / night draw of a forced mode (`"auto"` when auto).
    pub lighting: Dist<String>,
    pub night_a: Dist<f64>,
    pub a_amb: Dist<f64>,
    /// Local-light term of the snow brightness by day, and at night.
    pub a_loc: Dist<f64>,
    pub night_a_loc: Dist<f64>,
    pub light_sigma_px: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct CompositeCfg {
    pub contrast: f64,
    pub overlap_window: Micros,
    pub max_occlusion: Micros,
    /// "recorded" or "physical".
    pub polarity: String,
    pub haze_thinning: bool,
    pub refractory: Micros,
    pub mask_threshold: f64,
}

impl CompositeCfg {
    /// `L = max(w, m)`: the margin processed on both sides of a sample's window.
    pub fn margin(&self) -> Micros {
        Micros(self.overlap_window.0.max(self.max_occlusion.0))
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Layout {
    Evsnow,
    Dsec,
}

#[derive(Debug, Clone, Serialize)]
#[serde(tag = "source", rename_all = "kebab-case")]
pub enum DepthCfg {
    Known,
    Onnx {
        model: PathBuf,
        preset: String,
        threads: u32,
    },
    DsecDisparity,
}

impl DepthCfg {
    pub fn name(&self) -> &'static str {
        match self {
            DepthCfg::Known => "known",
            DepthCfg::Onnx { .. } => "onnx",
            DepthCfg::DsecDisparity => "dsec-disparity",
        }
    }
}
