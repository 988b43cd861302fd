//! Presence intervals, the contrast and overlap rules of Algorithm 2, and the streaming merge
//! (spec/compositing.md §4–§6).
//!
//! - [`presence`]: the occluded intervals `P(x, y)` and the coverage matte ([`covered_us`]).
//! - [`rules`]: occluded luminance, contrast rule, polarity, thinning uniforms.
//! - [`stream`]: [`Compositor`], the streaming operator (bounded look-ahead `max(w, m)`).
//! - [`composite`]: the in-memory entry point (the same operator fed in one batch).

mod merge;
mod prefetch;
pub mod presence;
pub mod rules;
pub mod stream;

pub use merge::BLOCK;
pub use presence::{coverage_matte, coverage_to_u16, covered_us, PresenceParams};
pub use rules::{thinning_uniform, Blend, Polarity, ThinningKey};
pub use stream::Compositor;

use crate::events::pages::advise_huge;
use crate::events::{Events, EventsError, Micros, SensorSize};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Errors of the compositor. Variants name the input, parameter or pixel concerned.
#[derive(Debug, Error, PartialEq)]
pub enum CompositeError {
    #[error("{what}: has {got} values, expected {expected} ({size} frame); give one value per pixel of the luminance image")]
    FrameSize {
        what: &'static str,
        size: SensorSize,
        expected: usize,
        got: usize,
    },
    #[error("{what}: value {value} at pixel ({x}, {y}) is outside [0, 1]")]
    FrameValue {
        what: &'static str,
        x: usize,
        y: usize,
        value: f64,
    },
    #[error("parameter `{key}` = {value}: {reason}")]
    Param {
        key: &'static str,
        value: String,
        reason: &'static str,
    },
    #[error("{stream} stream: {source}")]
    Stream {
        stream: &'static str,
        source: EventsError,
    },
    #[error("{stream} stream: events pushed after the stream was finished")]
    AfterFinish { stream: &'static str },
    #[error("snow stream: {held} events would be held at once, more than 4294967295 (feed the snow in batches no longer than that, or composite shorter streams)")]
    TooManyHeld { held: usize },
}

/// The image side the event rules need, per pixel of the target frame (row-major).
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub size: SensorSize,
    /// Hazy luminance `L_haze` in [0, 1].
    pub luminance: Vec<f64>,
    /// Snow brightness `b` in [0, 1].
    pub brightness: Vec<f64>,
    /// Keep probability `k` of haze thinning, in [0, 1] (needed when thinning is on).
    pub keep_probability: Option<Vec<f64>>,
}

impl Frame {
    /// A frame with the same brightness everywhere.
    pub fn uniform_brightness(size: SensorSize, luminance: Vec<f64>, b: f64) -> Self {
        Self {
            size,
            brightness: vec![b; size.pixels()],
            luminance,
            keep_probability: None,
        }
    }

    /// Check sizes and value ranges.
    pub fn validate(&self) -> Result<(), CompositeError> {
        let n = self.size.pixels();
        let mut planes = vec![
            ("luminance", &self.luminance),
            ("brightness", &self.brightness),
        ];
        if let Some(k) = &self.keep_probability {
            planes.push(("keep probability", k));
        }
        for (what, v) in planes {
            if v.len() != n {
                return Err(CompositeError::FrameSize {
                    what,
                    size: self.size,
                    expected: n,
                    got: v.len(),
                });
            }
            if let Some(i) = v.iter().position(|&a| !(0.0..=1.0).contains(&a)) {
                let w = self.size.width as usize;
                return Err(CompositeError::FrameValue {
                    what,
                    x: i % w,
                    y: i / w,
                    value: v[i],
                });
            }
        }
        Ok(())
    }
}

/// Parameters of the merge (§6), with the spec's defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CompositeParams {
    /// `C`, default 0.2.
    pub contrast: f64,
    /// `w`, default 500 µs.
    pub overlap_window_us: i64,
    /// `m`, default 10000 µs.
    pub max_occlusion_us: i64,
    /// Opacity, default 1.0 here (the §8 command's default; recipes default to 0.9).
    pub alpha: f64,
    pub blend: Blend,
    pub polarity: Polarity,
    /// `r`, 0 = off.
    pub refractory_us: i64,
    /// Haze thinning: the seeded stream of the sample (needs `Frame::keep_probability`).
    pub thinning: Option<ThinningKey>,
}

impl Default for CompositeParams {
    fn default() -> Self {
        Self {
            contrast: 0.2,
            overlap_window_us: 500,
            max_occlusion_us: 10_000,
            alpha: 1.0,
            blend: Blend::Over,
            polarity: Polarity::Recorded,
            refractory_us: 0,
            thinning: None,
        }
    }
}

impl CompositeParams {
    pub fn presence(&self) -> PresenceParams {
        PresenceParams {
            overlap_window: Micros(self.overlap_window_us),
            max_occlusion: Micros(self.max_occlusion_us),
        }
    }

    /// Check ranges: windows > 0, `C >= 0`, `alpha` in [0, 1], `r >= 0`.
    pub fn validate(&self) -> Result<(), CompositeError> {
        let bad = |key, value: String, reason| Err(CompositeError::Param { key, value, reason });
        if self.overlap_window_us <= 0 {
            return bad(
                "overlap_window_us",
                self.overlap_window_us.to_string(),
                "must be > 0 µs",
            );
        }
        if self.max_occlusion_us <= 0 {
            return bad(
                "max_occlusion_us",
                self.max_occlusion_us.to_string(),
                "must be > 0 µs",
            );
        }
        for (key, v) in [
            ("overlap_window_us", self.overlap_window_us),
            ("max_occlusion_us", self.max_occlusion_us),
        ] {
            if v > merge::MAX_WINDOW_US {
                return bad(key, v.to_string(), "must be at most 536870912 µs (2^29)");
            }
        }
        if !(self.contrast >= 0.0 && self.contrast.is_finite()) {
            return bad(
                "contrast",
                self.contrast.to_string(),
                "must be a finite number >= 0",
            );
        }
        if !(0.0..=1.0).contains(&self.alpha) {
            return bad("alpha", self.alpha.to_string(), "must be in [0, 1]");
        }
        if self.refractory_us < 0 {
            return bad(
                "refractory_us",
                self.refractory_us.to_string(),
                "must be >= 0 µs (0 = off)",
            );
        }
        Ok(())
    }
}

/// Kept and dropped events per source. `background_dropped` counts every dropped background
/// event (occluded or thinned, `background_thinned` of them by thinning only);
/// `snow_dropped` counts every dropped snow event (`snow_refractory` of them by the
/// refractory filter, the rest by the contrast rule).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Counts {
    pub background_kept: u64,
    pub background_dropped: u64,
    pub snow_kept: u64,
    pub snow_dropped: u64,
    pub snow_refractory: u64,
    pub background_thinned: u64,
}

/// Labels of output events.
pub const LABEL_BACKGROUND: u8 = 0;
pub const LABEL_SNOW: u8 = 1;

/// Merged output: events sorted by `t` (background first at equal `t`), their labels and
/// the counts.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Composited {
    pub events: Events,
    /// 0 background, 1 snow.
    pub labels: Vec<u8>,
    pub counts: Counts,
}

impl Composited {
    pub fn with_capacity(n: usize) -> Self {
        Self {
            events: Events::with_capacity(n),
            labels: Vec::with_capacity(n),
            counts: Counts::default(),
        }
    }

    pub fn len(&self) -> usize {
        self.labels.len()
    }

    pub fn is_empty(&self) -> bool {
        self.labels.is_empty()
    }

    /// Forget the events (keep the counts and the capacity).
    pub fn clear_events(&mut self) {
        self.events.clear();
        self.labels.clear();
    }
}

/// Composite whole streams in memory: `bg` and `snow` time-sorted, in the frame's sensor.
pub fn composite(
    bg: &Events,
    snow: &Events,
    frame: &Frame,
    params: &CompositeParams,
) -> Result<Composited, CompositeError> {
    let mut c = Compositor::new(frame, params, snow.len())?;
    let mut out = Composited::default();
    composite_into(&mut c, bg, snow, &mut out)?;
    Ok(out)
}

/// Outputs above this many events are written with non-temporal stores.
const STREAMING_STORES_ABOVE: usize = 1 << 22;

/// [`composite`] with a compositor and an output made once and reused: `c` is
/// [reset](Compositor::reset) and `out` cleared first, their buffers (and the memory
/// pages behind them) are kept. The result is the same as [`composite`]'s with the
/// compositor's frame and parameters.
pub fn composite_into(
    c: &mut Compositor,
    bg: &Events,
    snow: &Events,
    out: &mut Composited,
) -> Result<(), CompositeError> {
    composite_measured(c, bg, snow, out, None).map(|_| ())
}

/// [`composite`], and the coverage of exposure `[t0, t1]` ([`covered_us`] of `snow`) from
/// the same pass of presence pairing: the matte and the event rules of a sample share it.
/// `snow` must hold every snow event within `max(w, m)` before `t0` and after `t1`
/// (the pipeline's sample range does), so the result equals [`covered_us`]'s.
pub fn composite_with_coverage(
    bg: &Events,
    snow: &Events,
    frame: &Frame,
    params: &CompositeParams,
    exposure: (Micros, Micros),
) -> Result<(Composited, Vec<u32>), CompositeError> {
    let mut c = Compositor::new(frame, params, snow.len())?;
    let mut out = Composited::default();
    let covered = composite_measured(&mut c, bg, snow, &mut out, Some(exposure))?;
    Ok((out, covered.unwrap_or_default()))
}

fn composite_measured(
    c: &mut Compositor,
    bg: &Events,
    snow: &Events,
    out: &mut Composited,
    exposure: Option<(Micros, Micros)>,
) -> Result<Option<Vec<u32>>, CompositeError> {
    c.reset();
    out.clear_events();
    out.counts = Counts::default();
    let n = bg.len() + snow.len();
    let reused = out.events.t.capacity() >= n;
    let ev = &mut out.events;
    ev.x.reserve(n);
    ev.y.reserve(n);
    ev.t.reserve(n);
    ev.p.reserve(n);
    out.labels.reserve(n);
    if !reused {
        advise_huge(&ev.x);
        advise_huge(&ev.y);
        advise_huge(&ev.t);
        advise_huge(&ev.p);
        advise_huge(&out.labels);
    }
    // A large output (> 4 M events, 56 MB) into pages already there is written past the
    // caches. Fresh pages are not: the kernel zeroes them through the cache on the first
    // touch, and streaming the stores then measured slower.
    c.set_streaming_stores(reused && n > STREAMING_STORES_ABOVE);
    if let Some((t0, t1)) = exposure {
        c.measure_coverage(t0, t1);
    }
    c.push_snow(snow)?;
    c.finish_snow();
    c.run_background(bg, true, out)?;
    c.finish(out);
    Ok(c.take_coverage())
}
