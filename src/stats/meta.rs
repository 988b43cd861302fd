//! The fields of `meta/<name>.json` that statistics use. Parsing is lenient: a dataset made
//! elsewhere may lack any of them (they are then `None`); a field of the wrong type is an
//! error naming the file and key.

use super::StatsError;
use crate::events::Micros;
use serde_json::Value;
use std::path::Path;

/// Sample metadata relevant to statistics.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SampleMeta {
    pub window: Option<(Micros, Micros)>,
    pub haze_a: Option<f64>,
    pub haze_beta: Option<f64>,
    pub snow_speed: Option<f64>,
    pub snow_density: Option<f64>,
    pub lighting: Option<String>,
    pub background_kept: Option<u64>,
    pub background_dropped: Option<u64>,
    pub snow_kept: Option<u64>,
    pub snow_dropped: Option<u64>,
    pub occluded_fraction: Option<f64>,
    /// Compositor contrast threshold (`composite.contrast`).
    pub contrast: Option<f64>,
    /// `lighting_basis`: how the sample's lighting was decided (snowkey's own datasets).
    pub lighting_basis: Option<super::lighting::LightingBasis>,
}

fn get<'a>(v: &'a Value, key: &str) -> Option<&'a Value> {
    key.split('.')
        .try_fold(v, |v, k| v.get(k))
        .filter(|v| !v.is_null())
}

fn num(v: &Value, key: &str, path: &Path) -> Result<Option<f64>, StatsError> {
    match get(v, key) {
        None => Ok(None),
        Some(Value::Number(n)) => Ok(n.as_f64()),
        Some(Value::Bool(b)) => Ok(Some(if *b { 1.0 } else { 0.0 })),
        Some(o) => Err(StatsError::meta(
            path,
            key,
            format!("expected a number, found {o}"),
        )),
    }
}

fn count(v: &Value, key: &str, path: &Path) -> Result<Option<u64>, StatsError> {
    match get(v, key) {
        None => Ok(None),
        Some(x) => x.as_u64().map(Some).ok_or_else(|| {
            StatsError::meta(
                path,
                key,
                format!("expected a non-negative integer, found {x}"),
            )
        }),
    }
}

fn int(v: &Value, key: &str, path: &Path) -> Result<Option<i64>, StatsError> {
    match get(v, key) {
        None => Ok(None),
        Some(x) => x.as_i64().map(Some).ok_or_else(|| {
            StatsError::meta(path, key, format!("expected an integer (µs), found {x}"))
        }),
    }
}

impl SampleMeta {
    /// Read and parse a meta JSON file.
    pub fn read(path: &Path) -> Result<Self, StatsError> {
        let text = std::fs::read_to_string(path).map_err(|e| StatsError::io(path, e))?;
        let v: Value = serde_json::from_str(&text)
            .map_err(|e| StatsError::meta(path, "(file)", format!("not valid JSON: {e}")))?;
        Self::from_value(&v, path)
    }

    /// Parse an already-loaded meta value (`path` names it in errors).
    pub fn from_value(v: &Value, path: &Path) -> Result<Self, StatsError> {
        let window = match (int(v, "window.t0", path)?, int(v, "window.t1", path)?) {
            (Some(a), Some(b)) if b >= a => Some((Micros(a), Micros(b))),
            (Some(a), Some(b)) => {
                return Err(StatsError::meta(
                    path,
                    "window",
                    format!("t1 {b} is before t0 {a}"),
                ))
            }
            _ => None,
        };
        let lighting = match get(v, "lighting") {
            None => None,
            Some(Value::String(s)) => Some(s.clone()),
            Some(o) => {
                return Err(StatsError::meta(
                    path,
                    "lighting",
                    format!("expected a string, found {o}"),
                ))
            }
        };
        Ok(SampleMeta {
            window,
            haze_a: num(v, "haze.A", path)?,
            haze_beta: num(v, "haze.beta", path)?,
            snow_speed: num(v, "snow.speed", path)?,
            snow_density: num(v, "snow.density", path)?,
            lighting,
            background_kept: count(v, "counts.background_kept", path)?,
            background_dropped: count(v, "counts.background_dropped", path)?,
            snow_kept: count(v, "counts.snow_kept", path)?,
            snow_dropped: count(v, "counts.snow_dropped", path)?,
            occluded_fraction: num(v, "occluded_fraction", path)?,
            contrast: num(v, "composite.contrast", path)?,
            lighting_basis: super::lighting::LightingBasis::from_meta(v, path)?,
        })
    }
}
