//! Views (which ray each pixel casts) and the image loops: event-view luminance on the raw
//! (distorted) sensor grid, RGB frames on the camRect1 grid, true depth on the camRect0
//! grid. Rows are rendered in parallel with rayon; every pixel is a pure function of the
//! scene, the pose and its coordinates, so the output never depends on the thread count.

use super::calib::{Intrinsics, SceneCalibration};
use super::geometry::*;
use super::raycast::{cast, Surf};
use super::shade::{luminance, radiance, to_srgb8, Footprint, Lights, GLOW_LAMPS};
use rayon::prelude::*;

/// How a view's pixels map to rays in camRect0 coordinates.
#[derive(Debug, Clone, PartialEq)]
enum Rays {
    /// One stored ray per pixel (the distorted event sensor).
    Table(Vec<V3>),
    /// A pinhole camera rotated by `to_rect0`.
    Pinhole { k: Intrinsics, to_rect0: Rot3 },
}

/// A camera view of the rig: image size, rays and the camera centre, in camRect0
/// coordinates (x right, y down, z forward, origin at the event camera).
#[derive(Debug, Clone, PartialEq)]
pub struct View {
    pub width: usize,
    pub height: usize,
    rays: Rays,
    centre: V3,
    fp: Footprint,
}

fn rot_f32(m: &nalgebra::Matrix3<f64>) -> Rot3 {
    let mut r = [[0.0f32; 3]; 3];
    for (i, row) in r.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = m[(i, j)] as f32;
        }
    }
    Rot3(r)
}

fn pinhole_fp(k: &Intrinsics, to_rect0: &Rot3) -> Footprint {
    Footprint {
        ex: to_rect0.apply(V3::new(1.0 / k.fx as f32, 0.0, 0.0)),
        ey: to_rect0.apply(V3::new(0.0, 1.0 / k.fy as f32, 0.0)),
    }
}

impl View {
    /// The raw 640 x 480 event sensor: each pixel's ray is its undistorted direction.
    pub fn event_raw(cal: &SceneCalibration) -> View {
        let (w, h) = (cal.cam0.width as usize, cal.cam0.height as usize);
        let mut rays = Vec::with_capacity(w * h);
        for y in 0..h {
            for x in 0..w {
                let r = cal.raw_ray_rect0(x as f64, y as f64);
                rays.push(V3::new(r.x as f32, r.y as f32, r.z as f32));
            }
        }
        let id = rot_f32(&nalgebra::Matrix3::identity());
        View {
            width: w,
            height: h,
            rays: Rays::Table(rays),
            centre: V3::default(),
            fp: pinhole_fp(&cal.rect0, &id),
        }
    }

    /// The rectified camRect0 grid (the target frame of depth maps).
    pub fn event_rect(cal: &SceneCalibration) -> View {
        let id = rot_f32(&nalgebra::Matrix3::identity());
        View {
            width: cal.rect0.width as usize,
            height: cal.rect0.height as usize,
            fp: pinhole_fp(&cal.rect0, &id),
            rays: Rays::Pinhole {
                k: cal.rect0,
                to_rect0: id,
            },
            centre: V3::default(),
        }
    }

    /// The rectified frame camera camRect1 (1440 x 1080), centred at the frame camera.
    pub fn frame_rect1(cal: &SceneCalibration) -> View {
        let to_rect0 = rot_f32(&cal.rect0_from_rect1());
        let c = cal.cam1_centre_rect0();
        View {
            width: cal.rect1.width as usize,
            height: cal.rect1.height as usize,
            fp: pinhole_fp(&cal.rect1, &to_rect0),
            rays: Rays::Pinhole {
                k: cal.rect1,
                to_rect0,
            },
            centre: V3::new(c.x as f32, c.y as f32, c.z as f32),
        }
    }

    /// Ray of pixel `(x, y)` in camRect0 coordinates; for the camRect0 grid its z is 1,
    /// so the hit parameter `t` is the depth `Z`.
    #[inline]
    fn ray(&self, x: usize, y: usize) -> V3 {
        match &self.rays {
            Rays::Table(r) => r[y * self.width + x],
            Rays::Pinhole { k, to_rect0 } => {
                let v = V3::new(
                    ((x as f64 - k.cx) / k.fx) as f32,
                    ((y as f64 - k.cy) / k.fy) as f32,
                    1.0,
                );
                to_rect0.apply(v)
            }
        }
    }
}

/// What to render: the street, the drive and the light.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneModel {
    pub street: Street,
    pub trajectory: Trajectory,
    pub night: bool,
    pub sun: V3,
    /// A calibration test pattern: a small Gaussian spot in the sky (at infinity).
    pub sky_marker: Option<SkyMarker>,
}

/// A bright spot at infinity: unit world direction, angular sigma (radians), luminance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SkyMarker {
    pub dir: V3,
    pub sigma_rad: f32,
    pub gain: f32,
}

/// A pose turned into world-space quantities for one view.
struct Frame<'a> {
    model: &'a SceneModel,
    rot: Rot3,
    origin: V3,
    fp: Footprint,
    lights: Lights,
}

impl SceneModel {
    fn lights(&self, pose: &Pose, rot: &Rot3, origin: V3) -> Lights {
        // beam axis 1 degree below the rig's forward axis
        let fwd = rot.apply(V3::new(0.0, 0.0175, 1.0).normalized());
        let right = rot.apply(V3::new(1.0, 0.0, 0.0));
        let down = rot.apply(V3::new(0.0, 1.0, -0.0175).normalized());
        let lamp = |x: f32| pose.origin.plus(rot.apply(V3::new(x, 0.75, 1.9)));
        Lights {
            night: self.night,
            sun: self.sun,
            headlights: [lamp(-0.75), lamp(0.75)],
            rig: [fwd, right, down],
            glow: [V3::default(); GLOW_LAMPS],
            glow_count: 0,
        }
        .with_glow(&self.street, origin, fwd)
    }

    fn frame<'a>(&'a self, view: &View, s: f32) -> Frame<'a> {
        let pose = self.trajectory.pose(s);
        let rot = pose.world_from_rect0();
        let origin = pose.origin.plus(rot.apply(view.centre));
        Frame {
            model: self,
            origin,
            fp: Footprint {
                ex: rot.apply(view.fp.ex),
                ey: rot.apply(view.fp.ey),
            },
            lights: self.lights(&pose, &rot, origin),
            rot,
        }
    }

    /// Linear luminance of every pixel of `view` at `s` seconds (row-major).
    pub fn render_luma(&self, view: &View, s: f32, out: &mut [f32]) {
        let f = self.frame(view, s);
        out.par_chunks_mut(view.width)
            .enumerate()
            .for_each(|(y, row)| {
                for (x, o) in row.iter_mut().enumerate() {
                    *o = luminance(f.shade(view.ray(x, y)));
                }
            });
    }

    /// `ln(luminance + eps)` of every pixel (the event camera's log frame).
    pub fn render_log_luma(&self, view: &View, s: f32, eps: f32, out: &mut [f32]) {
        let f = self.frame(view, s);
        out.par_chunks_mut(view.width)
            .enumerate()
            .for_each(|(y, row)| {
                for (x, o) in row.iter_mut().enumerate() {
                    *o = (luminance(f.shade(view.ray(x, y))).max(0.0) + eps).ln();
                }
            });
    }

    /// Add `weight` times the linear RGB of every pixel of `view` at `s` seconds.
    pub fn accumulate_rgb(&self, view: &View, s: f32, weight: f32, out: &mut [[f32; 3]]) {
        let f = self.frame(view, s);
        out.par_chunks_mut(view.width)
            .enumerate()
            .for_each(|(y, row)| {
                for (x, o) in row.iter_mut().enumerate() {
                    let c = f.shade(view.ray(x, y));
                    for k in 0..3 {
                        o[k] += weight * c[k];
                    }
                }
            });
    }

    /// Hit parameter of every pixel at `s` seconds: on the camRect0 grid this is the depth
    /// `Z` in metres along the camRect0 optical axis; `+inf` for the sky.
    pub fn render_depth(&self, view: &View, s: f32, out: &mut [f32]) {
        let f = self.frame(view, s);
        out.par_chunks_mut(view.width)
            .enumerate()
            .for_each(|(y, row)| {
                for (x, o) in row.iter_mut().enumerate() {
                    let d = f.rot.apply(view.ray(x, y));
                    let h = cast(&f.model.street, f.origin, d);
                    *o = if h.surf == Surf::Sky {
                        f32::INFINITY
                    } else {
                        h.t
                    };
                }
            });
    }
}

impl Frame<'_> {
    #[inline]
    fn shade(&self, ray_rect0: V3) -> [f32; 3] {
        let d = self.rot.apply(ray_rect0);
        let h = cast(&self.model.street, self.origin, d);
        let c = radiance(&self.model.street, &self.lights, d, &h, &self.fp);
        match (&self.model.sky_marker, h.surf) {
            (Some(m), Surf::Sky) => {
                let a2 = d.normalized().minus(m.dir).dot(d.normalized().minus(m.dir));
                let g = m.gain * (-a2 / (2.0 * m.sigma_rad * m.sigma_rad)).exp();
                [c[0] + g, c[1] + g, c[2] + g]
            }
            _ => c,
        }
    }
}

/// Linear RGB -> interleaved 8-bit sRGB.
pub fn to_srgb_bytes(rgb: &[[f32; 3]], out: &mut [u8]) {
    out.par_chunks_mut(3 * 4096)
        .zip(rgb.par_chunks(4096))
        .for_each(|(o, c)| {
            for (px, v) in o.chunks_mut(3).zip(c) {
                for k in 0..3 {
                    px[k] = to_srgb8(v[k]);
                }
            }
        });
}
