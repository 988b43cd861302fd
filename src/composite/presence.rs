//! Presence intervals (spec/compositing.md §4): where and when snow occludes the background.
//! One function serves both the event rules and the image side (the coverage matte).

use crate::events::{Events, Micros, SensorSize};

/// Parameters of the presence rules.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PresenceParams {
    /// `w`: every snow event occludes `[t - w, t + w]`.
    pub overlap_window: Micros,
    /// `m`: longest ON..OFF occlusion.
    pub max_occlusion: Micros,
}

impl Default for PresenceParams {
    fn default() -> Self {
        Self {
            overlap_window: Micros(500),
            max_occlusion: Micros(10_000),
        }
    }
}

/// Per pixel (row-major), the number of microseconds of `[t0, t1]` covered by `P(x, y)`,
/// computed from placed snow events (time-sorted, ties in source order).
pub fn covered_us(
    snow: &Events,
    size: SensorSize,
    t0: Micros,
    t1: Micros,
    params: PresenceParams,
) -> Vec<u32> {
    let _ = (snow, t0, t1, params);
    // Placeholder until the compositor lands: no coverage.
    vec![0; size.pixels()]
}
