//! Procedural textures: integer hashes, value noise with a level of detail, and exactly
//! box-filtered stripes. Pure functions of position and a key: no state, no RNG, so a
//! pixel's colour never depends on which thread renders it.

/// 32-bit hash of two integer coordinates and a key.
#[inline]
pub fn hash2(ix: i32, iy: i32, key: u32) -> u32 {
    let mut h = (ix as u32).wrapping_mul(0x8da6_b343)
        ^ (iy as u32).wrapping_mul(0xd816_3841)
        ^ key.wrapping_mul(0xcb1a_b31f);
    h ^= h >> 15;
    h = h.wrapping_mul(0x2c1b_3c6d);
    h ^= h >> 12;
    h = h.wrapping_mul(0x297a_2d39);
    h ^ (h >> 15)
}

/// Uniform in [0, 1) from a hash.
#[inline]
pub fn unit(h: u32) -> f32 {
    (h >> 8) as f32 * (1.0 / 16_777_216.0)
}

/// `floor` without a libm call (exact for |x| < 2^31; the baseline x86-64 target has no
/// SSE4.1 rounding instruction, and this is the hottest arithmetic of the renderer).
#[inline]
pub fn ffloor(x: f32) -> f32 {
    let i = x as i32 as f32;
    if i > x {
        i - 1.0
    } else {
        i
    }
}

const TABLE_BITS: u32 = 8;
const TABLE_N: usize = 1 << TABLE_BITS;

/// 256 x 256 lattice of uniform values, built once from the hash (the same on every run).
fn lattice() -> &'static [f32] {
    static T: std::sync::OnceLock<Vec<f32>> = std::sync::OnceLock::new();
    T.get_or_init(|| {
        (0..TABLE_N * TABLE_N)
            .map(|i| {
                unit(hash2(
                    (i % TABLE_N) as i32,
                    (i / TABLE_N) as i32,
                    0x2545_f491,
                ))
            })
            .collect()
    })
}

#[inline]
fn fade(t: f32) -> f32 {
    t * t * (3.0 - 2.0 * t)
}

/// Value noise in [0, 1], one cell per unit. The key shifts the lattice (a 256-periodic
/// table of hashed values), so different keys give unrelated patterns.
#[inline]
pub fn value_noise(x: f32, y: f32, key: u32) -> f32 {
    let xf = ffloor(x);
    let yf = ffloor(y);
    let m = TABLE_N as i32 - 1;
    let ix = (xf as i32).wrapping_add((key & 0xff) as i32) & m;
    let iy = (yf as i32).wrapping_add(((key >> 8) & 0xff) as i32) & m;
    let (ix1, iy1) = ((ix + 1) & m, (iy + 1) & m);
    let (fx, fy) = (fade(x - xf), fade(y - yf));
    let t = lattice();
    let n = TABLE_N;
    let a = t[iy as usize * n + ix as usize];
    let b = t[iy as usize * n + ix1 as usize];
    let c = t[iy1 as usize * n + ix as usize];
    let d = t[iy1 as usize * n + ix1 as usize];
    let ab = a + (b - a) * fx;
    let cd = c + (d - c) * fx;
    ab + (cd - ab) * fy
}

/// Sum of `octaves` noise layers starting at `freq` cells per metre, each octave faded to
/// its mean once its cells get smaller than about two footprints `fw` (metres). Returns a
/// value in about [-0.5, 0.5] with mean 0.
pub fn fbm(x: f32, y: f32, key: u32, freq: f32, octaves: u32, fw: f32) -> f32 {
    let mut sum = 0.0;
    let mut amp = 0.5;
    let mut f = freq;
    for o in 0..octaves {
        let detail = fw * f;
        if detail > 0.75 {
            break;
        }
        let w = if detail > 0.25 {
            1.0 - (detail - 0.25) * 2.0
        } else {
            1.0
        };
        let k = key.wrapping_add(o.wrapping_mul(0x9e37_79b9) >> 7);
        sum += amp * w * (value_noise(x * f, y * f, k) - 0.5);
        amp *= 0.5;
        f *= 2.0;
    }
    sum
}

/// Integral over [0, x] of the periodic indicator of `[lo, hi)` (period `p`, 0 <= lo < hi <= p).
#[inline]
fn pulse_integral(x: f32, p: f32, lo: f32, hi: f32) -> f32 {
    let n = ffloor(x / p);
    let r = x - n * p;
    n * (hi - lo) + (r - lo).clamp(0.0, hi - lo)
}

/// Fraction of `[x - fw/2, x + fw/2]` covered by the periodic stripes `[lo, hi) + k p`:
/// the stripe pattern box-filtered over the pixel footprint `fw` (exact).
#[inline]
pub fn stripes(x: f32, p: f32, lo: f32, hi: f32, fw: f32) -> f32 {
    if fw < 1e-6 {
        let r = x - ffloor(x / p) * p;
        return if r >= lo && r < hi { 1.0 } else { 0.0 };
    }
    let a = pulse_integral(x - fw * 0.5, p, lo, hi);
    let b = pulse_integral(x + fw * 0.5, p, lo, hi);
    ((b - a) / fw).clamp(0.0, 1.0)
}

/// Fraction of `[x - fw/2, x + fw/2]` inside the single interval `[lo, hi)`.
#[inline]
pub fn band(x: f32, lo: f32, hi: f32, fw: f32) -> f32 {
    if fw < 1e-6 {
        return if x >= lo && x < hi { 1.0 } else { 0.0 };
    }
    let a = (x - fw * 0.5).max(lo);
    let b = (x + fw * 0.5).min(hi);
    ((b - a) / fw).clamp(0.0, 1.0)
}

#[inline]
pub fn mix3(a: [f32; 3], b: [f32; 3], t: f32) -> [f32; 3] {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

#[inline]
pub fn scale3(a: [f32; 3], s: f32) -> [f32; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}

#[inline]
pub fn mul3(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] * b[0], a[1] * b[1], a[2] * b[2]]
}

#[inline]
pub fn add3(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stripes_average_to_their_duty_cycle_over_wide_footprints() {
        let v = stripes(0.37, 1.0, 0.2, 0.5, 10.0);
        assert!((v - 0.3).abs() < 0.02, "{v}");
        assert_eq!(stripes(0.3, 1.0, 0.2, 0.5, 0.0), 1.0);
        assert_eq!(stripes(0.6, 1.0, 0.2, 0.5, 0.0), 0.0);
        // a footprint straddling one edge is half covered
        assert!((stripes(0.2, 1.0, 0.2, 0.5, 0.1) - 0.5).abs() < 1e-4);
    }

    #[test]
    fn band_covers_partially_at_edges() {
        assert!((band(1.0, 0.0, 1.0, 0.2) - 0.5).abs() < 1e-6);
        assert_eq!(band(0.5, 0.0, 1.0, 0.2), 1.0);
        assert_eq!(band(3.0, 0.0, 1.0, 0.2), 0.0);
    }

    #[test]
    fn noise_is_deterministic_and_bounded() {
        for i in 0..1000 {
            let x = i as f32 * 0.173 - 50.0;
            let v = value_noise(x, x * 0.7, 99);
            assert!((0.0..=1.0).contains(&v));
            assert_eq!(v, value_noise(x, x * 0.7, 99));
            let f = fbm(x, 2.0 * x, 5, 0.5, 4, 0.01);
            assert!(f.abs() <= 0.5);
        }
    }

    #[test]
    fn fast_floor_matches_floor() {
        for i in -3000..3000 {
            let x = i as f32 * 0.0137;
            assert_eq!(ffloor(x), x.floor(), "{x}");
        }
        assert_eq!(ffloor(-2.0), -2.0);
        assert_eq!(ffloor(3.0), 3.0);
    }

    #[test]
    fn fbm_fades_to_the_mean_for_huge_footprints() {
        assert_eq!(fbm(3.3, 4.4, 1, 1.0, 4, 100.0), 0.0);
    }
}
