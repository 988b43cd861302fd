//! Read a sample's events from HDF5: EVSnow per-sample files (`x, y, t, p, label` at the
//! root) and DSEC-like sequence files (`events/{x,y,t,p[,label]}`, `ms_to_idx`,
//! `t_offset`), windowed through `ms_to_idx`.

use super::StatsError;
use crate::events::{Events, Micros};
use std::path::Path;

/// Largest number of events read for one sample or window (checked before allocating).
pub const MAX_EVENTS: usize = 400_000_000;

/// Events with optional per-event labels (0 background, 1 snow).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LabelledEvents {
    pub events: Events,
    pub label: Option<Vec<u8>>,
}

fn h5err(path: &Path, object: &str, e: impl std::fmt::Display) -> StatsError {
    StatsError::Hdf5 {
        path: path.to_path_buf(),
        object: object.to_string(),
        message: e.to_string(),
    }
}

fn read_range<T: hdf5::H5Type + Clone>(
    f: &hdf5::File,
    path: &Path,
    name: &str,
    range: std::ops::Range<usize>,
) -> Result<Vec<T>, StatsError> {
    let ds = f.dataset(name).map_err(|e| h5err(path, name, e))?;
    let n = ds.size();
    if range.end > n {
        return Err(h5err(
            path,
            name,
            format!("has {n} values, {} expected", range.end),
        ));
    }
    ds.read_slice_1d::<T, _>(range)
        .map(|a| a.into_raw_vec_and_offset().0)
        .map_err(|e| h5err(path, name, e))
}

fn read_group(
    f: &hdf5::File,
    path: &Path,
    prefix: &str,
    range: std::ops::Range<usize>,
    t_offset: i64,
) -> Result<LabelledEvents, StatsError> {
    let x = read_range::<u16>(f, path, &format!("{prefix}x"), range.clone())?;
    let y = read_range::<u16>(f, path, &format!("{prefix}y"), range.clone())?;
    let mut t = read_range::<i64>(f, path, &format!("{prefix}t"), range.clone())?;
    let p = read_range::<u8>(f, path, &format!("{prefix}p"), range.clone())?;
    if t_offset != 0 {
        t.iter_mut().for_each(|v| *v = v.saturating_add(t_offset));
    }
    let label_name = format!("{prefix}label");
    let label = if f.link_exists(&label_name) {
        Some(read_range::<u8>(f, path, &label_name, range)?)
    } else {
        None
    };
    let events = Events::from_arrays(x, y, t, p).map_err(|e| h5err(path, prefix, e))?;
    if let Some(i) = events.p.iter().position(|&v| v > 1) {
        return Err(h5err(
            path,
            &format!("{prefix}p"),
            format!(
                "event {i} has polarity {} (only 0 and 1 are allowed)",
                events.p[i]
            ),
        ));
    }
    Ok(LabelledEvents { events, label })
}

fn dataset_len(f: &hdf5::File, path: &Path, name: &str) -> Result<usize, StatsError> {
    let n = f.dataset(name).map_err(|e| h5err(path, name, e))?.size();
    if n > MAX_EVENTS {
        return Err(h5err(
            path,
            name,
            format!("holds {n} events, more than the limit of {MAX_EVENTS}"),
        ));
    }
    Ok(n)
}

fn open(path: &Path) -> Result<hdf5::File, StatsError> {
    hdf5::File::open(path).map_err(|e| h5err(path, "/", e))
}

/// A per-sample EVSnow file: `x, y, t, p` (and `label` if present) at the root.
pub fn read_sample_file(path: &Path) -> Result<LabelledEvents, StatsError> {
    let f = open(path)?;
    let n = dataset_len(&f, path, "x")?;
    read_group(&f, path, "", 0..n, 0)
}

/// The events of `[t0, t1)` (absolute µs) of a DSEC-like sequence file.
pub fn read_dsec_window(path: &Path, t0: Micros, t1: Micros) -> Result<LabelledEvents, StatsError> {
    let f = open(path)?;
    let n = dataset_len(&f, path, "events/t")?;
    let t_offset = if f.link_exists("t_offset") {
        let ds = f
            .dataset("t_offset")
            .map_err(|e| h5err(path, "t_offset", e))?;
        let v = ds
            .read_raw::<i64>()
            .map_err(|e| h5err(path, "t_offset", e))?;
        v.first().copied().unwrap_or(0)
    } else {
        0
    };
    let (r0, r1) = (t0.0 - t_offset, t1.0 - t_offset);
    let (mut lo, mut hi) = (0usize, n);
    if f.link_exists("ms_to_idx") {
        let m = f
            .dataset("ms_to_idx")
            .map_err(|e| h5err(path, "ms_to_idx", e))?;
        let len = m.size();
        let idx = |ms: i64| -> Result<usize, StatsError> {
            if ms < 0 {
                return Ok(0);
            }
            if ms as usize >= len {
                return Ok(n);
            }
            let v = read_range::<u64>(&f, path, "ms_to_idx", ms as usize..ms as usize + 1)?;
            Ok((v[0] as usize).min(n))
        };
        lo = idx(r0.div_euclid(1000))?;
        hi = idx((r1 + 999).div_euclid(1000))?.max(lo);
    }
    let chunk = read_group(&f, path, "events/", lo..hi, t_offset)?;
    let r = chunk.events.window_range(t0, t1);
    Ok(LabelledEvents {
        events: chunk.events.slice(r.clone()),
        label: chunk.label.map(|l| l[r].to_vec()),
    })
}

/// Any event HDF5 this module reads: a per-sample file (whole), or a DSEC-like file
/// (windowed by `window`, whole file if `None`).
pub fn read_any(
    path: &Path,
    window: Option<(Micros, Micros)>,
) -> Result<LabelledEvents, StatsError> {
    let f = open(path)?;
    if f.link_exists("x") {
        drop(f);
        let mut ev = read_sample_file(path)?;
        if let Some((t0, t1)) = window {
            let r = ev.events.window_range(t0, t1);
            ev = LabelledEvents {
                events: ev.events.slice(r.clone()),
                label: ev.label.map(|l| l[r].to_vec()),
            };
        }
        Ok(ev)
    } else if f.link_exists("events") {
        drop(f);
        let (t0, t1) = window.unwrap_or((Micros(i64::MIN / 2), Micros(i64::MAX / 2)));
        read_dsec_window(path, t0, t1)
    } else {
        Err(h5err(
            path,
            "/",
            "holds neither `x, y, t, p` at the root (EVSnow sample) nor an `events` group (DSEC)",
        ))
    }
}
