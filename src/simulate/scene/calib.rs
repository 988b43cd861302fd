//! The synthetic rig's calibration: a DSEC-like event camera (cam0, 640 x 480, radial-
//! tangential distortion) and frame camera (cam1, 1440 x 1080), their rectified views
//! camRect0 / camRect1, and `cam_to_cam.yaml` in DSEC's key layout.
//!
//! Conventions as in DSEC: `R_rect0` maps cam0 coordinates to camRect0, `R_rect1` cam1 to
//! camRect1, `T_10` maps cam0 points into cam1. The image-to-event-view homography of
//! DSEC issue #25 is `P = K_r1 (R_rect1 R_10 R_rect0ᵀ) K_r0⁻¹`. The renderer builds every
//! ray from these same matrices, so the homography holds exactly for points at infinity.

use nalgebra::{Matrix3, Matrix4, Rotation3, Vector3};

/// Pinhole intrinsics and the image size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub width: u32,
    pub height: u32,
}

impl Intrinsics {
    pub fn k(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }
    /// Normalised ray `(x, y, 1)` of pixel `(u, v)`.
    pub fn ray(&self, u: f64, v: f64) -> Vector3<f64> {
        Vector3::new((u - self.cx) / self.fx, (v - self.cy) / self.fy, 1.0)
    }
}

/// Radial-tangential (plumb bob) distortion `[k1, k2, p1, p2]`, as DSEC's `radtan`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RadTan {
    pub k1: f64,
    pub k2: f64,
    pub p1: f64,
    pub p2: f64,
}

impl RadTan {
    /// Distort normalised coordinates.
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let r2 = x * x + y * y;
        let radial = 1.0 + self.k1 * r2 + self.k2 * r2 * r2;
        let xd = x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y;
        (xd, yd)
    }

    /// Undistort normalised coordinates (Newton's method on the 2x2 Jacobian).
    pub fn undistort(&self, xd: f64, yd: f64) -> (f64, f64) {
        let (mut x, mut y) = (xd, yd);
        for _ in 0..20 {
            let (fx, fy) = self.distort(x, y);
            let (ex, ey) = (fx - xd, fy - yd);
            if ex.abs() < 1e-14 && ey.abs() < 1e-14 {
                break;
            }
            let h = 1e-7;
            let (ax, ay) = self.distort(x + h, y);
            let (bx, by) = self.distort(x, y + h);
            let (j00, j10) = ((ax - fx) / h, (ay - fy) / h);
            let (j01, j11) = ((bx - fx) / h, (by - fy) / h);
            let det = j00 * j11 - j01 * j10;
            if det.abs() < 1e-12 {
                break;
            }
            x -= (j11 * ex - j01 * ey) / det;
            y -= (-j10 * ex + j00 * ey) / det;
        }
        (x, y)
    }
}

/// Everything `cam_to_cam.yaml` holds for the left event and frame cameras.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneCalibration {
    pub cam0: Intrinsics,
    pub dist0: RadTan,
    pub cam1: Intrinsics,
    pub dist1: RadTan,
    pub rect0: Intrinsics,
    pub rect1: Intrinsics,
    pub r_rect0: Matrix3<f64>,
    pub r_rect1: Matrix3<f64>,
    /// `T_10`: cam0 points to cam1 points (rotation and translation in metres).
    pub r_10: Matrix3<f64>,
    pub t_10: Vector3<f64>,
    /// Nominal baseline of the (absent) frame stereo pair for `disparity_to_depth.cams_12`.
    pub frame_baseline_m: f64,
}

fn rot(rx: f64, ry: f64, rz: f64) -> Matrix3<f64> {
    *Rotation3::from_scaled_axis(Vector3::new(rx, ry, rz)).matrix()
}

impl Default for SceneCalibration {
    /// A DSEC-like rig: the frame camera sits 4.3 cm to the left of the event camera,
    /// rotated by about half a degree; both rectifications are small rotations.
    fn default() -> Self {
        Self {
            cam0: Intrinsics {
                fx: 556.2,
                fy: 556.6,
                cx: 327.4,
                cy: 241.9,
                width: 640,
                height: 480,
            },
            dist0: RadTan {
                k1: -0.094,
                k2: 0.171,
                p1: 0.00042,
                p2: -0.00031,
            },
            cam1: Intrinsics {
                fx: 1152.3,
                fy: 1152.0,
                cx: 722.1,
                cy: 544.6,
                width: 1440,
                height: 1080,
            },
            dist1: RadTan {
                k1: -0.391,
                k2: 0.163,
                p1: 0.00031,
                p2: 0.00012,
            },
            rect0: Intrinsics {
                fx: 564.0,
                fy: 564.0,
                cx: 320.5,
                cy: 238.7,
                width: 640,
                height: 480,
            },
            rect1: Intrinsics {
                fx: 1161.5,
                fy: 1161.5,
                cx: 719.3,
                cy: 541.8,
                width: 1440,
                height: 1080,
            },
            r_rect0: rot(0.0035, -0.0094, 0.0021),
            r_rect1: rot(0.0028, 0.0061, -0.0012),
            r_10: rot(-0.0021, 0.0087, 0.0030),
            t_10: Vector3::new(-0.0431, 0.0019, -0.0097),
            frame_baseline_m: 0.6,
        }
    }
}

impl SceneCalibration {
    /// Rectified camRect0 position of raw pixel `(x, y)` (the forward rectify map).
    pub fn raw_to_rect0(&self, x: f64, y: f64) -> (f64, f64) {
        let r = self.raw_ray_rect0(x, y);
        (
            self.rect0.fx * r.x + self.rect0.cx,
            self.rect0.fy * r.y + self.rect0.cy,
        )
    }

    /// Ray of raw pixel `(x, y)` in camRect0 coordinates, scaled to `z = 1`.
    pub fn raw_ray_rect0(&self, x: f64, y: f64) -> Vector3<f64> {
        let xd = (x - self.cam0.cx) / self.cam0.fx;
        let yd = (y - self.cam0.cy) / self.cam0.fy;
        let (xn, yn) = self.dist0.undistort(xd, yd);
        let r = self.r_rect0 * Vector3::new(xn, yn, 1.0);
        r / r.z
    }

    /// Raw (distorted) pixel that sees the camRect0 direction `d` (the inverse map).
    pub fn rect0_ray_to_raw(&self, d: Vector3<f64>) -> (f64, f64) {
        let c = self.r_rect0.transpose() * d;
        let (xd, yd) = self.dist0.distort(c.x / c.z, c.y / c.z);
        (
            self.cam0.fx * xd + self.cam0.cx,
            self.cam0.fy * yd + self.cam0.cy,
        )
    }

    /// `rectify_map` as DSEC stores it: `[x_r, y_r]` per raw pixel, row-major.
    pub fn rectify_map(&self) -> Vec<[f32; 2]> {
        let (w, h) = (self.cam0.width, self.cam0.height);
        let mut m = Vec::with_capacity((w * h) as usize);
        for y in 0..h {
            for x in 0..w {
                let (u, v) = self.raw_to_rect0(x as f64, y as f64);
                m.push([u as f32, v as f32]);
            }
        }
        m
    }

    /// Rotation taking camRect1 directions to camRect0 directions:
    /// `R_rect0 R_10ᵀ R_rect1ᵀ`.
    pub fn rect0_from_rect1(&self) -> Matrix3<f64> {
        self.r_rect0 * self.r_10.transpose() * self.r_rect1.transpose()
    }

    /// DSEC issue #25: camRect0 pixel -> camRect1 pixel (homogeneous).
    pub fn homography_rect0_to_rect1(&self) -> Matrix3<f64> {
        let k0_inv = self
            .rect0
            .k()
            .try_inverse()
            .unwrap_or_else(Matrix3::identity);
        self.rect1.k() * self.rect0_from_rect1().transpose() * k0_inv
    }

    /// Centre of the frame camera in camRect0 coordinates (metres).
    pub fn cam1_centre_rect0(&self) -> Vector3<f64> {
        self.r_rect0 * (-(self.r_10.transpose() * self.t_10))
    }

    /// `T_10` as a 4 x 4 matrix.
    pub fn t_10_matrix(&self) -> Matrix4<f64> {
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.r_10);
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.t_10);
        m
    }

    /// `disparity_to_depth.cams_12` (Q) of the nominal frame stereo pair.
    pub fn q_matrix(&self) -> Matrix4<f64> {
        let r = &self.rect1;
        Matrix4::new(
            1.0,
            0.0,
            0.0,
            -r.cx,
            0.0,
            1.0,
            0.0,
            -r.cy,
            0.0,
            0.0,
            0.0,
            r.fx,
            0.0,
            0.0,
            1.0 / self.frame_baseline_m,
            0.0,
        )
    }

    /// `cam_to_cam.yaml` with the key layout of DSEC's files.
    pub fn to_yaml(&self) -> String {
        let mut s = String::from("intrinsics:\n");
        raw_cam(&mut s, "cam0", &self.cam0, &self.dist0);
        raw_cam(&mut s, "cam1", &self.cam1, &self.dist1);
        rect_cam(&mut s, "camRect0", &self.rect0);
        rect_cam(&mut s, "camRect1", &self.rect1);
        s.push_str("extrinsics:\n");
        matrix(
            &mut s,
            "  ",
            "R_rect0",
            self.r_rect0.row_iter().map(|r| r.iter().copied().collect()),
        );
        matrix(
            &mut s,
            "  ",
            "R_rect1",
            self.r_rect1.row_iter().map(|r| r.iter().copied().collect()),
        );
        let t = self.t_10_matrix();
        matrix(
            &mut s,
            "  ",
            "T_10",
            t.row_iter().map(|r| r.iter().copied().collect()),
        );
        s.push_str("disparity_to_depth:\n");
        let q = self.q_matrix();
        matrix(
            &mut s,
            "  ",
            "cams_12",
            q.row_iter().map(|r| r.iter().copied().collect()),
        );
        s
    }
}

fn num(v: f64) -> String {
    if v == v.trunc() && v.abs() < 1e15 {
        format!("{}", v as i64)
    } else {
        format!("{v}")
    }
}

fn list(v: &[f64]) -> String {
    let items: Vec<String> = v.iter().map(|&x| num(x)).collect();
    format!("[{}]", items.join(", "))
}

fn raw_cam(s: &mut String, name: &str, k: &Intrinsics, d: &RadTan) {
    s.push_str(&format!("  {name}:\n"));
    s.push_str(&format!(
        "    camera_matrix: {}\n",
        list(&[k.fx, k.fy, k.cx, k.cy])
    ));
    s.push_str(&format!(
        "    distortion_coeffs: {}\n",
        list(&[d.k1, d.k2, d.p1, d.p2])
    ));
    s.push_str("    distortion_model: radtan\n");
    s.push_str(&format!("    resolution: [{}, {}]\n", k.width, k.height));
}

fn rect_cam(s: &mut String, name: &str, k: &Intrinsics) {
    s.push_str(&format!("  {name}:\n"));
    s.push_str(&format!(
        "    camera_matrix: {}\n",
        list(&[k.fx, k.fy, k.cx, k.cy])
    ));
    s.push_str(&format!("    resolution: [{}, {}]\n", k.width, k.height));
}

fn matrix(s: &mut String, indent: &str, name: &str, rows: impl Iterator<Item = Vec<f64>>) {
    s.push_str(&format!("{indent}{name}:\n"));
    for r in rows {
        s.push_str(&format!("{indent}  - {}\n", list(&r)));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn undistort_inverts_distort() {
        let c = SceneCalibration::default();
        for &(x, y) in &[(0.0, 0.0), (0.5, -0.4), (-0.6, 0.45), (0.1, 0.3)] {
            let (xd, yd) = c.dist0.distort(x, y);
            let (xu, yu) = c.dist0.undistort(xd, yd);
            assert!((xu - x).abs() < 1e-10 && (yu - y).abs() < 1e-10);
        }
    }

    #[test]
    fn raw_and_rect_maps_are_inverse() {
        let c = SceneCalibration::default();
        for &(x, y) in &[(0.0, 0.0), (639.0, 479.0), (320.0, 240.0), (17.0, 400.0)] {
            let r = c.raw_ray_rect0(x, y);
            let (xb, yb) = c.rect0_ray_to_raw(r);
            assert!(
                (xb - x).abs() < 1e-6 && (yb - y).abs() < 1e-6,
                "{x},{y} -> {xb},{yb}"
            );
        }
    }

    #[test]
    fn homography_moves_the_centre_by_the_rotation_only() {
        let c = SceneCalibration::default();
        let p = c.homography_rect0_to_rect1();
        let v = p * Vector3::new(c.rect0.cx, c.rect0.cy, 1.0);
        let (u, w) = (v.x / v.z, v.y / v.z);
        // rotations of under two degrees in all move the centre by under 1161.5 * 0.034 px
        assert!(
            (u - c.rect1.cx).abs() < 40.0 && (w - c.rect1.cy).abs() < 40.0,
            "{u} {w}"
        );
        // the event view fits inside the frame
        for &(x, y) in &[(0.0, 0.0), (639.0, 0.0), (0.0, 479.0), (639.0, 479.0)] {
            let v = p * Vector3::new(x, y, 1.0);
            let (u, w) = (v.x / v.z, v.y / v.z);
            assert!(u > 0.0 && u < 1439.0 && w > 0.0 && w < 1079.0, "{u} {w}");
        }
    }

    #[test]
    fn yaml_parses_and_round_trips_the_numbers() {
        let c = SceneCalibration::default();
        let y: serde_yaml::Value = serde_yaml::from_str(&c.to_yaml()).unwrap();
        let k = &y["intrinsics"]["camRect1"]["camera_matrix"];
        assert_eq!(k[0].as_f64(), Some(1161.5));
        let r = &y["extrinsics"]["R_rect0"];
        assert_eq!(r[1][1].as_f64(), Some(c.r_rect0[(1, 1)]));
        assert_eq!(y["extrinsics"]["T_10"][3][3].as_f64(), Some(1.0));
        assert_eq!(
            y["intrinsics"]["cam0"]["distortion_model"].as_str(),
            Some("radtan")
        );
    }
}
