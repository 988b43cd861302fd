//! Shared by the image-side tests: expectations written from spec/compositing.md alone,
//! never from `snowkey::render`.
#![allow(dead_code)]

/// Index `i` mirrored about the edges of `[0, n)` until it falls inside, edge sample
/// repeated (`d c b a | a b c d | d c b a`, scipy's `mode="reflect"`).
pub fn mirror(mut i: i64, n: usize) -> usize {
    let n = n as i64;
    while i < 0 || i >= n {
        i = if i < 0 { -1 - i } else { 2 * n - 1 - i };
    }
    i as usize
}

/// The spec's blur `G`: a direct 2-D Gaussian sum with weights
/// `exp(-(dx^2 + dy^2) / (2 sigma^2))` over the square of radius `ceil(4 sigma)`,
/// normalised by their sum, borders reflected. `sigma <= 0` is the identity.
pub fn direct_gaussian(data: &[f64], w: usize, h: usize, sigma: f64) -> Vec<f64> {
    if sigma <= 0.0 {
        return data.to_vec();
    }
    let r = (4.0 * sigma).ceil() as i64;
    let mut out = vec![0.0; w * h];
    for y in 0..h {
        for x in 0..w {
            let (mut acc, mut norm) = (0.0, 0.0);
            for dy in -r..=r {
                for dx in -r..=r {
                    let g = (-((dx * dx + dy * dy) as f64) / (2.0 * sigma * sigma)).exp();
                    acc += g * data[mirror(y as i64 + dy, h) * w + mirror(x as i64 + dx, w)];
                    norm += g;
                }
            }
            out[y * w + x] = acc / norm;
        }
    }
    out
}

/// `L = 0.299 R + 0.587 G + 0.114 B` (spec §1).
pub fn luminance(r: f64, g: f64, b: f64) -> f64 {
    0.299 * r + 0.587 * g + 0.114 * b
}

/// A value in [0, 1] as a 16-bit PNG sample, `floor(v * 65535 + 0.5)`.
pub fn u16_of(v: f64) -> u16 {
    (v.clamp(0.0, 1.0) * 65535.0 + 0.5).floor() as u16
}

/// Largest absolute difference of two 16-bit planes of the same length.
pub fn max_diff(a: &[u16], b: &[u16]) -> u16 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| x.abs_diff(*y))
        .max()
        .unwrap_or(0)
}
