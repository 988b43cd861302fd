//! The infinite-depth homography between camRect0 (event view) and camRect1 (frame view)
//! and bilinear warps / event mapping through it (uzh-rpg/DSEC issue #25).

use super::{CalibError, CamToCam};
use crate::events::Events;
use crate::io::images::{Rgb, RgbSamples};
use nalgebra::{Matrix3, Vector3};

/// `P = K_r1 (R_rect1 R_10 R_rect0^T) K_r0^-1`: maps a camRect0 pixel (event view) to the
/// camRect1 pixel (frame view) that sees the same direction. Translation is ignored (the
/// scene at infinity).
pub fn event_view_homography(cam: &CamToCam) -> Result<Matrix3<f64>, CalibError> {
    let k0_inv = invert(cam, cam.cam_rect0.k(), "intrinsics.camRect0.camera_matrix")?;
    let r = cam.r_rect1 * cam.r_10() * cam.r_rect0.transpose();
    let h = cam.cam_rect1.k() * r * k0_inv;
    invert(cam, h, "homography camRect0 -> camRect1")?;
    Ok(h)
}

/// The inverse mapping: a camRect1 (frame view) pixel to the camRect0 (event view) pixel.
pub fn frame_view_homography(cam: &CamToCam) -> Result<Matrix3<f64>, CalibError> {
    let h = event_view_homography(cam)?;
    invert(cam, h, "homography camRect0 -> camRect1")
}

fn invert(cam: &CamToCam, m: Matrix3<f64>, key: &str) -> Result<Matrix3<f64>, CalibError> {
    let det = m.determinant();
    let singular = || CalibError::Singular {
        path: cam.path.clone(),
        key: key.to_string(),
        det,
    };
    if det.abs() < 1e-12 || !det.is_finite() {
        return Err(singular());
    }
    m.try_inverse().ok_or_else(singular)
}

/// Apply a homography to a point (pixel centres at integer coordinates). `None` when the
/// point maps to or behind the line at infinity (`w <= 0`).
#[inline]
pub fn map_point(h: &Matrix3<f64>, x: f64, y: f64) -> Option<(f64, f64)> {
    let p = h * Vector3::new(x, y, 1.0);
    (p.z > 0.0).then(|| (p.x / p.z, p.y / p.z))
}

/// An image a bilinear warp samples: its size and the RGB values in [0, 1] of a pixel.
pub trait WarpSource {
    /// `(width, height)`.
    fn size(&self) -> (usize, usize);
    /// RGB of pixel `i` (row-major).
    fn rgb_at(&self, i: usize) -> [f64; 3];
}

impl WarpSource for Rgb {
    fn size(&self) -> (usize, usize) {
        self.dims()
    }
    #[inline(always)]
    fn rgb_at(&self, i: usize) -> [f64; 3] {
        [self.planes[0][i], self.planes[1][i], self.planes[2][i]]
    }
}

/// A PNG's stored samples, normalised on the fly: the warp of a frame read with
/// [`crate::io::images::read_rgb_samples`] equals the warp of its [`Rgb`] bit for bit.
impl WarpSource for RgbSamples {
    fn size(&self) -> (usize, usize) {
        self.dims()
    }
    #[inline(always)]
    fn rgb_at(&self, i: usize) -> [f64; 3] {
        RgbSamples::rgb_at(self, i)
    }
}

/// Backward bilinear warp: output pixel `(u, v)` samples `src` at `h (u, v, 1)`.
/// Neighbours outside the source are clamped to its edge; a pixel whose sample point lies
/// more than one pixel outside the source, or with `w <= 0`, is 0. Returns the image and the
/// number of such pixels.
pub fn warp_bilinear<S: WarpSource + ?Sized>(
    src: &S,
    h: &Matrix3<f64>,
    (w, ht): (usize, usize),
) -> (Rgb, usize) {
    let mut out = Rgb::filled(w, ht, [0.0; 3]);
    let (src_w, src_h) = src.size();
    let (sw, sh) = (src_w as isize, src_h as isize);
    let mut outside = 0;
    if sw == 0 || sh == 0 {
        return (out, w * ht);
    }
    let col0 = h.column(0).into_owned();
    for v in 0..ht {
        // h (u, v, 1) = h (0, v, 1) + u h[:, 0], exactly as map_point up to rounding.
        let row0 = h * Vector3::new(0.0, v as f64, 1.0);
        for u in 0..w {
            let o = v * w + u;
            let p = row0 + col0 * u as f64;
            if p.z <= 0.0 {
                outside += 1;
                continue;
            }
            let (x, y) = (p.x / p.z, p.y / p.z);
            if !(x > -1.0 && y > -1.0 && x < sw as f64 && y < sh as f64) {
                outside += 1;
                continue;
            }
            // floor without the libm call (baseline x86-64 has no rounding instruction):
            // exact for these magnitudes (|x| < 2^53), the same values as `x.floor()`.
            let (x0, y0) = (floor_i(x), floor_i(y));
            let (fx, fy) = (x - x0 as f64, y - y0 as f64);
            let cx = |x: isize| x.clamp(0, sw - 1) as usize;
            let cy = |y: isize| y.clamp(0, sh - 1) as usize;
            let (xa, xb, ya, yb) = (cx(x0), cx(x0 + 1), cy(y0), cy(y0 + 1));
            let q = [
                src.rgb_at(ya * src_w + xa),
                src.rgb_at(ya * src_w + xb),
                src.rgb_at(yb * src_w + xa),
                src.rgb_at(yb * src_w + xb),
            ];
            let wt = [
                (1.0 - fx) * (1.0 - fy),
                fx * (1.0 - fy),
                (1.0 - fx) * fy,
                fx * fy,
            ];
            for (c, plane) in out.planes.iter_mut().enumerate() {
                plane[o] = wt[0] * q[0][c] + wt[1] * q[1][c] + wt[2] * q[2][c] + wt[3] * q[3][c];
            }
        }
    }
    (out, outside)
}

/// `x.floor() as isize` for finite `x` of a pixel coordinate's magnitude.
#[inline(always)]
fn floor_i(x: f64) -> isize {
    let i = x as isize;
    i - ((i as f64) > x) as isize
}

/// Warp a rectified frame (camRect1, e.g. 1440 x 1080) into the event view (camRect0,
/// `size`, e.g. 640 x 480), bilinear.
pub fn warp_to_event_view<S: WarpSource + ?Sized>(
    frame: &S,
    h_event_view: &Matrix3<f64>,
    size: (usize, usize),
) -> Rgb {
    warp_bilinear(frame, h_event_view, size).0
}

/// The inverse: an event-view image (camRect0) into the frame view (camRect1, `size`).
/// `h_event_view` is [`event_view_homography`]; its inverse is taken here.
pub fn warp_to_frame_view(
    img: &Rgb,
    h_event_view: &Matrix3<f64>,
    size: (usize, usize),
) -> Option<Rgb> {
    let inv = h_event_view.try_inverse()?;
    Some(warp_bilinear(img, &inv, size).0)
}

/// Map events from the event view (camRect0) into the frame view (camRect1) with
/// `h_frame_to_event^-1`, i.e. `event_view_homography`, rounding to `floor(v + 0.5)` and
/// dropping events outside `size`. Returns the mapped events and the number dropped.
pub fn events_to_frame_view(
    events: &Events,
    h_event_view: &Matrix3<f64>,
    size: (u16, u16),
) -> (Events, usize) {
    let mut out = Events::with_capacity(events.len());
    let mut dropped = 0;
    for i in 0..events.len() {
        let mapped = map_point(h_event_view, events.x[i] as f64, events.y[i] as f64)
            .map(|(u, v)| ((u + 0.5).floor(), (v + 0.5).floor()))
            .filter(|&(u, v)| u >= 0.0 && v >= 0.0 && u < size.0 as f64 && v < size.1 as f64);
        match mapped {
            Some((u, v)) => out.push(u as u16, v as u16, events.t[i], events.p[i]),
            None => dropped += 1,
        }
    }
    (out, dropped)
}

#[cfg(test)]
mod tests {
    use super::floor_i;

    #[test]
    fn floor_i_is_the_floor() {
        let mut xs = vec![
            -0.99999,
            -0.5,
            -1e-300,
            -0.0,
            0.0,
            1e-300,
            0.5,
            1.0,
            1_439.999_999,
        ];
        for k in -3..1500 {
            let v = k as f64;
            xs.extend([
                v,
                f64::from_bits(v.to_bits() + 1),
                v - 1e-9,
                v + 1e-9,
                v + 0.5,
            ]);
        }
        for x in xs {
            assert_eq!(floor_i(x), x.floor() as isize, "{x:e}");
        }
    }
}
