//! Snow augmentation and placement (spec/compositing.md §3): speed and stagger (time map),
//! horizontal flip, density layers, and placement homographies into the target frame.
//!
//! The augmentation is drawn once per output sequence ([`SnowAugment::draw`], from a seeded
//! generator passed in) and recorded in the sample metadata (it is `serde`). Applying it is
//! a pure per-event map per layer ([`apply_layer`], works on batches of any size) followed
//! by a time-ordered merge of the layers ([`apply`] in memory, [`LayerMerge`] streaming).

mod layers;
pub mod placement;

pub use layers::LayerMerge;
pub use placement::{base_placement, jitter_matrix, place, placement, Similarity};

use crate::events::{Events, SensorSize};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Bad augmentation bounds or parameters (names the recipe key).
#[derive(Debug, Error, PartialEq)]
#[error("augment.{key} = {value}: {reason}")]
pub struct AugmentError {
    pub key: &'static str,
    pub value: String,
    pub reason: &'static str,
}

/// One density layer: its offset into the recording and its placement jitter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LayerAugment {
    /// `o_i`, µs into the recording (in the recording's own clock).
    pub offset_us: i64,
    pub jitter: Similarity,
}

/// The drawn augmentation of one sequence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SnowAugment {
    /// `s > 0`; `s > 1` is faster snow.
    pub speed: f64,
    /// Horizontal flip `x' = W_src - 1 - x`, before placement.
    pub flip: bool,
    /// `k >= 1` layers.
    pub layers: Vec<LayerAugment>,
}

impl SnowAugment {
    /// No augmentation: speed 1, no flip, one layer at offset 0 with identity jitter.
    pub fn identity() -> Self {
        Self {
            speed: 1.0,
            flip: false,
            layers: vec![LayerAugment {
                offset_us: 0,
                jitter: Similarity::default(),
            }],
        }
    }

    pub fn validate(&self) -> Result<(), AugmentError> {
        if !(self.speed > 0.0 && self.speed.is_finite()) {
            return Err(AugmentError {
                key: "speed",
                value: self.speed.to_string(),
                reason: "must be a finite number > 0",
            });
        }
        if self.layers.is_empty() {
            return Err(AugmentError {
                key: "density",
                value: "0".into(),
                reason: "needs at least one layer",
            });
        }
        for l in &self.layers {
            let j = l.jitter;
            let finite = [j.rotation_rad, j.scale, j.tx, j.ty]
                .iter()
                .all(|v| v.is_finite());
            if !finite || j.scale <= 0.0 {
                return Err(AugmentError {
                    key: "scale",
                    value: j.scale.to_string(),
                    reason: "jitter must be finite with scale > 0",
                });
            }
        }
        Ok(())
    }

    /// Draw from `bounds`, in this order: speed, flip, density, then per layer offset,
    /// rotation, scale, tx, ty. Zero-width bounds draw their value without consuming
    /// randomness differently (every draw is always made, so streams stay aligned).
    pub fn draw(bounds: &AugmentBounds, rng: &mut ChaCha8Rng) -> Result<Self, AugmentError> {
        bounds.validate()?;
        let uni = |rng: &mut ChaCha8Rng, (a, b): (f64, f64)| a + (b - a) * rng.random::<f64>();
        let speed = uni(rng, bounds.speed);
        let flip = rng.random::<f64>() < bounds.flip_probability;
        let (d0, d1) = bounds.density;
        let k = d0 + (rng.random::<u64>() % (d1 - d0 + 1) as u64) as u32;
        let mut layers = Vec::with_capacity(k as usize);
        for _ in 0..k {
            let (o0, o1) = bounds.offset_us;
            let offset_us = o0 + (rng.random::<u64>() % ((o1 - o0) as u64 + 1)) as i64;
            let r = bounds.rotation_deg.to_radians();
            let t = bounds.translate_px;
            let jitter = Similarity {
                rotation_rad: uni(rng, (-r, r)),
                scale: uni(rng, bounds.scale),
                tx: uni(rng, (-t, t)),
                ty: uni(rng, (-t, t)),
            };
            layers.push(LayerAugment { offset_us, jitter });
        }
        let a = SnowAugment {
            speed,
            flip,
            layers,
        };
        a.validate()?;
        Ok(a)
    }
}

/// Recipe bounds the augmentation is drawn within (uniform in each range).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AugmentBounds {
    pub speed: (f64, f64),
    pub flip_probability: f64,
    pub density: (u32, u32),
    /// Layer offsets into the recording, µs.
    pub offset_us: (i64, i64),
    /// Rotation jitter in `[-r, r]` degrees.
    pub rotation_deg: f64,
    pub scale: (f64, f64),
    /// Translation jitter in `[-t, t]` pixels, each axis.
    pub translate_px: f64,
}

impl Default for AugmentBounds {
    fn default() -> Self {
        Self {
            speed: (1.0, 1.0),
            flip_probability: 0.0,
            density: (1, 1),
            offset_us: (0, 0),
            rotation_deg: 0.0,
            scale: (1.0, 1.0),
            translate_px: 0.0,
        }
    }
}

impl AugmentBounds {
    pub fn validate(&self) -> Result<(), AugmentError> {
        let e = |key, value: String, reason| Err(AugmentError { key, value, reason });
        let (s0, s1) = self.speed;
        if !(s0 > 0.0 && s0 <= s1 && s1.is_finite()) {
            return e("speed", format!("[{s0}, {s1}]"), "needs 0 < min <= max");
        }
        if !(0.0..=1.0).contains(&self.flip_probability) {
            return e(
                "flip",
                self.flip_probability.to_string(),
                "probability must be in [0, 1]",
            );
        }
        let (d0, d1) = self.density;
        if d0 < 1 || d0 > d1 {
            return e("density", format!("[{d0}, {d1}]"), "needs 1 <= min <= max");
        }
        let (o0, o1) = self.offset_us;
        if o0 > o1 {
            return e("offset_us", format!("[{o0}, {o1}]"), "needs min <= max");
        }
        let (c0, c1) = self.scale;
        if !(c0 > 0.0 && c0 <= c1 && c1.is_finite()) {
            return e("scale", format!("[{c0}, {c1}]"), "needs 0 < min <= max");
        }
        if !(self.rotation_deg.is_finite() && self.translate_px.is_finite()) {
            return e(
                "rotation_deg",
                self.rotation_deg.to_string(),
                "must be finite",
            );
        }
        Ok(())
    }
}

/// The time map before rounding: `(t - o) / s` (add `T_seq` after rounding).
#[inline]
pub fn time_scale(t: i64, offset_us: i64, speed: f64) -> f64 {
    (t - offset_us) as f64 / speed
}

/// [`time_scale`] on real-valued times (to check that `s` then `1/s` is the identity).
#[inline]
pub fn time_scale_f(t: f64, offset_us: f64, speed: f64) -> f64 {
    (t - offset_us) / speed
}

/// `t' = T_seq + round_half_up((t - o) / s)`, rounding `floor(v + 0.5)` in f64.
#[inline]
pub fn time_map(t: i64, offset_us: i64, speed: f64, t_seq: i64) -> i64 {
    t_seq + floor_to_i64(time_scale(t, offset_us, speed) + 0.5)
}

/// `x.floor() as i64` exactly (saturating like `as`, NaN to 0), without the libm call
/// `floor` is on baseline x86-64: truncate, then step down when that went up.
#[inline(always)]
pub fn floor_to_i64(x: f64) -> i64 {
    let i = x as i64;
    i.saturating_sub((i as f64 > x) as i64)
}

/// Horizontal flip `x' = W_src - 1 - x` (for `x < W_src`).
#[inline]
pub fn flip_x(x: u16, src_width: u16) -> u16 {
    src_width - 1 - x
}

/// Map one batch of source events through layer `layer` of `aug` (time map, flip,
/// placement); events that leave the target are dropped. Works on batches of any size.
pub fn apply_layer(
    ev: &Events,
    src: SensorSize,
    target: SensorSize,
    aug: &SnowAugment,
    layer: usize,
    t_seq: i64,
) -> Events {
    let mut out = Events::new();
    place_into(
        ev,
        0..ev.len(),
        src,
        target,
        aug,
        layer,
        t_seq,
        Keep::All,
        &mut out,
    );
    out
}

/// Which of the placed events [`place_into`] appends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Keep {
    /// Every event that lands inside the target.
    All,
    /// All but the ON events (polarity 1), which are placed (and counted) but dropped.
    Off,
}

/// [`apply_layer`] on the events `ev[range]`, appended to `out` (no copy of the input
/// range, no intermediate batch), only the events `keep` selects. Returns how many events
/// land inside the target, appended or not (so that a caller's count of the events that
/// left the target stays the same whatever it keeps).
#[allow(clippy::too_many_arguments)]
pub fn place_into(
    ev: &Events,
    range: std::ops::Range<usize>,
    src: SensorSize,
    target: SensorSize,
    aug: &SnowAugment,
    layer: usize,
    t_seq: i64,
    keep: Keep,
    out: &mut Events,
) -> usize {
    let Some(l) = aug.layers.get(layer) else {
        return 0;
    };
    let h = placement(src, target, &l.jitter);
    out.reserve(range.len());
    let mut inside = 0;
    // `Keep::Off` drops exactly the ONs (polarity 1); anything else still reaches the
    // compositor's input checks.
    let all = keep == Keep::All;
    // A similarity placement (every placement `placement` builds) has the last row
    // (0, 0, 1) exactly, so `w` is exactly 1 and dividing by it changes nothing: the
    // affine loop skips the two divisions per event and gives the same pixels.
    // Many events share a source µs (a dense snowfall has tens per µs): the time map, a
    // division per call, is computed once per distinct source time.
    let mut map = LastTime::new(l.offset_us, aug.speed, t_seq);
    if placement::is_affine(&h) {
        for_each_placed(ev, range, src, aug.flip, |i, x, y| {
            if let Some((u, v)) = placement::place_affine(&h, x, y, target) {
                inside += 1;
                if all || ev.p[i] != 1 {
                    out.push(u, v, map.of(ev.t[i]), ev.p[i]);
                }
            }
        });
    } else {
        for_each_placed(ev, range, src, aug.flip, |i, x, y| {
            if let Some((u, v)) = place(&h, x, y, target) {
                inside += 1;
                if all || ev.p[i] != 1 {
                    out.push(u, v, map.of(ev.t[i]), ev.p[i]);
                }
            }
        });
    }
    inside
}

/// [`time_map`] with the last source time and its image remembered.
struct LastTime {
    offset_us: i64,
    speed: f64,
    t_seq: i64,
    last: Option<(i64, i64)>,
}

impl LastTime {
    fn new(offset_us: i64, speed: f64, t_seq: i64) -> Self {
        Self {
            offset_us,
            speed,
            t_seq,
            last: None,
        }
    }

    #[inline(always)]
    fn of(&mut self, t: i64) -> i64 {
        match self.last {
            Some((s, m)) if s == t => m,
            _ => {
                let m = time_map(t, self.offset_us, self.speed, self.t_seq);
                self.last = Some((t, m));
                m
            }
        }
    }
}

/// Call `f(i, x, y)` for every event of `ev` inside the source sensor, with its source
/// position after the optional flip.
#[inline(always)]
fn for_each_placed(
    ev: &Events,
    range: std::ops::Range<usize>,
    src: SensorSize,
    flip: bool,
    mut f: impl FnMut(usize, f64, f64),
) {
    for i in range {
        if ev.x[i] >= src.width || ev.y[i] >= src.height {
            continue;
        }
        let x = if flip {
            flip_x(ev.x[i], src.width)
        } else {
            ev.x[i]
        };
        f(i, x as f64, ev.y[i] as f64);
    }
}

/// All layers of `aug` applied to one source stream and merged in time order, ties by
/// (time, layer index, index in the source stream).
pub fn apply(
    ev: &Events,
    src: SensorSize,
    target: SensorSize,
    aug: &SnowAugment,
    t_seq: i64,
) -> Events {
    let layers: Vec<Events> = (0..aug.layers.len())
        .map(|i| apply_layer(ev, src, target, aug, i, t_seq))
        .collect();
    let refs: Vec<&Events> = layers.iter().collect();
    crate::events::kmerge(&refs)
}

#[cfg(test)]
mod floor_tests {
    use super::floor_to_i64;

    #[test]
    fn floor_to_i64_equals_floor_as_i64() {
        let mut v = vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            1.5,
            -1.5,
            2.5,
            -2.5,
            1e-300,
            -1e-300,
            4503599627370495.5,
            -4503599627370495.5,
            9.3e18,
            -9.3e18,
            9.223372036854775e18,
            -9.223372036854775e18,
            f64::MAX,
            f64::MIN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            0.49999999999999994,
            -0.49999999999999994,
        ];
        // A deterministic spread of magnitudes and fractions.
        let mut s = 0x9E37_79B9_7F4A_7C15u64;
        for _ in 0..200_000 {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            let mag = (s >> 40) as f64 / (1u64 << 24) as f64 * 2f64.powi((s % 64) as i32);
            v.push(if s & 1 == 0 { mag } else { -mag });
        }
        for x in v {
            assert_eq!(floor_to_i64(x), x.floor() as i64, "x = {x:e}");
        }
    }
}
