//! Haze (spec/compositing.md §7): `I = J t + A (1 - t)`, `t = exp(-beta d)`, with `d` the
//! normalised depth in [0, 1].

use super::{check_param, check_size, RenderError, Rgb};
use serde::{Deserialize, Serialize};

/// Default far plane of the metric rule `d = min(1, Z / z_far)`, metres.
pub const DEFAULT_Z_FAR_M: f64 = 100.0;

/// What a depth map holds, and so which rule of §7 turns it into `d`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase", tag = "kind")]
pub enum DepthKind {
    /// Already the normalised depth `d` in [0, 1]: used as is.
    Depth,
    /// Relative inverse depth (monocular networks): `n` = min-max normalised over the
    /// frame, `d = 1 - n` (`d = 1` everywhere if the map is constant).
    Inverse,
    /// Metric depth `Z` in metres: `d = min(1, Z / z_far)`; `+inf` (sky) and `0` (invalid)
    /// give `d = 1`.
    Metric { z_far_m: f64 },
}

/// Transmission `t = exp(-beta d)`.
#[inline]
pub fn transmission(d: f64, beta: f64) -> f64 {
    (-beta * d).exp()
}

/// One channel value of the hazy image: `J t + A (1 - t)`.
#[inline]
pub fn haze_pixel(j: f64, d: f64, a: f64, beta: f64) -> f64 {
    let t = transmission(d, beta);
    j * t + a * (1.0 - t)
}

/// The hazy image of `j` given the normalised depth `d` (row-major, the size of `j`),
/// atmospheric light `a` in [0, 1] and scattering coefficient `beta >= 0`.
pub fn haze(j: &Rgb, d: &[f32], a: f64, beta: f64) -> Result<Rgb, RenderError> {
    check_param("A", a, (0.0..=1.0).contains(&a), "[0, 1]")?;
    check_param("beta", beta, beta >= 0.0 && beta.is_finite(), "[0, inf)")?;
    if d.len() != j.pixels() {
        return Err(RenderError::Size {
            what: "depth map",
            got_w: d.len(),
            got_h: 1,
            want_w: j.width,
            want_h: j.height,
        });
    }
    let t: Vec<f64> = d.iter().map(|&d| transmission(d as f64, beta)).collect();
    let planes = j.planes.clone().map(|mut p| {
        for (v, &t) in p.iter_mut().zip(&t) {
            *v = *v * t + a * (1.0 - t);
        }
        p
    });
    Ok(Rgb {
        width: j.width,
        height: j.height,
        planes,
    })
}

fn bad(what: &'static str, i: usize, w: usize, value: f32, problem: &'static str) -> RenderError {
    RenderError::BadValue {
        what,
        x: i % w.max(1),
        y: i / w.max(1),
        value,
        problem,
    }
}

/// Turn a depth map (`width` x `height`, row-major) of the given kind into `d` in [0, 1]
/// (the rules of §7). NaN and negative values are errors for every kind; a `Depth` map
/// must lie in [0, 1]; an `Inverse` map must be finite.
pub fn normalised_depth(
    map: &[f32],
    (width, height): (usize, usize),
    kind: DepthKind,
) -> Result<Vec<f32>, RenderError> {
    check_size("depth map", (map.len(), 1), (width * height, 1))?;
    const WHAT: &str = "depth map";
    for (i, &v) in map.iter().enumerate() {
        if v.is_nan() {
            return Err(bad(WHAT, i, width, v, "NaN"));
        }
        if v < 0.0 {
            return Err(bad(WHAT, i, width, v, "negative"));
        }
    }
    match kind {
        DepthKind::Depth => {
            if let Some(i) = map.iter().position(|&v| v > 1.0) {
                return Err(bad(
                    WHAT,
                    i,
                    width,
                    map[i],
                    "above 1 (a `depth` map is d in [0, 1]; use --depth-kind metric for metres)",
                ));
            }
            Ok(map.to_vec())
        }
        DepthKind::Inverse => {
            if let Some(i) = map.iter().position(|v| !v.is_finite()) {
                return Err(bad(
                    WHAT,
                    i,
                    width,
                    map[i],
                    "infinite (inverse depth must be finite)",
                ));
            }
            let (lo, hi) = map
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
                    (lo.min(v as f64), hi.max(v as f64))
                });
            let span = hi - lo;
            if span.is_nan() || span <= 0.0 {
                return Ok(vec![1.0; map.len()]);
            }
            Ok(map
                .iter()
                .map(|&v| (1.0 - (v as f64 - lo) / span) as f32)
                .collect())
        }
        DepthKind::Metric { z_far_m } => {
            check_param(
                "z_far",
                z_far_m,
                z_far_m > 0.0 && z_far_m.is_finite(),
                "(0, inf)",
            )?;
            Ok(map
                .iter()
                .map(|&z| {
                    if z == 0.0 || !z.is_finite() {
                        1.0
                    } else {
                        (z as f64 / z_far_m).min(1.0) as f32
                    }
                })
                .collect())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rules_of_section_7() {
        let inv = normalised_depth(&[0.0, 2.0, 4.0], (3, 1), DepthKind::Inverse).unwrap();
        assert_eq!(inv, vec![1.0, 0.5, 0.0]);
        let c = normalised_depth(&[3.0; 4], (2, 2), DepthKind::Inverse).unwrap();
        assert_eq!(c, vec![1.0; 4]);
        let m = DepthKind::Metric { z_far_m: 100.0 };
        let d = normalised_depth(&[50.0, 200.0, f32::INFINITY, 0.0], (4, 1), m).unwrap();
        assert_eq!(d, vec![0.5, 1.0, 1.0, 1.0]);
        let e = normalised_depth(&[0.1, f32::NAN], (2, 1), DepthKind::Depth).unwrap_err();
        assert!(e.to_string().contains("(1, 0)"), "{e}");
        assert!(normalised_depth(&[-1.0], (1, 1), m).is_err());
        assert!(normalised_depth(&[1.5], (1, 1), DepthKind::Depth).is_err());
    }

    #[test]
    fn haze_limits() {
        let j = Rgb::filled(2, 1, [0.2, 0.4, 0.6]);
        let h = haze(&j, &[0.0, 1.0], 0.8, 1e6).unwrap();
        assert_eq!(h.planes[0][0], 0.2);
        assert!((h.planes[2][1] - 0.8).abs() < 1e-12);
        assert!(haze(&j, &[0.0], 0.8, 1.0).is_err());
        assert!(haze(&j, &[0.0, 0.0], 1.2, 1.0).is_err());
    }
}
