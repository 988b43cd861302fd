//! Snow brightness, the coverage matte and the snowy image (spec/compositing.md §5).

use super::{check_param, check_size, gaussian_blur, Grey, RenderError, Rgb};
use crate::composite::presence::{covered_us, PresenceParams};
use crate::events::{Events, Micros, SensorSize};
use serde::{Deserialize, Serialize};

/// The blend mode and the occluded luminance are the compositor's (one definition, used
/// by the event rules and the image side alike).
pub use crate::composite::rules::{occluded_luminance, Blend};

impl std::fmt::Display for Blend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Blend::Over => "over",
            Blend::Additive => "additive",
        })
    }
}

/// Scene lighting. Both use the same brightness formula; they differ in its defaults
/// ([`SnowLight::for_lighting`]) and, in recipes, in the range of `A` (night: low).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Lighting {
    #[default]
    Day,
    /// Low ambient light: flakes are lit mostly by nearby lamps and headlights, i.e. by
    /// the local light term of the blurred hazy luminance.
    Night,
}

impl std::str::FromStr for Lighting {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "day" => Ok(Lighting::Day),
            "night" => Ok(Lighting::Night),
            o => Err(format!("unknown lighting `{o}` (use `day` or `night`)")),
        }
    }
}

impl std::fmt::Display for Lighting {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Lighting::Day => "day",
            Lighting::Night => "night",
        })
    }
}

/// Parameters of the snow brightness `b = min(1, a_amb A + a_loc G(L_haze))`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SnowLight {
    pub a_amb: f64,
    pub a_loc: f64,
    /// Sigma of the Gaussian `G`, pixels.
    pub light_sigma_px: f64,
}

impl Default for SnowLight {
    fn default() -> Self {
        Self::for_lighting(Lighting::Day)
    }
}

impl SnowLight {
    /// Defaults per lighting. Day: the spec's `a_amb = 0.9`, `a_loc = 0.6`, `sigma = 15`.
    /// Night: `a_amb = 0.9` (ambient is already low through a low `A`) and a stronger local
    /// term `a_loc = 1.2`, so flakes near lamps and headlights light up and flakes in the
    /// dark stay dark.
    pub fn for_lighting(l: Lighting) -> Self {
        match l {
            Lighting::Day => Self {
                a_amb: 0.9,
                a_loc: 0.6,
                light_sigma_px: 15.0,
            },
            Lighting::Night => Self {
                a_amb: 0.9,
                a_loc: 1.2,
                light_sigma_px: 15.0,
            },
        }
    }

    fn validate(&self) -> Result<(), RenderError> {
        check_param("a_amb", self.a_amb, self.a_amb >= 0.0, "[0, inf)")?;
        check_param("a_loc", self.a_loc, self.a_loc >= 0.0, "[0, inf)")?;
        let s = self.light_sigma_px;
        check_param(
            "light_sigma_px",
            s,
            (0.0..=1000.0).contains(&s),
            "[0, 1000]",
        )
    }
}

/// Snow brightness `b = min(1, a_amb A + a_loc G(L_haze))` from the hazy luminance.
pub fn brightness(l_haze: &Grey, a: f64, light: &SnowLight) -> Result<Grey, RenderError> {
    check_param("A", a, (0.0..=1.0).contains(&a), "[0, 1]")?;
    light.validate()?;
    let mut g = gaussian_blur(l_haze, light.light_sigma_px);
    for v in g.data.iter_mut() {
        *v = (light.a_amb * a + light.a_loc * *v).min(1.0);
    }
    Ok(g)
}

/// Per-pixel covered time of an exposure, from the compositor's presence intervals.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Matte {
    pub width: usize,
    pub height: usize,
    /// `|P(x, y) ∩ [t0, t1]|` in µs, row-major.
    pub covered_us: Vec<u32>,
    /// `T = t1 - t0 > 0`, µs.
    pub exposure_us: i64,
}

impl Matte {
    /// The matte of exposure `[t0, t1]` from per-pixel covered microseconds (row-major,
    /// one per pixel of `size`), e.g. those [`crate::composite::composite_with_coverage`]
    /// gives.
    pub fn from_covered(
        size: SensorSize,
        covered_us: Vec<u32>,
        t0: Micros,
        t1: Micros,
    ) -> Result<Self, RenderError> {
        if t1 <= t0 {
            return Err(RenderError::Exposure { t0: t0.0, t1: t1.0 });
        }
        check_size("coverage", (covered_us.len(), 1), (size.pixels(), 1))?;
        Ok(Self {
            width: size.width as usize,
            height: size.height as usize,
            covered_us,
            exposure_us: (t1 - t0).0,
        })
    }

    /// Coverage `c = covered / T` in [0, 1].
    pub fn coverage(&self) -> Vec<f64> {
        let t = self.exposure_us as f64;
        self.covered_us.iter().map(|&c| c as f64 / t).collect()
    }

    /// 16-bit matte `(2 covered 65535 + T) div (2 T)`, exact in integers.
    pub fn to_u16(&self) -> Vec<u16> {
        let t = self.exposure_us as u128;
        self.covered_us
            .iter()
            .map(|&c| {
                let c = (c as u128).min(t);
                ((2 * c * 65535 + t) / (2 * t)) as u16
            })
            .collect()
    }

    /// Occlusion mask `c > threshold` as 0 / 255.
    pub fn mask(&self, threshold: f64) -> Vec<u8> {
        self.coverage()
            .iter()
            .map(|&c| if c > threshold { 255 } else { 0 })
            .collect()
    }

    /// Fraction of pixels with `c > threshold` (the occluded-pixel statistic).
    pub fn occluded_fraction(&self, threshold: f64) -> f64 {
        let n = self.covered_us.len().max(1) as f64;
        self.mask(threshold).iter().filter(|&&m| m > 0).count() as f64 / n
    }
}

/// The coverage matte of exposure `[t0, t1]` from placed snow events in the target frame,
/// computed by [`covered_us`] (the compositor's presence code).
pub fn coverage_matte(
    snow: &Events,
    size: SensorSize,
    t0: Micros,
    t1: Micros,
    params: PresenceParams,
) -> Result<Matte, RenderError> {
    if t1 <= t0 {
        return Err(RenderError::Exposure { t0: t0.0, t1: t1.0 });
    }
    // Both presence rules look back at most L = max(w, m) from any event (§4), so only the
    // events within L of the exposure matter: slice them out (exact, and the cost follows
    // the exposure instead of the length of the stream).
    let l = params.overlap_window.0.max(params.max_occlusion.0).max(0);
    let range = snow.window_range(Micros(t0.0 - l), Micros(t1.0 + l + 1));
    let covered = if range.len() == snow.len() {
        covered_us(snow, size, t0, t1, params)
    } else {
        covered_us(&snow.slice(range), size, t0, t1, params)
    };
    Matte::from_covered(size, covered, t0, t1)
}

/// The snowy image from the hazy image, the coverage `c`, the brightness `b`, the opacity
/// `alpha` in [0, 1] and the blend mode, per colour channel.
pub fn snowy(
    i_haze: &Rgb,
    c: &[f64],
    b: &Grey,
    alpha: f64,
    blend: Blend,
) -> Result<Rgb, RenderError> {
    check_param("alpha", alpha, (0.0..=1.0).contains(&alpha), "[0, 1]")?;
    let dims = i_haze.dims();
    check_size("snow brightness", b.dims(), dims)?;
    check_size("coverage", (c.len(), 1), (i_haze.pixels(), 1))?;
    let planes = i_haze.planes.clone().map(|mut p| {
        for ((v, &c), &b) in p.iter_mut().zip(c).zip(&b.data) {
            let k = alpha * c;
            *v = match blend {
                Blend::Over => (1.0 - k) * *v + k * b,
                Blend::Additive => (*v + k * b).clamp(0.0, 1.0),
            };
        }
        p
    });
    Ok(Rgb {
        width: dims.0,
        height: dims.1,
        planes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matte_integer_rounding() {
        let m = Matte {
            width: 4,
            height: 1,
            covered_us: vec![0, 1, 1500, 3000],
            exposure_us: 3000,
        };
        let want: Vec<u16> = m
            .coverage()
            .iter()
            .map(|c| (c * 65535.0 + 0.5).floor() as u16)
            .collect();
        assert_eq!(m.to_u16(), want);
        assert_eq!(m.mask(0.0), vec![0, 255, 255, 255]);
        assert_eq!(m.mask(0.5), vec![0, 0, 0, 255]);
        assert_eq!(m.occluded_fraction(0.0), 0.75);
    }

    #[test]
    fn blends_match_the_occluded_luminance() {
        let i = Rgb::filled(1, 1, [0.3, 0.3, 0.3]);
        let b = Grey::filled(1, 1, 0.9);
        for blend in [Blend::Over, Blend::Additive] {
            let z = snowy(&i, &[1.0], &b, 0.7, blend).unwrap();
            let want = occluded_luminance(0.3, 0.9, 0.7, blend);
            assert!((z.planes[1][0] - want).abs() < 1e-12);
        }
        let z = snowy(&i, &[0.0], &b, 0.7, Blend::Over).unwrap();
        assert_eq!(z.planes[0][0], 0.3);
        assert!(snowy(&i, &[0.0], &b, 1.5, Blend::Over).is_err());
    }

    #[test]
    fn brightness_is_ambient_plus_local() {
        let l = Grey::filled(5, 5, 0.5);
        let b = brightness(&l, 0.4, &SnowLight::default()).unwrap();
        assert!(b
            .data
            .iter()
            .all(|v| (v - (0.9 * 0.4 + 0.6 * 0.5)).abs() < 1e-12));
        let b = brightness(&Grey::filled(3, 3, 1.0), 1.0, &SnowLight::default()).unwrap();
        assert!(b.data.iter().all(|&v| v == 1.0));
    }
}
