//! Placement homographies (spec/compositing.md §3.4): `H_i = S_i · B`, from source pixel
//! coordinates (pixel centres at integers) to target pixel coordinates.

use crate::events::SensorSize;
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// A similarity about the target centre: rotate by `rotation_rad`, scale by `scale`, then
/// translate by `(tx, ty)` pixels. The default is the identity.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Similarity {
    pub rotation_rad: f64,
    pub scale: f64,
    pub tx: f64,
    pub ty: f64,
}

impl Default for Similarity {
    fn default() -> Self {
        Self {
            rotation_rad: 0.0,
            scale: 1.0,
            tx: 0.0,
            ty: 0.0,
        }
    }
}

fn centre(s: SensorSize) -> (f64, f64) {
    ((s.width as f64 - 1.0) / 2.0, (s.height as f64 - 1.0) / 2.0)
}

/// `B`: uniform scale `k = max(W_t / W_s, H_t / H_s)` about the two centres (fill the
/// target, crop the rest): `u = k (x - (W_s - 1)/2) + (W_t - 1)/2`, likewise `v`.
pub fn base_placement(src: SensorSize, target: SensorSize) -> Matrix3<f64> {
    let k = (target.width as f64 / src.width as f64).max(target.height as f64 / src.height as f64);
    let (cxs, cys) = centre(src);
    let (cxt, cyt) = centre(target);
    Matrix3::new(k, 0.0, cxt - k * cxs, 0.0, k, cyt - k * cys, 0.0, 0.0, 1.0)
}

/// `S`: the similarity about the target centre `c`: `p' = c + t + s R (p - c)`.
pub fn jitter_matrix(j: &Similarity, target: SensorSize) -> Matrix3<f64> {
    let (cx, cy) = centre(target);
    let (sn, cs) = j.rotation_rad.sin_cos();
    let (a, b) = (j.scale * cs, j.scale * sn);
    // [a -b; b a] (p - c) + c + t
    Matrix3::new(
        a,
        -b,
        cx + j.tx - a * cx + b * cy,
        b,
        a,
        cy + j.ty - b * cx - a * cy,
        0.0,
        0.0,
        1.0,
    )
}

/// `H = S · B`.
pub fn placement(src: SensorSize, target: SensorSize, j: &Similarity) -> Matrix3<f64> {
    jitter_matrix(j, target) * base_placement(src, target)
}

/// Map a source pixel through `h`: `(floor(u + 0.5), floor(v + 0.5))` with `u, v` after
/// dividing by `w`; `None` when `w <= 0` or the pixel falls outside the target.
#[inline]
pub fn place(h: &Matrix3<f64>, x: f64, y: f64, target: SensorSize) -> Option<(u16, u16)> {
    let q = h * Vector3::new(x, y, 1.0);
    if q.z <= 0.0 || !q.z.is_finite() {
        return None;
    }
    let u = q.x / q.z + 0.5;
    let v = q.y / q.z + 0.5;
    // `floor(u) >= 0` iff `u >= 0` (false for NaN), and then truncation is the floor: no
    // libm `floor` call per event (baseline x86-64 has no `roundsd`). `as` saturates, so a
    // huge value stays outside the target.
    if !(u >= 0.0 && v >= 0.0) {
        return None;
    }
    let (u, v) = (u as u64, v as u64);
    if u < target.width as u64 && v < target.height as u64 {
        Some((u as u16, v as u16))
    } else {
        None
    }
}

/// Whether `h`'s last row is exactly `(0, 0, 1)`: then `w = 1` for every point.
pub fn is_affine(h: &Matrix3<f64>) -> bool {
    h[(2, 0)] == 0.0 && h[(2, 1)] == 0.0 && h[(2, 2)] == 1.0
}

/// [`place`] for an `h` with [`is_affine`]: the same product, without dividing by `w`
/// (exactly 1: `0 x + 0 y + 1` for finite `x`, `y`), so the same pixel.
#[inline]
pub fn place_affine(h: &Matrix3<f64>, x: f64, y: f64, target: SensorSize) -> Option<(u16, u16)> {
    let q = h * Vector3::new(x, y, 1.0);
    let u = q.x + 0.5;
    let v = q.y + 0.5;
    if !(u >= 0.0 && v >= 0.0) {
        return None;
    }
    let (u, v) = (u as u64, v as u64);
    if u < target.width as u64 && v < target.height as u64 {
        Some((u as u16, v as u16))
    } else {
        None
    }
}

/// Map a point through `h` without rounding (`None` when `w <= 0`).
pub fn project(h: &Matrix3<f64>, x: f64, y: f64) -> Option<(f64, f64)> {
    let q = h * Vector3::new(x, y, 1.0);
    (q.z > 0.0).then(|| (q.x / q.z, q.y / q.z))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn affine_placement_gives_the_pixels_of_the_projective_one() {
        let (src, target) = (SensorSize::new(1280, 720), SensorSize::new(640, 480));
        let mut s = 0x2545_F491_4F6C_DD1Du64;
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut inside = 0;
        for _ in 0..50 {
            let j = Similarity {
                rotation_rad: (next() - 0.5) * 0.6,
                scale: 0.7 + 0.7 * next(),
                tx: (next() - 0.5) * 80.0,
                ty: (next() - 0.5) * 80.0,
            };
            let h = placement(src, target, &j);
            assert!(is_affine(&h), "{h}");
            for _ in 0..2000 {
                let (x, y) = ((next() * 1280.0).floor(), (next() * 720.0).floor());
                let a = place_affine(&h, x, y, target);
                assert_eq!(a, place(&h, x, y, target), "{x} {y} {h}");
                inside += a.is_some() as usize;
            }
        }
        assert!(inside > 10_000 && inside < 100_000, "{inside}");
        let mut p = placement(src, target, &Similarity::default());
        p[(2, 0)] = 1e-4;
        assert!(!is_affine(&p));
    }
}
