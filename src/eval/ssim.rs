//! SSIM under the EVSnow and the scikit-image conventions.
//!
//! Both build the SSIM map from Gaussian-weighted local moments (`scipy.ndimage`'s
//! `gaussian_filter`, mode `reflect`); they differ in the window and the axes it spans:
//! EVSnow blurs the whole H x W x 3 array (truncate 4.0, radius 6, the colour axis
//! included) and averages the full map; scikit-image blurs each channel in 2-D
//! (truncate 3.5, radius 5) and averages the map without a 5-pixel border.

use super::{eval_rows, Conventions, EvalError, ImageF64};
use rayon::prelude::*;

const SIGMA: f64 = 1.5;
const K1: f64 = 0.01;
const K2: f64 = 0.03;
const DATA_RANGE: f64 = 255.0;

/// SSIM of `pred` against `gt` (symmetric in its arguments).
pub fn ssim(
    pred: &image::RgbImage,
    gt: &image::RgbImage,
    conv: Conventions,
) -> Result<f64, EvalError> {
    let rows = eval_rows(pred, gt, conv)?;
    let a = ImageF64::from_rgb_rows(pred, rows);
    let b = ImageF64::from_rgb_rows(gt, rows);
    Ok(ssim_f64(&a, &b, conv))
}

/// SSIM of two float images of the same size (0..255 scale), no cropping.
pub fn ssim_f64(a: &ImageF64, b: &ImageF64, conv: Conventions) -> f64 {
    let dims = [a.height, a.width, 3];
    let (truncate, axes): (f64, &[usize]) = match conv {
        Conventions::Evsnow => (4.0, &[0, 1, 2]),
        Conventions::Common => (3.5, &[0, 1]),
    };
    let w = gaussian_weights(SIGMA, truncate);
    let xx: Vec<f64> = a.data.iter().map(|v| v * v).collect();
    let yy: Vec<f64> = b.data.iter().map(|v| v * v).collect();
    let xy: Vec<f64> = a.data.iter().zip(&b.data).map(|(u, v)| u * v).collect();
    let inputs: [&[f64]; 5] = [&a.data, &b.data, &xx, &yy, &xy];
    let m: Vec<Vec<f64>> = inputs
        .par_iter()
        .map(|src| {
            let mut cur = src.to_vec();
            for &ax in axes {
                cur = blur_axis(&cur, dims, ax, &w);
            }
            cur
        })
        .collect();
    let c1 = (K1 * DATA_RANGE).powi(2);
    let c2 = (K2 * DATA_RANGE).powi(2);
    let pad = match conv {
        Conventions::Evsnow => 0,
        Conventions::Common => (w.len() - 1) / 2,
    };
    let (h, wd) = (dims[0], dims[1]);
    let mut sum = 0.0;
    let mut count = 0usize;
    for y in pad..h.saturating_sub(pad) {
        for x in pad..wd.saturating_sub(pad) {
            for c in 0..3 {
                let i = (y * wd + x) * 3 + c;
                let (ux, uy) = (m[0][i], m[1][i]);
                let vx = m[2][i] - ux * ux;
                let vy = m[3][i] - uy * uy;
                let vxy = m[4][i] - ux * uy;
                let s = ((2.0 * ux * uy + c1) * (2.0 * vxy + c2))
                    / ((ux * ux + uy * uy + c1) * (vx + vy + c2));
                sum += s;
                count += 1;
            }
        }
    }
    if count == 0 {
        return f64::NAN;
    }
    sum / count as f64
}

/// Normalised 1-D Gaussian weights of `scipy.ndimage.gaussian_filter1d`:
/// radius `int(truncate * sigma + 0.5)`.
pub fn gaussian_weights(sigma: f64, truncate: f64) -> Vec<f64> {
    let r = (truncate * sigma + 0.5) as i64;
    let w: Vec<f64> = (-r..=r)
        .map(|x| (-0.5 * (x * x) as f64 / (sigma * sigma)).exp())
        .collect();
    let s: f64 = w.iter().sum();
    w.into_iter().map(|v| v / s).collect()
}

/// scipy's `reflect` boundary (`d c b a | a b c d | d c b a`), repeated for short lines.
#[inline]
fn reflect(i: isize, n: usize) -> usize {
    let p = 2 * n as isize;
    let m = i.rem_euclid(p);
    if m < n as isize {
        m as usize
    } else {
        (p - 1 - m) as usize
    }
}

/// Correlate a row-major `dims` array with `w` along `axis`, boundary `reflect`.
pub fn blur_axis(src: &[f64], dims: [usize; 3], axis: usize, w: &[f64]) -> Vec<f64> {
    let strides = [dims[1] * dims[2], dims[2], 1];
    let n = dims[axis];
    let stride = strides[axis];
    let r = (w.len() / 2) as isize;
    let mut out = vec![0.0; src.len()];
    let mut line = vec![0.0; n + 2 * r as usize];
    let map: Vec<usize> = (-r..n as isize + r).map(|i| reflect(i, n)).collect();
    let others: Vec<usize> = (0..3).filter(|&a| a != axis).collect();
    for i in 0..dims[others[0]] {
        for j in 0..dims[others[1]] {
            let base = i * strides[others[0]] + j * strides[others[1]];
            for (k, &m) in map.iter().enumerate() {
                line[k] = src[base + m * stride];
            }
            for k in 0..n {
                let acc: f64 = w
                    .iter()
                    .zip(&line[k..k + w.len()])
                    .map(|(a, b)| a * b)
                    .sum();
                out[base + k * stride] = acc;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_match_scipy_radius_and_sum() {
        assert_eq!(gaussian_weights(1.5, 4.0).len(), 13);
        assert_eq!(gaussian_weights(1.5, 3.5).len(), 11);
        let s: f64 = gaussian_weights(1.5, 4.0).iter().sum();
        assert!((s - 1.0).abs() < 1e-12);
    }

    #[test]
    fn reflect_on_a_short_colour_axis_matches_scipy() {
        // scipy.ndimage.gaussian_filter1d([1, 0, 0], 1.5, mode='reflect', truncate=4.0)
        let w = gaussian_weights(1.5, 4.0);
        let out = blur_axis(&[1.0, 0.0, 0.0], [1, 1, 3], 2, &w);
        let want = [0.48013842, 0.3309343, 0.18892727];
        for (a, b) in out.iter().zip(want) {
            assert!((a - b).abs() < 1e-7, "{out:?}");
        }
    }

    #[test]
    fn identical_images_have_ssim_one() {
        let img =
            image::RgbImage::from_fn(20, 90, |x, y| image::Rgb([(x * 9) as u8, (y * 2) as u8, 7]));
        for c in [Conventions::Evsnow, Conventions::Common] {
            let s = ssim(&img, &img, c).unwrap();
            assert!((s - 1.0).abs() < 1e-12, "{c}: {s}");
        }
    }

    #[test]
    fn different_images_score_below_one() {
        let a =
            image::RgbImage::from_fn(20, 90, |x, y| image::Rgb([(x * 9) as u8, (y * 2) as u8, 7]));
        let b = image::RgbImage::from_fn(20, 90, |x, y| {
            image::Rgb([((x * y) % 251) as u8, 3, (y * 2) as u8])
        });
        for c in [Conventions::Evsnow, Conventions::Common] {
            let s = ssim(&a, &b, c).unwrap();
            assert!(s < 0.9 && s > -1.0, "{c}: {s}");
        }
    }
}
