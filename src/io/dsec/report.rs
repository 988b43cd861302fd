//! What `snowkey inspect` reports about an event file or a DSEC sequence folder.

use super::reader::{grow_to_fit, DsecEventFile, DsecSummary, DSEC_SENSOR};
use super::sequence::DsecSequence;
use crate::events::SensorSize;
use crate::io::evsnow_h5::EvsnowH5Reader;
use crate::io::{EventSource, IoError};
use serde::Serialize;
use std::path::Path;

/// Summary of one event stream (and, for a folder, of its sequence).
#[derive(Debug, Clone, Serialize)]
pub struct InspectReport {
    pub path: String,
    /// `dsec` (events.h5), `dsec-sequence`, `evsnow` (per-sample h5), or another codec.
    pub format: String,
    pub events: u64,
    /// Absolute µs of the first and last event (`null` when empty).
    pub t_first: Option<i64>,
    pub t_last: Option<i64>,
    pub duration_us: i64,
    /// Events per second over `[t_first, t_last]` (`null` when the duration is 0).
    pub rate_hz: Option<f64>,
    pub width: u16,
    pub height: u16,
    /// Where the size comes from: `file`, `default` (DSEC's 640 x 480) or `data` (the
    /// events exceed the default and the size was grown to hold them).
    pub size_source: String,
    pub on: u64,
    pub off: u64,
    /// ON / (ON + OFF), `null` when empty.
    pub on_fraction: Option<f64>,
    pub max_x: Option<u16>,
    pub max_y: Option<u16>,
    pub sum_x: u64,
    pub sum_y: u64,
    pub sum_p: u64,
    pub sum_t_abs: i128,
    /// DSEC `t_offset` (µs).
    pub t_offset: Option<i64>,
    /// Storage dtypes of x, y, t, p.
    pub dtypes: Option<[String; 4]>,
    pub sequence: Option<SequenceReport>,
}

/// Frames and side files of a DSEC sequence folder.
#[derive(Debug, Clone, Serialize)]
pub struct SequenceReport {
    pub name: String,
    pub frames: usize,
    pub frame_t_first: Option<i64>,
    pub frame_t_last: Option<i64>,
    /// Exposure windows `[start_us, end_us]`, one per frame.
    pub exposures: Vec<[i64; 2]>,
    pub exposure_us_min: Option<i64>,
    pub exposure_us_max: Option<i64>,
    pub exposure_us_mean: Option<f64>,
    pub disparity_maps: usize,
    pub rectify_map: Option<String>,
    pub calibration: Option<String>,
}

impl InspectReport {
    fn from_summary(path: &Path, format: &str, s: &DsecSummary, base: Option<SensorSize>) -> Self {
        let (t_first, t_last) = (s.t_first, s.t_last);
        let duration_us = match (t_first, t_last) {
            (Some(a), Some(b)) => b - a,
            _ => 0,
        };
        let size0 = base.unwrap_or(DSEC_SENSOR);
        let size = grow_to_fit(size0, s.max_x, s.max_y);
        let size_source = if size != size0 {
            "data"
        } else if base.is_some() {
            "file"
        } else {
            "default"
        };
        Self {
            path: path.display().to_string(),
            format: format.to_string(),
            events: s.events,
            t_first,
            t_last,
            duration_us,
            rate_hz: (duration_us > 0).then(|| s.events as f64 / (duration_us as f64 * 1e-6)),
            width: size.width,
            height: size.height,
            size_source: size_source.to_string(),
            on: s.on,
            off: s.off,
            on_fraction: (s.events > 0).then(|| s.on as f64 / s.events as f64),
            max_x: s.max_x,
            max_y: s.max_y,
            sum_x: s.sum_x,
            sum_y: s.sum_y,
            sum_p: s.on,
            sum_t_abs: s.sum_t,
            t_offset: None,
            dtypes: None,
            sequence: None,
        }
    }
}

/// Summarise any [`EventSource`] by streaming it (bounded memory). `base` is the size the
/// source declares, if any.
pub fn summarize_source(src: &mut dyn EventSource) -> Result<DsecSummary, IoError> {
    src.summarize_rest()
}

/// Report on a DSEC `events.h5`.
pub fn inspect_dsec_file(path: &Path) -> Result<InspectReport, IoError> {
    let f = DsecEventFile::open(path)?;
    let s = f.scan()?;
    let mut r = InspectReport::from_summary(path, "dsec", &s, None);
    r.t_offset = Some(f.t_offset());
    r.dtypes = Some(f.dtypes().map(String::from));
    Ok(r)
}

/// Report on an EVSnow per-sample file.
pub fn inspect_evsnow_file(path: &Path) -> Result<InspectReport, IoError> {
    let mut f = EvsnowH5Reader::open(path)?;
    let s = summarize_source(&mut f)?;
    Ok(InspectReport::from_summary(path, "evsnow", &s, None))
}

/// Report on a stream from another codec (e.g. `io::open_events`).
pub fn inspect_source(
    path: &Path,
    format: &str,
    src: &mut dyn EventSource,
) -> Result<InspectReport, IoError> {
    let s = summarize_source(src)?;
    Ok(InspectReport::from_summary(
        path,
        format,
        &s,
        src.sensor_size(),
    ))
}

/// Report on a DSEC sequence folder: its events file plus frames and exposures.
pub fn inspect_sequence(root: &Path) -> Result<InspectReport, IoError> {
    let seq = DsecSequence::open(root)?;
    let mut r = inspect_dsec_file(&seq.events_path)?;
    r.path = root.display().to_string();
    r.format = "dsec-sequence".into();
    let lens: Vec<i64> = seq.exposures.iter().map(|e| (e.end - e.start).0).collect();
    let rel = |p: &Path| p.strip_prefix(root).unwrap_or(p).display().to_string();
    r.sequence = Some(SequenceReport {
        name: seq.name.clone(),
        frames: seq.frames.len().max(seq.frame_timestamps.len()),
        frame_t_first: seq.frame_timestamps.first().map(|t| t.0),
        frame_t_last: seq.frame_timestamps.last().map(|t| t.0),
        exposures: seq.exposures.iter().map(|e| [e.start.0, e.end.0]).collect(),
        exposure_us_min: lens.iter().copied().min(),
        exposure_us_max: lens.iter().copied().max(),
        exposure_us_mean: (!lens.is_empty())
            .then(|| lens.iter().sum::<i64>() as f64 / lens.len() as f64),
        disparity_maps: seq.disparity_event.len().max(seq.disparity_image.len()),
        rectify_map: seq.rectify_map_path.as_deref().map(rel),
        calibration: seq.calibration_path.as_deref().map(rel),
    });
    Ok(r)
}
