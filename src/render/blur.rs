//! Separable Gaussian blur with reflected borders (scipy's `mode="reflect"`: the edge
//! sample is repeated, `d c b a | a b c d | d c b a`), kernel radius `ceil(4 sigma)`.

use super::Grey;
use multiversion::multiversion;

/// Normalised Gaussian taps `w[-r..=r]`, `r = ceil(4 sigma)`; `[1]` for `sigma <= 0`.
pub fn gaussian_kernel(sigma: f64) -> Vec<f64> {
    if sigma.is_nan() || sigma <= 0.0 {
        return vec![1.0];
    }
    let r = (4.0 * sigma).ceil() as i64;
    let mut k: Vec<f64> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let s: f64 = k.iter().sum();
    k.iter_mut().for_each(|v| *v /= s);
    k
}

/// Index `i` (any integer) reflected into `[0, n)`, half-sample symmetric.
#[inline]
fn reflect(i: i64, n: usize) -> usize {
    let n = n as i64;
    let m = i.rem_euclid(2 * n);
    (if m < n { m } else { 2 * n - 1 - m }) as usize
}

/// 1-D symmetric convolution of `pad` (length `out.len() + 2r`) into `out`, one tap at a
/// time over the whole row (vectorises). Also compiled for AVX2 and chosen at run time
/// (`multiversion`): the same operations in the same order on each value, 4 lanes wide
/// instead of 2 (no fused multiply-add), so the result is bit-identical (tested).
#[multiversion(targets("x86_64+avx2"))]
fn convolve_row(pad: &[f64], half: &[f64], out: &mut [f64]) {
    let r = half.len() - 1;
    let n = out.len();
    for (o, &p) in out.iter_mut().zip(&pad[r..r + n]) {
        *o = half[0] * p;
    }
    for (j, &w) in half.iter().enumerate().skip(1) {
        let (a, b) = (&pad[r - j..r - j + n], &pad[r + j..r + j + n]);
        for ((o, &p), &q) in out.iter_mut().zip(a).zip(b) {
            *o += w * (p + q);
        }
    }
}

/// Row `y` of the vertical pass: `o = sum_j w_j (tmp[y - j] + tmp[y + j])`, rows reflected
/// (`w`-long rows of an `h`-row plane); AVX2-wide where the CPU has it, as [`convolve_row`].
#[multiversion(targets("x86_64+avx2"))]
fn vertical_row(tmp: &[f64], size: (usize, usize), y: usize, half: &[f64], o: &mut [f64]) {
    let (w, h) = size;
    for (v, &t) in o.iter_mut().zip(&tmp[y * w..(y + 1) * w]) {
        *v = half[0] * t;
    }
    for (j, &wj) in half.iter().enumerate().skip(1) {
        let a = reflect(y as i64 - j as i64, h);
        let b = reflect(y as i64 + j as i64, h);
        let (ra, rb) = (&tmp[a * w..(a + 1) * w], &tmp[b * w..(b + 1) * w]);
        for ((v, &p), &q) in o.iter_mut().zip(ra).zip(rb) {
            *v += wj * (p + q);
        }
    }
}

/// Gaussian blur of a grey plane (f64 throughout).
pub fn gaussian_blur(img: &Grey, sigma: f64) -> Grey {
    let k = gaussian_kernel(sigma);
    let r = k.len() / 2;
    let half = &k[r..];
    let (w, h) = (img.width, img.height);
    if w == 0 || h == 0 || r == 0 {
        return img.clone();
    }
    // Horizontal pass.
    let mut tmp = vec![0.0; w * h];
    let mut pad = vec![0.0; w + 2 * r];
    for y in 0..h {
        let row = &img.data[y * w..(y + 1) * w];
        for (i, p) in pad.iter_mut().enumerate() {
            *p = row[reflect(i as i64 - r as i64, w)];
        }
        convolve_row(&pad, half, &mut tmp[y * w..(y + 1) * w]);
    }
    // Vertical pass, row by row (cache friendly): out[y] = sum_j w_j (tmp[y-j] + tmp[y+j]).
    let mut out = vec![0.0; w * h];
    for y in 0..h {
        vertical_row(&tmp, (w, h), y, half, &mut out[y * w..(y + 1) * w]);
    }
    Grey {
        width: w,
        height: h,
        data: out,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Direct 2-D Gaussian sum written from the definition alone (not from
    /// `gaussian_kernel` or `reflect`): weights `exp(-(dx^2 + dy^2) / (2 sigma^2))` over the
    /// square of radius `ceil(4 sigma)`, normalised by their sum, indices mirrored about the
    /// edges (`d c b a | a b c d | d c b a`) until they fall inside.
    fn naive(img: &Grey, sigma: f64) -> Vec<f64> {
        let r = (4.0 * sigma).ceil() as i64;
        let mirror = |mut i: i64, n: i64| {
            while i < 0 || i >= n {
                i = if i < 0 { -1 - i } else { 2 * n - 1 - i };
            }
            i as usize
        };
        let (w, h) = (img.width, img.height);
        let mut out = vec![0.0; w * h];
        for y in 0..h {
            for x in 0..w {
                let (mut acc, mut norm) = (0.0, 0.0);
                for dy in -r..=r {
                    for dx in -r..=r {
                        let g = (-((dx * dx + dy * dy) as f64) / (2.0 * sigma * sigma)).exp();
                        let yy = mirror(y as i64 + dy, h as i64);
                        let xx = mirror(x as i64 + dx, w as i64);
                        acc += g * img.data[yy * w + xx];
                        norm += g;
                    }
                }
                out[y * w + x] = acc / norm;
            }
        }
        out
    }

    #[test]
    fn separable_equals_direct_and_preserves_constants() {
        let data: Vec<f64> = (0..7 * 5).map(|i| ((i * 37) % 11) as f64 / 10.0).collect();
        let img = Grey {
            width: 7,
            height: 5,
            data,
        };
        // Radius 8 is larger than the image: reflection wraps more than once. Sigma 1.3
        // has radius ceil(5.2) = 6, not round(5.2) = 5.
        for sigma in [2.0, 1.3, 0.4] {
            let fast = gaussian_blur(&img, sigma);
            let slow = naive(&img, sigma);
            for (a, b) in fast.data.iter().zip(&slow) {
                assert!((a - b).abs() < 1e-12, "sigma {sigma}: {a} vs {b}");
            }
        }
        let flat = gaussian_blur(&Grey::filled(9, 4, 0.3), 15.0);
        assert!(flat.data.iter().all(|v| (v - 0.3).abs() < 1e-12));
        assert_eq!(gaussian_kernel(15.0).len(), 121);
    }

    /// The blur as the plain loops compute it (scalar order per value, no target features):
    /// the AVX2 path must give the same bits.
    fn scalar_reference(img: &Grey, sigma: f64) -> Vec<f64> {
        let k = gaussian_kernel(sigma);
        let r = k.len() / 2;
        let half = &k[r..];
        let (w, h) = (img.width, img.height);
        let mut tmp = vec![0.0; w * h];
        for y in 0..h {
            for x in 0..w {
                let mut v = half[0] * img.data[y * w + x];
                for (j, &wj) in half.iter().enumerate().skip(1) {
                    let a = img.data[y * w + reflect(x as i64 - j as i64, w)];
                    let b = img.data[y * w + reflect(x as i64 + j as i64, w)];
                    v += wj * (a + b);
                }
                tmp[y * w + x] = v;
            }
        }
        let mut out = vec![0.0; w * h];
        for y in 0..h {
            for x in 0..w {
                let mut v = half[0] * tmp[y * w + x];
                for (j, &wj) in half.iter().enumerate().skip(1) {
                    let a = tmp[reflect(y as i64 - j as i64, h) * w + x];
                    let b = tmp[reflect(y as i64 + j as i64, h) * w + x];
                    v += wj * (a + b);
                }
                out[y * w + x] = v;
            }
        }
        out
    }

    #[test]
    fn wide_loops_give_the_scalar_bits() {
        // Odd widths (vector tails), an image shorter than the radius, sigma 15 as used.
        for (w, h, sigma) in [(37, 23, 15.0), (640, 9, 15.0), (5, 3, 1.3), (130, 71, 2.5)] {
            let data: Vec<f64> = (0..w * h)
                .map(|i| ((i as u64 * 2_654_435_761) % 1000) as f64 / 997.0)
                .collect();
            let img = Grey {
                width: w,
                height: h,
                data,
            };
            let got = gaussian_blur(&img, sigma);
            let want = scalar_reference(&img, sigma);
            assert!(
                got.data
                    .iter()
                    .zip(&want)
                    .all(|(a, b)| a.to_bits() == b.to_bits()),
                "{w} x {h}, sigma {sigma}"
            );
        }
    }

    #[test]
    fn reflect_is_half_sample_symmetric() {
        let idx: Vec<usize> = (-4..8).map(|i| reflect(i, 4)).collect();
        assert_eq!(idx, vec![3, 2, 1, 0, 0, 1, 2, 3, 3, 2, 1, 0]);
    }
}
