//! DSEC's sparse ground-truth disparity turned into a dense metric depth map in the target
//! frame (camRect0, 640 x 480).
//!
//! 1. Disparity `d = value / 256` (0 = invalid) -> depth `Z` through the Q matrix of the
//!    view the map is in: `disparity/event` (camRect0) uses `disparity_to_depth.cams_03`,
//!    `disparity/image` (camRect1, 1440 x 1080) uses `cams_12` (for DSEC's Q, `Z = f b / d`).
//! 2. A camRect1 map is resampled into camRect0 through the infinite-depth homography with
//!    nearest-neighbour sampling (invalid stays invalid; the event/frame camera baseline is
//!    ignored, as for the images).
//! 3. Fill (iterative dilation): each pass, every invalid pixel with at least one valid
//!    8-neighbour takes the mean depth of its valid neighbours of the previous pass; at
//!    most `max_passes` passes (default 32), so holes up to about 64 px wide close while
//!    the sky, which has no disparity, stays invalid.
//! 4. Pixels still invalid are `+inf` (sky / unknown), which the metric rule maps to `d = 1`.

use super::{precomputed_for, DepthError, DepthMap, DepthSource};
use crate::calib::{depth_from_disparity, event_view_homography, map_point, CalibError, CamToCam};
use crate::io::dsec::read_disparity_png;
use crate::io::images::Rgb;
use crate::render::DepthKind;
use nalgebra::Matrix4;
use std::path::{Path, PathBuf};

/// How holes are filled.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FillParams {
    pub max_passes: usize,
}

impl Default for FillParams {
    fn default() -> Self {
        Self { max_passes: 32 }
    }
}

#[inline]
fn valid(z: f32) -> bool {
    z.is_finite() && z > 0.0
}

/// Fill invalid pixels (non-finite or `<= 0`) of `z` in place by iterative dilation;
/// returns the number of pixels filled. Deterministic: every pass reads the previous one.
pub fn densify(z: &mut [f32], (w, h): (usize, usize), fill: FillParams) -> usize {
    let mut filled = 0;
    let mut prev = z.to_vec();
    for _ in 0..fill.max_passes {
        let mut changed = 0;
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                if valid(prev[i]) {
                    continue;
                }
                let (mut s, mut n) = (0.0f64, 0u32);
                for dy in -1i64..=1 {
                    for dx in -1i64..=1 {
                        let (xx, yy) = (x as i64 + dx, y as i64 + dy);
                        if (dx, dy) == (0, 0)
                            || xx < 0
                            || yy < 0
                            || xx >= w as i64
                            || yy >= h as i64
                        {
                            continue;
                        }
                        let v = prev[yy as usize * w + xx as usize];
                        if valid(v) {
                            s += v as f64;
                            n += 1;
                        }
                    }
                }
                if n > 0 {
                    z[i] = (s / n as f64) as f32;
                    changed += 1;
                }
            }
        }
        if changed == 0 {
            break;
        }
        filled += changed;
        prev.copy_from_slice(z);
    }
    filled
}

/// A dense depth map made from one DSEC disparity PNG.
#[derive(Debug, Clone)]
pub struct DsecDisparityDepth {
    path: PathBuf,
    map: DepthMap,
    /// Pixels with a measured disparity, and pixels filled by dilation.
    pub measured: usize,
    pub filled: usize,
}

fn need_q(cam: &CamToCam, q: Option<Matrix4<f64>>, key: &str) -> Result<Matrix4<f64>, CalibError> {
    q.ok_or_else(|| CalibError::MissingKey {
        path: cam.path.clone(),
        key: key.to_string(),
    })
}

fn to_depth(q: &Matrix4<f64>, disp: &[f32]) -> Vec<f32> {
    disp.iter()
        .map(|&d| match d > 0.0 {
            true => depth_from_disparity(q, d as f64)
                .filter(|z| *z > 0.0)
                .map_or(0.0, |z| z as f32),
            false => 0.0,
        })
        .collect()
}

impl DsecDisparityDepth {
    /// Read `path` (camRect0- or camRect1-sized) and build the dense camRect0 depth.
    pub fn from_png(
        path: &Path,
        cam: &CamToCam,
        fill: FillParams,
        z_far_m: f64,
    ) -> Result<Self, DepthError> {
        let (w, h, disp) = read_disparity_png(path)?;
        let r0 = cam.cam_rect0.resolution;
        let r1 = cam.cam_rect1.resolution;
        let (tw, th) = (r0.0 as usize, r0.1 as usize);
        let mut z = if (w, h) == r0 {
            to_depth(
                &need_q(cam, cam.q_events, "disparity_to_depth.cams_03")?,
                &disp,
            )
        } else if (w, h) == r1 {
            let zf = to_depth(
                &need_q(cam, cam.q_frames, "disparity_to_depth.cams_12")?,
                &disp,
            );
            let hm = event_view_homography(cam)?;
            let mut z = vec![0.0f32; tw * th];
            for v in 0..th {
                for u in 0..tw {
                    if let Some((x, y)) = map_point(&hm, u as f64, v as f64) {
                        let (x, y) = ((x + 0.5).floor(), (y + 0.5).floor());
                        if x >= 0.0 && y >= 0.0 && x < w as f64 && y < h as f64 {
                            z[v * tw + u] = zf[y as usize * w as usize + x as usize];
                        }
                    }
                }
            }
            z
        } else {
            return Err(DepthError::Size {
                path: path.to_path_buf(),
                got_w: w as usize,
                got_h: h as usize,
                want_w: tw,
                want_h: th,
            });
        };
        let measured = z.iter().filter(|&&v| valid(v)).count();
        let filled = densify(&mut z, (tw, th), fill);
        for v in z.iter_mut().filter(|v| !valid(**v)) {
            *v = f32::INFINITY;
        }
        Ok(Self {
            path: path.to_path_buf(),
            map: DepthMap {
                width: tw,
                height: th,
                data: z,
                kind: DepthKind::Metric { z_far_m },
            },
            measured,
            filled,
        })
    }

    pub fn map(&self) -> &DepthMap {
        &self.map
    }
}

impl DepthSource for DsecDisparityDepth {
    fn depth(&self, image: &Rgb) -> Result<DepthMap, DepthError> {
        precomputed_for(&self.path, &self.map, image)
    }

    fn kind(&self) -> DepthKind {
        self.map.kind
    }

    fn describe(&self) -> String {
        format!("dsec-disparity {}", self.path.display())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dilation_fills_holes_and_keeps_far_regions_invalid() {
        let (w, h) = (7, 3);
        let mut z = vec![0.0f32; w * h];
        z[0] = 10.0;
        z[2] = 20.0;
        let filled = densify(&mut z, (w, h), FillParams { max_passes: 2 });
        assert_eq!(z[1], 15.0); // mean of both neighbours
        assert_eq!(z[w], 10.0);
        assert!(filled > 0);
        assert_eq!(z[6], 0.0); // 4 px from any valid pixel: beyond 2 passes
        densify(&mut z, (w, h), FillParams::default());
        assert!(z.iter().all(|&v| v > 0.0));
    }
}
