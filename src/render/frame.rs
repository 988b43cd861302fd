//! The whole frame side for one frame: haze, luminance, brightness and, given a matte,
//! the snowy image.

use super::{brightness, haze, snowy, Blend, Grey, Matte, RenderError, Rgb, SnowLight};
use serde::{Deserialize, Serialize};

/// Parameters of the frame side.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FrameParams {
    /// Atmospheric light `A` in [0, 1].
    #[serde(rename = "A")]
    pub a: f64,
    pub beta: f64,
    pub light: SnowLight,
    pub alpha: f64,
    pub blend: Blend,
}

/// Everything the frame side computes.
#[derive(Debug, Clone)]
pub struct FrameOutputs {
    pub haze: Rgb,
    /// Luminance of the hazy image, `L_haze`.
    pub luminance: Grey,
    /// Snow brightness `b`.
    pub brightness: Grey,
    /// The snowy image (with a matte).
    pub snowy: Option<Rgb>,
}

/// Haze `j` with the normalised depth `d`, then brightness, then (with a matte) the snowy
/// image.
pub fn render_frame(
    j: &Rgb,
    d: &[f32],
    p: &FrameParams,
    matte: Option<&Matte>,
) -> Result<FrameOutputs, RenderError> {
    let hz = haze(j, d, p.a, p.beta)?;
    let luminance = hz.luminance();
    let b = brightness(&luminance, p.a, &p.light)?;
    let snowy = match matte {
        Some(m) => {
            super::check_size("matte", (m.width, m.height), hz.dims())?;
            Some(snowy(&hz, &m.coverage(), &b, p.alpha, p.blend)?)
        }
        None => None,
    };
    Ok(FrameOutputs {
        haze: hz,
        luminance,
        brightness: b,
        snowy,
    })
}
