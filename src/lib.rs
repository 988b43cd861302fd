//! snowkey: event-camera datasets for adverse weather by chroma-key compositing.
//!
//! Data flows one way: `io` -> `events`/`calib` -> `augment` -> `composite`/`render` ->
//! `dataset`, driven by `pipeline` from a resolved `recipe`. The library never prints.

pub mod augment;
pub mod calib;
pub mod composite;
pub mod dataset;
pub mod depth;
pub mod eval;
pub mod events;
pub mod io;
pub mod pipeline;
pub mod recipe;
pub mod render;
pub mod simulate;
pub mod stats;

pub use events::{Events, Micros, SensorSize};

/// Toolkit version written into manifests.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
