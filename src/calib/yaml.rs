//! `cam_to_cam.yaml` -> [`CamToCam`] through `serde_yaml::Value`, so that a missing or
//! malformed entry is reported by its full key.

use super::{CalibError, CamToCam, Camera};
use nalgebra::{Matrix3, Matrix4};
use serde_yaml::Value;
use std::path::Path;

struct Ctx<'a> {
    path: &'a Path,
}

impl Ctx<'_> {
    fn missing(&self, key: &str) -> CalibError {
        CalibError::MissingKey {
            path: self.path.to_path_buf(),
            key: key.to_string(),
        }
    }
    fn bad(&self, key: &str, message: impl Into<String>) -> CalibError {
        CalibError::BadValue {
            path: self.path.to_path_buf(),
            key: key.to_string(),
            message: message.into(),
        }
    }

    /// The value at a dotted key, e.g. `intrinsics.camRect0.camera_matrix`.
    fn get<'v>(&self, root: &'v Value, key: &str) -> Result<&'v Value, CalibError> {
        self.opt(root, key)?.ok_or_else(|| self.missing(key))
    }

    fn opt<'v>(&self, root: &'v Value, key: &str) -> Result<Option<&'v Value>, CalibError> {
        let mut v = root;
        for part in key.split('.') {
            match v {
                Value::Mapping(m) => match m.get(part) {
                    Some(x) => v = x,
                    None => return Ok(None),
                },
                _ => return Err(self.bad(key, format!("`{part}`'s parent is not a mapping"))),
            }
        }
        Ok(Some(v))
    }

    fn number(&self, v: &Value, key: &str) -> Result<f64, CalibError> {
        let x = match v {
            Value::Number(n) => n.as_f64(),
            // Some writers quote numbers.
            Value::String(s) => s.trim().parse::<f64>().ok(),
            _ => None,
        };
        match x {
            Some(x) if x.is_finite() => Ok(x),
            _ => Err(self.bad(key, format!("expected a finite number, got {v:?}"))),
        }
    }

    /// A flat list of numbers: either `[a, b, ...]` or nested rows flattened.
    fn numbers(&self, v: &Value, key: &str) -> Result<Vec<f64>, CalibError> {
        let seq = v
            .as_sequence()
            .ok_or_else(|| self.bad(key, "expected a list of numbers"))?;
        let mut out = Vec::new();
        for item in seq {
            match item {
                Value::Sequence(row) => {
                    for x in row {
                        out.push(self.number(x, key)?);
                    }
                }
                x => out.push(self.number(x, key)?),
            }
        }
        Ok(out)
    }

    fn matrix<const N: usize>(&self, root: &Value, key: &str) -> Result<Vec<f64>, CalibError> {
        let v = self.numbers(self.get(root, key)?, key)?;
        if v.len() != N * N {
            return Err(self.bad(
                key,
                format!("expected a {N} x {N} matrix, got {} numbers", v.len()),
            ));
        }
        Ok(v)
    }

    fn camera(&self, root: &Value, name: &str) -> Result<Camera, CalibError> {
        let k = format!("intrinsics.{name}.camera_matrix");
        let m = self.numbers(self.get(root, &k)?, &k)?;
        if m.len() != 4 {
            return Err(self.bad(
                &k,
                format!("expected [fx, fy, cx, cy], got {} numbers", m.len()),
            ));
        }
        if m[0] == 0.0 || m[1] == 0.0 {
            return Err(CalibError::Singular {
                path: self.path.to_path_buf(),
                key: k,
                det: m[0] * m[1],
            });
        }
        let rk = format!("intrinsics.{name}.resolution");
        let r = self.numbers(self.get(root, &rk)?, &rk)?;
        let ok = r.len() == 2
            && r.iter()
                .all(|&v| (1.0..=65535.0).contains(&v) && v.fract() == 0.0);
        if !ok {
            return Err(self.bad(&rk, "expected [width, height] as positive integers"));
        }
        let dk = format!("intrinsics.{name}.distortion_coeffs");
        let distortion_coeffs = match self.opt(root, &dk)? {
            Some(v) => self.numbers(v, &dk)?,
            None => Vec::new(),
        };
        let mk = format!("intrinsics.{name}.distortion_model");
        let distortion_model = self
            .opt(root, &mk)?
            .and_then(|v| v.as_str().map(String::from));
        Ok(Camera {
            fx: m[0],
            fy: m[1],
            cx: m[2],
            cy: m[3],
            resolution: (r[0] as u32, r[1] as u32),
            distortion_coeffs,
            distortion_model,
        })
    }

    fn singular(&self, key: &str, det: f64) -> Result<(), CalibError> {
        if det.abs() < 1e-9 || !det.is_finite() {
            return Err(CalibError::Singular {
                path: self.path.to_path_buf(),
                key: key.to_string(),
                det,
            });
        }
        Ok(())
    }

    fn m3(&self, root: &Value, key: &str) -> Result<Matrix3<f64>, CalibError> {
        let m = Matrix3::from_row_slice(&self.matrix::<3>(root, key)?);
        self.singular(key, m.determinant())?;
        Ok(m)
    }

    fn m4(&self, root: &Value, key: &str, check: bool) -> Result<Matrix4<f64>, CalibError> {
        let m = Matrix4::from_row_slice(&self.matrix::<4>(root, key)?);
        if check {
            self.singular(key, m.determinant())?;
        }
        Ok(m)
    }

    fn opt_m4(&self, root: &Value, key: &str) -> Result<Option<Matrix4<f64>>, CalibError> {
        match self.opt(root, key)? {
            Some(_) => Ok(Some(self.m4(root, key, true)?)),
            None => Ok(None),
        }
    }
}

pub(super) fn parse(text: &str, path: &Path) -> Result<CamToCam, CalibError> {
    let root: Value = serde_yaml::from_str(text).map_err(|e| CalibError::Yaml {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let c = Ctx { path };
    let t_10 = c.m4(&root, "extrinsics.T_10", true)?;
    c.singular(
        "extrinsics.T_10 (rotation part)",
        t_10.fixed_view::<3, 3>(0, 0).determinant(),
    )?;
    Ok(CamToCam {
        path: path.to_path_buf(),
        cam0: c.camera(&root, "cam0")?,
        cam1: c.camera(&root, "cam1")?,
        cam_rect0: c.camera(&root, "camRect0")?,
        cam_rect1: c.camera(&root, "camRect1")?,
        r_rect0: c.m3(&root, "extrinsics.R_rect0")?,
        r_rect1: c.m3(&root, "extrinsics.R_rect1")?,
        t_10,
        q_events: c.opt_m4(&root, "disparity_to_depth.cams_03")?,
        q_frames: c.opt_m4(&root, "disparity_to_depth.cams_12")?,
    })
}
