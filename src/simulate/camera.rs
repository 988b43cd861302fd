//! The event-camera model shared by the snowfall and driving-scene simulators.
//!
//! Feed it log-intensity frames at increasing timestamps ([`EventCamera::step`], or
//! [`EventCamera::step_pixels`] when only some pixels changed). Per pixel it keeps a
//! reference log level; whenever the signal, linearly interpolated between the previous and
//! the current frame, crosses `reference ± threshold`, it emits one event at the crossing
//! time (rounded up to whole µs) and moves the reference by one threshold. Thresholds carry
//! a per-pixel mismatch drawn once from the seed. A crossing less than `refractory` after
//! the pixel's previous event is not reported (the reference still moves). Background
//! activity (Poisson, per pixel) and a few hot pixels are added from a seeded stream per
//! frame. The output of a step is sorted by (t, pixel index, polarity); steps cover
//! `(t_prev, t]`, so
//! the concatenation of steps is time-sorted.

use super::{sub_seed, SimError};
use crate::events::{Events, Micros, SensorSize};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, Poisson};
use serde::{Deserialize, Serialize};

/// Smallest per-pixel threshold after mismatch (log units).
pub const MIN_THRESHOLD: f32 = 0.01;

/// Parameters of the event-camera model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraParams {
    /// ON contrast threshold in log intensity.
    pub contrast_on: f32,
    /// OFF contrast threshold in log intensity (positive number).
    pub contrast_off: f32,
    /// Standard deviation of the per-pixel threshold mismatch (absolute, log units).
    pub mismatch_sigma: f32,
    /// Refractory period after an event at the same pixel.
    pub refractory: Micros,
    /// Background-activity noise rate per pixel, in Hz.
    pub background_rate_hz: f64,
    /// Number of hot pixels.
    pub hot_pixels: u32,
    /// Event rate of each hot pixel, in Hz.
    pub hot_pixel_rate_hz: f64,
    /// `eps` of `ln(I + eps)` in [`EventCamera::log_intensity`].
    pub log_eps: f32,
}

impl Default for CameraParams {
    fn default() -> Self {
        Self {
            contrast_on: 0.2,
            contrast_off: 0.2,
            mismatch_sigma: 0.03,
            refractory: Micros(200),
            background_rate_hz: 0.1,
            hot_pixels: 4,
            hot_pixel_rate_hz: 200.0,
            log_eps: 1e-3,
        }
    }
}

impl CameraParams {
    /// Check every value; errors name the CLI flag of the offending value.
    pub fn validate(&self) -> Result<(), SimError> {
        let pos = |flag: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(SimError::invalid(flag, v, "must be a finite number > 0"))
            }
        };
        let nonneg = |flag: &'static str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(SimError::invalid(flag, v, "must be a finite number >= 0"))
            }
        };
        pos("--contrast-on", self.contrast_on as f64)?;
        pos("--contrast-off", self.contrast_off as f64)?;
        nonneg("--mismatch-sigma", self.mismatch_sigma as f64)?;
        nonneg("--refractory-us", self.refractory.0 as f64)?;
        nonneg("--background-rate-hz", self.background_rate_hz)?;
        nonneg("--hot-pixel-rate-hz", self.hot_pixel_rate_hz)?;
        pos("--log-eps", self.log_eps as f64)?;
        Ok(())
    }
}

/// A simulated event camera. Deterministic given its seed and inputs.
pub struct EventCamera {
    size: SensorSize,
    params: CameraParams,
    noise_seed: u64,
    px: Vec<Pixel>,
    hot: Vec<u32>,
    prev_t: Option<Micros>,
    frame_index: u64,
    all_pixels: Vec<u32>,
    /// Events of the current step as `(t - t_prev) << 33 | pixel << 1 | p`.
    scratch: Vec<u64>,
}

/// State of one pixel, kept together for cache locality.
#[derive(Debug, Clone, Copy)]
struct Pixel {
    reference: f32,
    prev: f32,
    thr_on: f32,
    thr_off: f32,
    last_event: i64,
}

/// Longest time between two frames (the step's events are sorted on 31-bit offsets).
pub const MAX_FRAME_GAP: Micros = Micros((1 << 31) - 1);

impl EventCamera {
    /// A camera of `size` pixels; thresholds, hot pixels and noise come from `rng_seed`.
    pub fn new(size: SensorSize, params: CameraParams, rng_seed: u64) -> Result<Self, SimError> {
        params.validate()?;
        if size.width == 0 || size.height == 0 {
            return Err(SimError::invalid(
                "--width/--height",
                size,
                "the sensor needs at least one pixel",
            ));
        }
        let n = size.pixels();
        let mut rng = ChaCha8Rng::seed_from_u64(sub_seed(rng_seed, &["camera", "mismatch"]));
        let thr_on = draw_thresholds(&mut rng, n, params.contrast_on, params.mismatch_sigma)?;
        let thr_off = draw_thresholds(&mut rng, n, params.contrast_off, params.mismatch_sigma)?;
        let hot = draw_hot_pixels(rng_seed, n, params.hot_pixels);
        Ok(Self {
            size,
            params,
            noise_seed: sub_seed(rng_seed, &["camera", "noise"]),
            px: thr_on
                .into_iter()
                .zip(thr_off)
                .map(|(thr_on, thr_off)| Pixel {
                    reference: 0.0,
                    prev: 0.0,
                    thr_on,
                    thr_off,
                    last_event: i64::MIN / 2,
                })
                .collect(),
            hot,
            prev_t: None,
            frame_index: 0,
            all_pixels: Vec::new(),
            scratch: Vec::new(),
        })
    }

    pub fn size(&self) -> SensorSize {
        self.size
    }

    pub fn params(&self) -> &CameraParams {
        &self.params
    }

    /// Indices (row-major) of the hot pixels.
    pub fn hot_pixels(&self) -> &[u32] {
        &self.hot
    }

    /// Time of the last frame fed in, if any.
    pub fn last_time(&self) -> Option<Micros> {
        self.prev_t
    }

    /// `out[i] = ln(linear[i] + log_eps)`: the log frame the camera expects.
    pub fn log_intensity(&self, linear: &[f32], out: &mut [f32]) {
        let eps = self.params.log_eps;
        for (o, &v) in out.iter_mut().zip(linear) {
            *o = (v.max(0.0) + eps).ln();
        }
    }

    /// Feed a full log-intensity frame (row-major, `width * height`) taken at `t`. The
    /// first frame only sets the reference levels; later frames append the events of
    /// `(t_prev, t]` to `out`, sorted by (t, pixel index, polarity).
    pub fn step(&mut self, t: Micros, log_frame: &[f32], out: &mut Events) -> Result<(), SimError> {
        let n = self.size.pixels() as u32;
        let mut all = std::mem::take(&mut self.all_pixels);
        if all.len() != n as usize {
            all = (0..n).collect();
        }
        let r = self.step_pixels(t, log_frame, &all, out);
        self.all_pixels = all;
        r
    }

    /// Like [`EventCamera::step`], but only the pixels listed in `changed` (row-major
    /// indices, each at most once) may differ from the previous frame; the others are
    /// skipped. The first frame must be fed with [`EventCamera::step`].
    pub fn step_pixels(
        &mut self,
        t: Micros,
        log_frame: &[f32],
        changed: &[u32],
        out: &mut Events,
    ) -> Result<(), SimError> {
        if log_frame.len() != self.size.pixels() {
            return Err(SimError::FrameSize {
                expected: self.size.pixels(),
                got: log_frame.len(),
            });
        }
        let Some(t_prev) = self.prev_t else {
            for (px, &l) in self.px.iter_mut().zip(log_frame) {
                px.reference = l;
                px.prev = l;
            }
            self.prev_t = Some(t);
            return Ok(());
        };
        if t <= t_prev {
            return Err(SimError::TimeNotIncreasing { prev: t_prev, t });
        }
        if t - t_prev > MAX_FRAME_GAP {
            return Err(SimError::FrameGap {
                prev: t_prev,
                t,
                max: MAX_FRAME_GAP,
            });
        }
        self.scratch.clear();
        for &i in changed {
            let i = i as usize;
            if i >= log_frame.len() {
                return Err(SimError::PixelIndex {
                    index: i,
                    pixels: log_frame.len(),
                });
            }
            self.pixel_crossings(i, t_prev, t, log_frame[i]);
        }
        self.frame_index += 1;
        self.add_noise(t_prev, t);
        self.scratch.sort_unstable();
        let w = self.size.width as u32;
        for &key in &self.scratch {
            let pix = ((key >> 1) & 0xffff_ffff) as u32;
            let te = t_prev.0 + (key >> 33) as i64;
            out.push((pix % w) as u16, (pix / w) as u16, te, (key & 1) as u8);
        }
        self.prev_t = Some(t);
        Ok(())
    }

    /// Threshold crossings of pixel `i` between the previous level and `l`.
    #[inline]
    fn pixel_crossings(&mut self, i: usize, t_prev: Micros, t: Micros, l: f32) {
        let px = &mut self.px[i];
        let r = px.reference;
        let prev = px.prev;
        px.prev = l;
        let d = l - r;
        let (thr, sign, p) = if d >= px.thr_on {
            (px.thr_on, 1.0f32, 1u64)
        } else if -d >= px.thr_off {
            (px.thr_off, -1.0f32, 0u64)
        } else {
            return;
        };
        let count = ((d * sign) / thr).floor() as u32;
        let dt = (t.0 - t_prev.0) as f64;
        let span = (l - prev) as f64;
        let refractory = self.params.refractory.0;
        for k in 1..=count {
            let level = r + sign * thr * k as f32;
            let frac = if span != 0.0 {
                ((level - prev) as f64 / span).clamp(0.0, 1.0)
            } else {
                1.0
            };
            let te = (t_prev.0 + (frac * dt).ceil() as i64).clamp(t_prev.0 + 1, t.0);
            if te - px.last_event >= refractory {
                px.last_event = te;
                self.scratch
                    .push(((te - t_prev.0) as u64) << 33 | (i as u64) << 1 | p);
            }
        }
        px.reference = r + sign * thr * count as f32;
    }

    /// Background activity and hot pixels of `(t_prev, t]`, from this frame's own stream.
    fn add_noise(&mut self, t_prev: Micros, t: Micros) {
        let dt_s = (t.0 - t_prev.0) as f64 * 1e-6;
        let mut rng = ChaCha8Rng::seed_from_u64(self.noise_seed);
        rng.set_stream(self.frame_index);
        let n = self.size.pixels() as u32;
        let ba = poisson(&mut rng, self.params.background_rate_hz * n as f64 * dt_s);
        for _ in 0..ba {
            let pix = rng.random_range(0..n);
            let te = rng.random_range(t_prev.0 + 1..=t.0);
            let p = rng.random_range(0..2u8);
            self.push_noise(t_prev, te, pix, p);
        }
        for h in 0..self.hot.len() {
            let pix = self.hot[h];
            let k = poisson(&mut rng, self.params.hot_pixel_rate_hz * dt_s);
            for _ in 0..k {
                let te = rng.random_range(t_prev.0 + 1..=t.0);
                let p = rng.random_range(0..2u8);
                self.push_noise(t_prev, te, pix, p);
            }
        }
    }

    fn push_noise(&mut self, t_prev: Micros, te: i64, pix: u32, p: u8) {
        let last = &mut self.px[pix as usize].last_event;
        if (te - *last).abs() >= self.params.refractory.0 {
            *last = (*last).max(te);
            let key = ((te - t_prev.0) as u64) << 33 | (pix as u64) << 1 | p as u64;
            self.scratch.push(key);
        }
    }
}

fn poisson(rng: &mut ChaCha8Rng, lambda: f64) -> u64 {
    if lambda <= 0.0 || !lambda.is_finite() {
        return 0;
    }
    match Poisson::new(lambda) {
        Ok(d) => d.sample(rng) as u64,
        Err(_) => 0,
    }
}

fn draw_thresholds(
    rng: &mut ChaCha8Rng,
    n: usize,
    mean: f32,
    sigma: f32,
) -> Result<Vec<f32>, SimError> {
    if sigma == 0.0 {
        return Ok(vec![mean.max(MIN_THRESHOLD); n]);
    }
    let normal = Normal::new(mean, sigma)
        .map_err(|_| SimError::invalid("--mismatch-sigma", sigma, "must be finite and >= 0"))?;
    Ok((0..n)
        .map(|_| normal.sample(rng).max(MIN_THRESHOLD))
        .collect())
}

fn draw_hot_pixels(seed: u64, n: usize, count: u32) -> Vec<u32> {
    let mut rng = ChaCha8Rng::seed_from_u64(sub_seed(seed, &["camera", "hot"]));
    let count = (count as usize).min(n);
    let mut hot = std::collections::BTreeSet::new();
    while hot.len() < count {
        hot.insert(rng.random_range(0..n as u32));
    }
    hot.into_iter().collect()
}

#[cfg(test)]
#[path = "camera_tests.rs"]
mod tests;
