//! SSIM under the EVSnow and the scikit-image conventions.
//!
//! Both build the SSIM map from Gaussian-weighted local moments (`scipy.ndimage`'s
//! `gaussian_filter`, mode `reflect`); they differ in the window and the axes it spans:
//! EVSnow blurs the whole H x W x 3 array (truncate 4.0, radius 6, the colour axis
//! included) and averages the full map; scikit-image blurs each channel in 2-D
//! (truncate 3.5, radius 5) and averages the map without a 5-pixel border.

use super::{eval_rows, Conventions, EvalError, ImageF64};
use multiversion::multiversion;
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
    let rows = eval_rows(pred, gt, conv)? as usize;
    let line = pred.width() as usize * 3;
    let row = |img: &image::RgbImage, y: usize, out: &mut [f64]| {
        for (o, &v) in out.iter_mut().zip(&img.as_raw()[y * line..(y + 1) * line]) {
            *o = v as f64;
        }
    };
    Ok(ssim_rows(
        rows,
        pred.width() as usize,
        |y, out| row(pred, y, out),
        |y, out| row(gt, y, out),
        conv,
    ))
}

/// SSIM of two float images of the same size (0..255 scale), no cropping.
pub fn ssim_f64(a: &ImageF64, b: &ImageF64, conv: Conventions) -> f64 {
    let line = a.width * 3;
    let row = |img: &ImageF64, y: usize, out: &mut [f64]| {
        out.copy_from_slice(&img.data[y * line..(y + 1) * line])
    };
    ssim_rows(
        a.height,
        a.width,
        |y, out| row(a, y, out),
        |y, out| row(b, y, out),
        conv,
    )
}

/// The SSIM map's value from the blurred moments `[mu_x, mu_y, E[x^2], E[y^2], E[xy]]`.
#[inline(always)]
fn ssim_at([ux, uy, sxx, syy, sxy]: [f64; 5]) -> f64 {
    let c1 = (K1 * DATA_RANGE).powi(2);
    let c2 = (K2 * DATA_RANGE).powi(2);
    let (vx, vy, vxy) = (sxx - ux * ux, syy - uy * uy, sxy - ux * uy);
    ((2.0 * ux * uy + c1) * (2.0 * vxy + c2)) / ((ux * ux + uy * uy + c1) * (vx + vy + c2))
}

/// Output rows per strip of [`ssim_rows`].
const STRIP_ROWS: usize = 32;

/// The SSIM of two `h x w x 3` images given row by row (`row_a(y, out)` fills row `y`).
///
/// The five local moments are blurred strip by strip (`STRIP_ROWS` output rows, from the
/// strip's rows and `r` reflected rows on each side), so only a few strips' moments are in
/// memory instead of five whole maps: the blur along the rows is the same weighted sum in the
/// same order as [`blur_axis`] over the whole image (the other axes stay inside a row), and
/// the map is averaged in the same order, so the result is bit-identical to blurring the
/// whole arrays (tested).
fn ssim_rows<A, B>(h: usize, wd: usize, row_a: A, row_b: B, conv: Conventions) -> f64
where
    A: Fn(usize, &mut [f64]) + Sync,
    B: Fn(usize, &mut [f64]) + Sync,
{
    let (truncate, in_row): (f64, &[usize]) = match conv {
        Conventions::Evsnow => (4.0, &[1, 2]),
        Conventions::Common => (3.5, &[1]),
    };
    let w = gaussian_weights(SIGMA, truncate);
    let r = w.len() / 2;
    let pad = match conv {
        Conventions::Evsnow => 0,
        Conventions::Common => r,
    };
    let (y_end, x_end) = (h.saturating_sub(pad), wd.saturating_sub(pad));
    if pad >= y_end || pad >= x_end {
        return f64::NAN;
    }
    let line = wd * 3;
    let strips: Vec<usize> = (pad..y_end).step_by(STRIP_ROWS).collect();
    let maps: Vec<Vec<f64>> = strips
        .par_iter()
        .map(|&y0| {
            let rows = STRIP_ROWS.min(y_end - y0);
            let ext = rows + 2 * r;
            let (mut ea, mut eb) = (vec![0.0; ext * line], vec![0.0; ext * line]);
            for j in 0..ext {
                let y = reflect(y0 as isize + j as isize - r as isize, h);
                row_a(y, &mut ea[j * line..(j + 1) * line]);
                row_b(y, &mut eb[j * line..(j + 1) * line]);
            }
            let blur = |src: &[f64]| {
                let mut cur = vec![-0.0; rows * line];
                across_rows(&mut cur, src, &w, line);
                for &ax in in_row {
                    cur = blur_axis(&cur, [rows, wd, 3], ax, &w);
                }
                cur
            };
            let ux = blur(&ea);
            let uy = blur(&eb);
            let product = |f: fn(f64, f64) -> f64| -> Vec<f64> {
                blur(
                    &ea.iter()
                        .zip(&eb)
                        .map(|(&u, &v)| f(u, v))
                        .collect::<Vec<_>>(),
                )
            };
            let sxx = product(|u, _| u * u);
            let syy = product(|_, v| v * v);
            let sxy = product(|u, v| u * v);
            let mut s = Vec::with_capacity(rows * (x_end - pad) * 3);
            for k in 0..rows {
                let span = k * line + pad * 3..k * line + x_end * 3;
                ssim_span(&[&ux, &uy, &sxx, &syy, &sxy], span, &mut s);
            }
            s
        })
        .collect();
    // summed in the map's row-major order, whatever the strips
    let (mut sum, mut count) = (0.0, 0usize);
    for v in maps.iter().flatten() {
        sum += v;
        count += 1;
    }
    sum / count as f64
}

/// Longest last axis blurred through planes by [`small_last_axis`] (the colour axis, 3).
const SMALL_AXIS: usize = 8;

/// The blur along a short last axis (`n` values per line, e.g. the 3 colours of a pixel):
/// each line's values are copied into `n` planes, each output value is then the same sum
/// `-0.0 + w[0] s[m_0] + w[1] s[m_1] + ...` in the same order as the per-line loop, computed
/// for all lines at once (plane by plane, so it vectorises), and written back interleaved.
#[inline(always)]
fn small_last_axis(src: &[f64], n: usize, w: &[f64], map: &[usize], out: &mut [f64]) {
    let lines = src.len() / n;
    let mut planes = vec![0.0; n * lines];
    for (j, line) in src.chunks_exact(n).enumerate() {
        for (c, &v) in line.iter().enumerate() {
            planes[c * lines + j] = v;
        }
    }
    let mut acc = vec![-0.0; lines];
    for k in 0..n {
        acc.fill(-0.0);
        for (wt, &m) in w.iter().zip(&map[k..k + w.len()]) {
            let plane = &planes[m * lines..(m + 1) * lines];
            for (a, &b) in acc.iter_mut().zip(plane) {
                *a += wt * b;
            }
        }
        for (line, &a) in out.chunks_exact_mut(n).zip(&acc) {
            line[k] = a;
        }
    }
}

/// The blur across rows of a strip: `cur[i] += w[t] src[t * line + i]` for every tap, in
/// tap order (`-0.0 + w[0] a[0] + w[1] a[1] + ...`, as [`blur_axis`] sums); AVX2-wide where
/// the CPU has it, as [`blur_axis`].
#[multiversion(targets("x86_64+avx2"))]
fn across_rows(cur: &mut [f64], src: &[f64], w: &[f64], line: usize) {
    let n = cur.len();
    for (t, &wt) in w.iter().enumerate() {
        for (a, &b) in cur.iter_mut().zip(&src[t * line..t * line + n]) {
            *a += wt * b;
        }
    }
}

/// Append the SSIM map's values at `span` of the five moment maps to `out`; AVX2-wide where
/// the CPU has it, as [`blur_axis`].
#[multiversion(targets("x86_64+avx2"))]
fn ssim_span(m: &[&Vec<f64>; 5], span: std::ops::Range<usize>, out: &mut Vec<f64>) {
    let [ux, uy, sxx, syy, sxy] = m.map(|v| &v[span.clone()]);
    out.extend((0..span.len()).map(|i| ssim_at([ux[i], uy[i], sxx[i], syy[i], sxy[i]])));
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
///
/// The array is seen as `outer x n x inner` (`n = dims[axis]`, `inner` the contiguous
/// product of the later axes). Every output value is the weighted sum `-0.0 + w[0] a[0] +
/// w[1] a[1] + ...` over its reflected line, in weight order, as a per-element correlation
/// computes it (bit-identical to it); along the rows and columns the sums run over whole
/// contiguous `inner`-long lines at a time (vectorised) instead of gathering a strided line
/// per element, and only the `r` lines at each end need the reflection. Also compiled for
/// AVX2 and chosen at run time (`multiversion`): the same operations in the same order on
/// each value, 4 lanes wide instead of 2 (no fused multiply-add), so the same bits (tested).
#[multiversion(targets("x86_64+avx2"))]
pub fn blur_axis(src: &[f64], dims: [usize; 3], axis: usize, w: &[f64]) -> Vec<f64> {
    let n = dims[axis];
    let inner: usize = dims[axis + 1..].iter().product();
    let r = w.len() / 2;
    let mut out = vec![-0.0; src.len()];
    if n == 0 || inner == 0 {
        return out;
    }
    let map: Vec<usize> = (-(r as isize)..(n + r) as isize)
        .map(|i| reflect(i, n))
        .collect();
    if inner == 1 && n <= SMALL_AXIS {
        small_last_axis(src, n, w, &map, &mut out);
        return out;
    }
    if inner == 1 {
        for (s, d) in src.chunks_exact(n).zip(out.chunks_exact_mut(n)) {
            for (k, o) in d.iter_mut().enumerate() {
                let mut acc = -0.0;
                for (wt, &m) in w.iter().zip(&map[k..k + w.len()]) {
                    acc += wt * s[m];
                }
                *o = acc;
            }
        }
        return out;
    }
    let block = n * inner;
    // Lines whose window stays inside the axis: no reflection.
    let interior = r.min(n)..n.saturating_sub(r).max(r.min(n));
    for (s, d) in src.chunks_exact(block).zip(out.chunks_exact_mut(block)) {
        for k in (0..n).filter(|k| !interior.contains(k)) {
            let dst = &mut d[k * inner..(k + 1) * inner];
            for (t, &wt) in w.iter().enumerate() {
                let m = map[k + t];
                for (a, &b) in dst.iter_mut().zip(&s[m * inner..(m + 1) * inner]) {
                    *a += wt * b;
                }
            }
        }
        if !interior.is_empty() {
            let (start, len) = (interior.start * inner, interior.len() * inner);
            let dst = &mut d[start..start + len];
            for (t, &wt) in w.iter().enumerate() {
                let from = (interior.start + t - r) * inner;
                for (a, &b) in dst.iter_mut().zip(&s[from..from + len]) {
                    *a += wt * b;
                }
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

    /// The per-element correlation `blur_axis` replaced: a strided line gathered per
    /// element, summed in weight order.
    fn blur_axis_per_element(src: &[f64], dims: [usize; 3], axis: usize, w: &[f64]) -> Vec<f64> {
        let strides = [dims[1] * dims[2], dims[2], 1];
        let (n, stride, r) = (dims[axis], strides[axis], (w.len() / 2) as isize);
        let others: Vec<usize> = (0..3).filter(|&a| a != axis).collect();
        let mut out = vec![0.0; src.len()];
        for i in 0..dims[others[0]] {
            for j in 0..dims[others[1]] {
                let base = i * strides[others[0]] + j * strides[others[1]];
                for k in 0..n {
                    out[base + k * stride] = w
                        .iter()
                        .enumerate()
                        .map(|(t, wt)| {
                            wt * src[base + reflect(k as isize + t as isize - r, n) * stride]
                        })
                        .sum();
                }
            }
        }
        out
    }

    #[test]
    fn blur_axis_is_bit_identical_to_the_per_element_correlation() {
        let mut x = 12345u64;
        for dims in [
            [7, 5, 3],
            [1, 9, 3],
            [20, 1, 3],
            [3, 4, 1],
            [2, 2, 2],
            [13, 12, 3],
            [30, 14, 3],
            [3, 2, 11],
            [4, 3, 8],
        ] {
            let src: Vec<f64> = (0..dims.iter().product::<usize>())
                .map(|_| {
                    x = x
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    (x >> 11) as f64 / (1u64 << 53) as f64 * 65025.0
                })
                .collect();
            for truncate in [4.0, 3.5] {
                let w = gaussian_weights(SIGMA, truncate);
                for axis in 0..3 {
                    let (a, b) = (
                        blur_axis(&src, dims, axis, &w),
                        blur_axis_per_element(&src, dims, axis, &w),
                    );
                    let bits = |v: &[f64]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
                    assert_eq!(bits(&a), bits(&b), "dims {dims:?} axis {axis}");
                }
            }
        }
    }

    /// The whole-array SSIM the strips replaced: five full maps, each blurred along every
    /// axis by `blur_axis`, the map averaged in row-major order.
    fn ssim_whole(a: &ImageF64, b: &ImageF64, conv: Conventions) -> f64 {
        let dims = [a.height, a.width, 3];
        let (truncate, axes): (f64, &[usize]) = match conv {
            Conventions::Evsnow => (4.0, &[0, 1, 2]),
            Conventions::Common => (3.5, &[0, 1]),
        };
        let w = gaussian_weights(SIGMA, truncate);
        let xx: Vec<f64> = a.data.iter().map(|v| v * v).collect();
        let yy: Vec<f64> = b.data.iter().map(|v| v * v).collect();
        let xy: Vec<f64> = a.data.iter().zip(&b.data).map(|(u, v)| u * v).collect();
        let m: Vec<Vec<f64>> = [&a.data, &b.data, &xx, &yy, &xy]
            .iter()
            .map(|src| {
                let mut cur = src.to_vec();
                for &ax in axes {
                    cur = blur_axis(&cur, dims, ax, &w);
                }
                cur
            })
            .collect();
        let pad = match conv {
            Conventions::Evsnow => 0,
            Conventions::Common => (w.len() - 1) / 2,
        };
        let (h, wd) = (dims[0], dims[1]);
        let (mut sum, mut count) = (0.0, 0usize);
        for y in pad..h.saturating_sub(pad) {
            for x in pad..wd.saturating_sub(pad) {
                for c in 0..3 {
                    let i = (y * wd + x) * 3 + c;
                    sum += ssim_at([m[0][i], m[1][i], m[2][i], m[3][i], m[4][i]]);
                    count += 1;
                }
            }
        }
        if count == 0 {
            return f64::NAN;
        }
        sum / count as f64
    }

    #[test]
    fn strips_are_bit_identical_to_whole_maps() {
        let mut x = 99u64;
        let mut img = |w: usize, h: usize| ImageF64 {
            width: w,
            height: h,
            data: (0..w * h * 3)
                .map(|_| {
                    x = x
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    ((x >> 33) % 256) as f64
                })
                .collect(),
        };
        // strips not dividing the height, one strip, fewer rows than the radius, tall
        for (w, h) in [
            (17, 70),
            (9, 32),
            (5, 3),
            (12, 1),
            (31, 97),
            (2, 64),
            (40, 11),
        ] {
            let (a, b) = (img(w, h), img(w, h));
            for c in [Conventions::Evsnow, Conventions::Common] {
                let (s, t) = (ssim_f64(&a, &b, c), ssim_whole(&a, &b, c));
                assert_eq!(s.to_bits(), t.to_bits(), "{w}x{h} {c}: {s} vs {t}");
                assert_eq!(ssim_f64(&a, &a, c).is_nan(), ssim_whole(&a, &a, c).is_nan());
            }
        }
        // and through the u8 entry point, cropped as EVSnow crops
        let p = image::RgbImage::from_fn(33, 120, |x, y| {
            image::Rgb([(x * 7 + y) as u8, (x * y) as u8, (y * 3) as u8])
        });
        let g = image::RgbImage::from_fn(33, 120, |x, y| image::Rgb([(x * 5) as u8, y as u8, 9]));
        for c in [Conventions::Evsnow, Conventions::Common] {
            let rows = eval_rows(&p, &g, c).unwrap();
            let (a, b) = (
                ImageF64::from_rgb_rows(&p, rows),
                ImageF64::from_rgb_rows(&g, rows),
            );
            assert_eq!(
                ssim(&p, &g, c).unwrap().to_bits(),
                ssim_whole(&a, &b, c).to_bits()
            );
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
