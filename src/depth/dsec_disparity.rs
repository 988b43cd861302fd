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
    // Only the invalid 8-neighbours of the pixels a pass filled can be filled by the next
    // one (the others still see no valid neighbour), so each pass after the first visits
    // those candidates only, not the whole map: the same values as a full scan (each pass
    // reads the previous one; the order of the visits does not matter).
    let mut filled = 0;
    let mut prev = z.to_vec();
    let mut candidates: Vec<usize> = (0..w * h).filter(|&i| !valid(z[i])).collect();
    let mut queued = vec![0usize; w * h]; // the pass a pixel was last queued for
    let mut changed = Vec::new();
    let neighbours = |i: usize| {
        let (x, y) = ((i % w) as i64, (i / w) as i64);
        (-1i64..=1)
            .flat_map(move |dy| (-1i64..=1).map(move |dx| (x + dx, y + dy)))
            .filter(move |&(xx, yy)| {
                (xx, yy) != (x, y) && xx >= 0 && yy >= 0 && xx < w as i64 && yy < h as i64
            })
            .map(move |(xx, yy)| yy as usize * w + xx as usize)
    };
    for pass in 1..=fill.max_passes {
        changed.clear();
        for &i in &candidates {
            let (mut s, mut n) = (0.0f64, 0u32);
            for j in neighbours(i) {
                let v = prev[j];
                if valid(v) {
                    s += v as f64;
                    n += 1;
                }
            }
            if n > 0 {
                z[i] = (s / n as f64) as f32;
                changed.push(i);
            }
        }
        if changed.is_empty() {
            break;
        }
        filled += changed.len();
        for &i in &changed {
            prev[i] = z[i];
        }
        candidates.clear();
        for &i in &changed {
            for j in neighbours(i) {
                if !valid(prev[j]) && queued[j] != pass {
                    queued[j] = pass;
                    candidates.push(j);
                }
            }
        }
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

    /// The whole-map scan `densify` replaced: every pass visits every invalid pixel.
    fn densify_full_scan(z: &mut [f32], (w, h): (usize, usize), fill: FillParams) -> usize {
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

    #[test]
    fn candidate_passes_equal_the_full_scan_bit_for_bit() {
        let mut x = 99u64;
        let mut next = || {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (x >> 33) as u32
        };
        for (w, h, keep_per_mille, passes) in [
            (40, 30, 20, 32),
            (17, 9, 100, 3),
            (64, 48, 5, 32),
            (1, 1, 0, 4),
            (5, 1, 300, 1),
        ] {
            let mut z: Vec<f32> = (0..w * h)
                .map(|_| match next() % 1000 {
                    k if k < keep_per_mille => 1.0 + (next() % 5000) as f32 / 7.0,
                    k if k % 3 == 0 => f32::INFINITY,
                    k if k % 3 == 1 => -1.0,
                    _ => 0.0,
                })
                .collect();
            // A band with no data at all (the sky), wider than the passes can close.
            for v in z.iter_mut().take(w * h / 4) {
                *v = 0.0;
            }
            let mut full = z.clone();
            let fill = FillParams { max_passes: passes };
            let (a, b) = (
                densify(&mut z, (w, h), fill),
                densify_full_scan(&mut full, (w, h), fill),
            );
            assert_eq!(a, b, "{w}x{h}: pixels filled");
            let bits = |v: &[f32]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&z), bits(&full), "{w}x{h}");
        }
    }
}
