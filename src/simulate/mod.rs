//! Simulators: the event-camera model ([`camera`]), the snowfall recorder ([`snow`]) and
//! (by the scene engineer) the driving-scene generator. All randomness comes from seeds
//! passed in; sub-seeds are derived with [`sub_seed`].

pub mod camera;
pub mod scene;
pub mod snow;

pub use camera::{CameraParams, EventCamera};
pub use snow::{simulate_snow, simulate_snow_to_events, SnowParams, SnowSummary};

use crate::events::Micros;
use sha2::{Digest, Sha256};
use thiserror::Error;

/// Errors of the simulators. Parameter errors name the CLI flag (or recipe key) and say
/// what a valid value looks like.
#[derive(Debug, Error)]
pub enum SimError {
    #[error("{flag}: invalid value {value}: {reason}")]
    InvalidParam {
        flag: &'static str,
        value: String,
        reason: String,
    },
    #[error("log frame has {got} values, the sensor has {expected} pixels")]
    FrameSize { expected: usize, got: usize },
    #[error("pixel index {index} is outside the sensor ({pixels} pixels)")]
    PixelIndex { index: usize, pixels: usize },
    #[error("frame time {t} is not after the previous frame time {prev}")]
    TimeNotIncreasing { prev: Micros, t: Micros },
    #[error(transparent)]
    Io(#[from] crate::io::IoError),
    #[error("frame time {t} is more than {max} after the previous frame ({prev}); feed frames closer together")]
    FrameGap {
        prev: Micros,
        t: Micros,
        max: Micros,
    },
    #[error("{0}")]
    Sink(String),
}

impl SimError {
    /// An invalid parameter: `flag` names it, `reason` says what is allowed.
    pub fn invalid(flag: &'static str, value: impl std::fmt::Display, reason: &str) -> Self {
        SimError::InvalidParam {
            flag,
            value: value.to_string(),
            reason: reason.to_string(),
        }
    }
}

/// A sub-seed derived from `seed` and a path of names: the first 8 bytes (little-endian)
/// of SHA-256 over the seed's little-endian bytes and each name followed by a 0 byte.
pub fn sub_seed(seed: u64, names: &[&str]) -> u64 {
    let mut h = Sha256::new();
    h.update(seed.to_le_bytes());
    for n in names {
        h.update(n.as_bytes());
        h.update([0u8]);
    }
    let d = h.finalize();
    let mut b = [0u8; 8];
    b.copy_from_slice(&d[..8]);
    u64::from_le_bytes(b)
}
