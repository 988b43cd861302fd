//! `rectify_map.h5`: DSEC's forward map from raw (distorted) sensor pixels to the
//! rectified camRect0 frame, and applying it to events (spec/compositing.md §2).

use super::h5util::{self, h5err};
use super::h5write::TempOutput;
use crate::events::{Events, SensorSize};
use crate::io::IoError;
use std::path::Path;

/// `map[y * width + x] = [x_r, y_r]`, the rectified position of raw pixel `(x, y)`.
#[derive(Debug, Clone, PartialEq)]
pub struct RectifyMap {
    pub size: SensorSize,
    pub map: Vec<[f32; 2]>,
}

impl RectifyMap {
    /// The map that leaves every pixel where it is.
    pub fn identity(size: SensorSize) -> Self {
        let mut map = Vec::with_capacity(size.pixels());
        for y in 0..size.height {
            for x in 0..size.width {
                map.push([x as f32, y as f32]);
            }
        }
        Self { size, map }
    }

    /// Rectified integer pixel of raw `(x, y)`, `None` when it leaves the frame (or the
    /// raw pixel is outside the map).
    #[inline]
    pub fn apply(&self, x: u16, y: u16) -> Option<(u16, u16)> {
        if x >= self.size.width || y >= self.size.height {
            return None;
        }
        let [u, v] = self.map[self.size.index(x, y)];
        let (u, v) = (u + 0.5, v + 0.5);
        let (w, h) = (self.size.width as f32, self.size.height as f32);
        // `0 <= floor(a) < W` iff `0 <= a < W` (W an integer), and for `a >= 0` the
        // truncation of `as` is the floor: the same pixel as `floor(v + 0.5)` without a
        // libm call per event. NaN fails the comparisons and is dropped too.
        if (0.0..w).contains(&u) && (0.0..h).contains(&v) {
            Some((u as u16, v as u16))
        } else {
            None
        }
    }
}

/// Move events to the rectified frame: `floor(v + 0.5)`, dropping those that leave
/// `[0, W) x [0, H)`. Returns the kept events (order preserved) and the dropped count.
pub fn rectify(ev: &Events, map: &RectifyMap) -> (Events, u64) {
    let mut out = Events::with_capacity(ev.len());
    for i in 0..ev.len() {
        if let Some((x, y)) = map.apply(ev.x[i], ev.y[i]) {
            out.push(x, y, ev.t[i], ev.p[i]);
        }
    }
    let dropped = (ev.len() - out.len()) as u64;
    (out, dropped)
}

/// Read `rectify_map` (f32, shape (H, W, 2)) from `path`.
pub fn read_rectify_map(path: impl AsRef<Path>) -> Result<RectifyMap, IoError> {
    let path = path.as_ref();
    let file = h5util::open_file(path, 1 << 20)?;
    let obj = "rectify_map";
    if !file.link_exists(obj) {
        return Err(h5err(
            path,
            obj,
            "missing (this is not a DSEC rectify_map.h5?)",
        ));
    }
    let ds = file
        .dataset(obj)
        .map_err(|e| h5err(path, obj, format!("cannot open as a dataset: {e}")))?;
    let shape = ds.shape();
    if shape.len() != 3 || shape[2] != 2 || shape[0] > 1 << 13 || shape[1] > 1 << 13 {
        return Err(h5err(
            path,
            obj,
            format!("has shape {shape:?}; (height, width, 2) is required"),
        ));
    }
    let desc = ds.dtype().and_then(|d| d.to_descriptor());
    if !matches!(desc, Ok(hdf5::types::TypeDescriptor::Float(_))) {
        return Err(h5err(
            path,
            obj,
            format!("has datatype {desc:?}; float32 is required"),
        ));
    }
    h5util::check_filters(path, obj, &ds)?;
    h5util::check_contiguous(path, obj, &ds)?;
    let flat = ds.read_raw::<f32>().map_err(|e| {
        h5err(
            path,
            obj,
            format!("cannot read: {e} (truncated or corrupt?)"),
        )
    })?;
    let map = flat.chunks_exact(2).map(|c| [c[0], c[1]]).collect();
    Ok(RectifyMap {
        size: SensorSize::new(shape[1] as u16, shape[0] as u16),
        map,
    })
}

/// Write `rectify_map` (f32, (H, W, 2)) to `path` (temp name, renamed on success).
pub fn write_rectify_map(path: impl AsRef<Path>, m: &RectifyMap) -> Result<(), IoError> {
    let path = path.as_ref();
    let (h, w) = (m.size.height as usize, m.size.width as usize);
    if m.map.len() != h * w {
        return Err(IoError::format(
            path,
            format!(
                "rectify map has {} entries for a {} sensor",
                m.map.len(),
                m.size
            ),
        ));
    }
    let out = TempOutput::new(path)?;
    {
        let file = super::h5write::create_file(out.tmp_path(), path)?;
        let flat: Vec<f32> = m.map.iter().flat_map(|c| c.iter().copied()).collect();
        file.new_dataset::<f32>()
            .shape((h, w, 2))
            .create("rectify_map")
            .and_then(|d| d.write_raw(&flat))
            .map_err(|e| h5err(path, "rectify_map", format!("cannot write: {e}")))?;
        file.close()
            .map_err(|e| h5err(path, "/", format!("closing failed: {e}")))?;
    }
    out.persist()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn apply_rounds_like_floor_of_v_plus_half_at_every_edge() {
        let size = SensorSize::new(8, 4);
        let vals = [
            -0.5f32,
            -0.500_001,
            -0.499_999,
            0.0,
            0.499_999,
            0.5,
            3.5,
            3.499_999,
            7.499_999,
            7.5,
            -1e9,
            1e9,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
        ];
        for &u in &vals {
            for &v in &vals {
                let mut m = RectifyMap::identity(size);
                m.map[size.index(2, 1)] = [u, v];
                let (fu, fv) = ((u + 0.5).floor(), (v + 0.5).floor());
                let want = ((0.0..8.0).contains(&fu) && (0.0..4.0).contains(&fv))
                    .then_some((fu as u16, fv as u16));
                assert_eq!(m.apply(2, 1), want, "{u} {v}");
            }
        }
    }
}
