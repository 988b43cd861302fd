//! Read a sample's events through the io layer: EVSnow per-sample files
//! ([`crate::io::evsnow_h5`], `x, y, t, p, label` at the root) and DSEC-like sequence
//! files ([`crate::io::dsec::DsecEventFile`], windowed through `ms_to_idx`); any other
//! event format through [`crate::io::read_all`] (no labels).

use super::StatsError;
use crate::events::{Events, Micros};
use crate::io::detect::hdf5_kind;
use crate::io::dsec::DsecEventFile;
use crate::io::evsnow_h5::EvsnowH5Reader;
use crate::io::IoError;
use std::path::Path;

/// Largest number of events read for one sample or window (checked before allocating).
pub const MAX_EVENTS: u64 = 400_000_000;

/// Events with optional per-event labels (0 background, 1 snow).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LabelledEvents {
    pub events: Events,
    pub label: Option<Vec<u8>>,
}

fn io(e: IoError) -> StatsError {
    StatsError::Events(e)
}

fn check_len(path: &Path, n: u64) -> Result<(), StatsError> {
    if n > MAX_EVENTS {
        return Err(StatsError::format(
            path,
            format!("{n} events to read, more than the limit of {MAX_EVENTS}"),
        ));
    }
    Ok(())
}

/// A per-sample EVSnow file: `x, y, t, p` (and `label` if present) at the root.
pub fn read_sample_file(path: &Path) -> Result<LabelledEvents, StatsError> {
    let r = EvsnowH5Reader::open(path).map_err(io)?;
    check_len(path, r.len())?;
    let (events, label) = r.read_all().map_err(io)?;
    Ok(LabelledEvents { events, label })
}

/// The events of `[t0, t1)` (absolute µs) of a DSEC-like sequence file.
pub fn read_dsec_window(path: &Path, t0: Micros, t1: Micros) -> Result<LabelledEvents, StatsError> {
    let f = DsecEventFile::open(path).map_err(io)?;
    let r = f.window_range(t0, t1).map_err(io)?;
    check_len(path, r.end - r.start)?;
    let events = f.read_range(r.start, r.end).map_err(io)?;
    let label = f.read_labels(r.start, r.end).map_err(io)?;
    Ok(LabelledEvents { events, label })
}

/// Any event file: an EVSnow sample or a DSEC `events.h5` (with labels when present), or
/// any format `io::read_all` detects. Windowed to `[t0, t1)` when `window` is given.
pub fn read_any(
    path: &Path,
    window: Option<(Micros, Micros)>,
) -> Result<LabelledEvents, StatsError> {
    let is_h5 = crate::io::detect::is_hdf5_file(path).map_err(io)?;
    let mut le = if is_h5 {
        match hdf5_kind(path).map_err(io)? {
            "dsec" => {
                let f = DsecEventFile::open(path).map_err(io)?;
                let (t0, t1) = window.unwrap_or((
                    f.first_t().unwrap_or(Micros(0)),
                    f.last_t().map(|t| Micros(t.0 + 1)).unwrap_or(Micros(0)),
                ));
                drop(f);
                return read_dsec_window(path, t0, t1);
            }
            _ => read_sample_file(path)?,
        }
    } else {
        let (events, _) = crate::io::read_all(path, &Default::default()).map_err(io)?;
        LabelledEvents {
            events,
            label: None,
        }
    };
    if let Some((t0, t1)) = window {
        let r = le.events.window_range(t0, t1);
        le = LabelledEvents {
            events: le.events.slice(r.clone()),
            label: le.label.map(|l| l[r].to_vec()),
        };
    }
    Ok(le)
}
