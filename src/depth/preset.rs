//! Network presets: input size, stride, normalisation and what the output means.

use super::DepthError;
use crate::render::DepthKind;
use serde::{Deserialize, Serialize};

/// What a network outputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OutputKind {
    /// Relative inverse depth (DPT, MiDaS, Depth Anything): `d = 1 - n`.
    Inverse,
    /// Metric depth in metres: `d = min(1, Z / z_far)`.
    Metric,
    /// Normalised depth `d` in [0, 1] directly.
    Depth,
}

impl OutputKind {
    pub fn depth_kind(self, z_far_m: f64) -> DepthKind {
        match self {
            OutputKind::Inverse => DepthKind::Inverse,
            OutputKind::Metric => DepthKind::Metric { z_far_m },
            OutputKind::Depth => DepthKind::Depth,
        }
    }
}

/// Named presets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PresetName {
    Dpt,
    MidasSmall,
    DepthAnythingV2,
    Custom,
}

impl std::str::FromStr for PresetName {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "dpt" => Ok(PresetName::Dpt),
            "midas-small" => Ok(PresetName::MidasSmall),
            "depth-anything-v2" => Ok(PresetName::DepthAnythingV2),
            "custom" => Ok(PresetName::Custom),
            o => Err(format!(
                "unknown preset `{o}` (use dpt, midas-small, depth-anything-v2 or custom)"
            )),
        }
    }
}

const IMAGENET_MEAN: [f32; 3] = [0.485, 0.456, 0.406];
const IMAGENET_STD: [f32; 3] = [0.229, 0.224, 0.225];

/// How a frame becomes the network input and what comes out.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Preset {
    pub name: PresetName,
    /// Input `(width, height)`; with `keep_aspect` the shorter side becomes
    /// `max(width, height)` instead (Depth Anything's `lower_bound` resize).
    pub input: (usize, usize),
    /// Both input sides are made multiples of this.
    pub stride: usize,
    /// `keep_aspect = false`: resize to `input` exactly (DPT, MiDaS).
    pub keep_aspect: bool,
    /// Per-channel normalisation `(v - mean) / std` of RGB in [0, 1].
    pub mean: [f32; 3],
    pub std: [f32; 3],
    pub output: OutputKind,
}

impl Preset {
    /// DPT (Ranftl et al. 2021, as in the DSEC-Snow paper): 384 x 384, mean 0.5, std 0.5,
    /// relative inverse depth.
    pub fn dpt() -> Self {
        Self {
            name: PresetName::Dpt,
            input: (384, 384),
            stride: 32,
            keep_aspect: false,
            mean: [0.5; 3],
            std: [0.5; 3],
            output: OutputKind::Inverse,
        }
    }

    /// MiDaS v2.1 small: 256 x 256, ImageNet normalisation, relative inverse depth.
    pub fn midas_small() -> Self {
        Self {
            name: PresetName::MidasSmall,
            input: (256, 256),
            stride: 32,
            keep_aspect: false,
            mean: IMAGENET_MEAN,
            std: IMAGENET_STD,
            output: OutputKind::Inverse,
        }
    }

    /// Depth Anything V2: shorter side 518, sides multiples of 14 (aspect kept),
    /// ImageNet normalisation, relative inverse depth.
    pub fn depth_anything_v2() -> Self {
        Self {
            name: PresetName::DepthAnythingV2,
            input: (518, 518),
            stride: 14,
            keep_aspect: true,
            mean: IMAGENET_MEAN,
            std: IMAGENET_STD,
            output: OutputKind::Inverse,
        }
    }

    pub fn named(name: PresetName) -> Result<Self, DepthError> {
        match name {
            PresetName::Dpt => Ok(Self::dpt()),
            PresetName::MidasSmall => Ok(Self::midas_small()),
            PresetName::DepthAnythingV2 => Ok(Self::depth_anything_v2()),
            PresetName::Custom => Err(DepthError::Preset(
                "the custom preset needs its fields (input, stride, keep_aspect, mean, std, output)".into(),
            )),
        }
    }

    /// Check the fields (used for custom presets from a recipe).
    pub fn validate(&self) -> Result<(), DepthError> {
        let bad = |m: String| Err(DepthError::Preset(m));
        let (w, h) = self.input;
        if w == 0 || h == 0 || w > 4096 || h > 4096 {
            return bad(format!("input {w} x {h} must be within 1..=4096"));
        }
        if self.stride == 0 || self.stride > 1024 {
            return bad(format!("stride {} must be within 1..=1024", self.stride));
        }
        if !self.keep_aspect && (w % self.stride != 0 || h % self.stride != 0) {
            return bad(format!(
                "input {w} x {h} is not a multiple of stride {}",
                self.stride
            ));
        }
        if self.std.iter().any(|&s| s.is_nan() || s <= 0.0)
            || self.mean.iter().any(|m| !m.is_finite())
        {
            return bad("std must be > 0 and mean finite".into());
        }
        Ok(())
    }

    /// The network input `(width, height)` for a frame of `(fw, fh)`.
    pub fn input_size(&self, (fw, fh): (usize, usize)) -> (usize, usize) {
        if !self.keep_aspect {
            return self.input;
        }
        // Depth Anything's `lower_bound` resize: scale so both sides reach the target,
        // round each side to the nearest multiple of the stride, up if that undershoots.
        let target = self.input.0.max(self.input.1) as f64;
        let scale = (target / fw as f64).max(target / fh as f64);
        let fit = |v: f64| {
            let s = self.stride as f64;
            let mut m = (v / s).round() * s;
            if m < target {
                m = (v / s).ceil() * s;
            }
            m.max(s) as usize
        };
        (fit(fw as f64 * scale), fit(fh as f64 * scale))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn input_sizes() {
        assert_eq!(Preset::dpt().input_size((640, 480)), (384, 384));
        assert_eq!(Preset::midas_small().input_size((640, 480)), (256, 256));
        let da = Preset::depth_anything_v2().input_size((640, 480));
        assert_eq!(da, (686, 518));
        assert_eq!(da.0 % 14, 0);
        for p in [
            Preset::dpt(),
            Preset::midas_small(),
            Preset::depth_anything_v2(),
        ] {
            p.validate().unwrap();
        }
        let mut c = Preset::dpt();
        c.input = (100, 96);
        assert!(c.validate().is_err());
    }
}
