//! What `DsecEventFile::open` reads besides the event columns: the direct-read handles,
//! `t_offset` and `ms_to_idx`, each checked and named in its errors.

use super::*;
/// Direct-read handles for x, y, t, p, if every one of them allows it.
pub(super) fn fast_columns(
    path: &Path,
    file: &hdf5::File,
    cols: [&IntColumn; 4],
) -> Result<Option<[FastColumn; 4]>, IoError> {
    if std::env::var_os("SNOWKEY_DSEC_NO_FAST").is_some() {
        return Ok(None);
    }
    let fh = fastread::open_file(path)?;
    let base = file.userblock();
    let mk = |c: &IntColumn| FastColumn::try_new(&c.ds, &fh, base, &c.object, c.ty);
    Ok(match (mk(cols[0]), mk(cols[1]), mk(cols[2]), mk(cols[3])) {
        (Some(x), Some(y), Some(t), Some(p)) => Some([x, y, t, p]),
        _ => None,
    })
}

/// `t_offset`: scalar or shape (1,), any integer type; missing means 0.
pub(super) fn read_t_offset(path: &Path, file: &hdf5::File) -> Result<i64, IoError> {
    if !file.link_exists("t_offset") {
        return Ok(0);
    }
    let ds = file
        .dataset("t_offset")
        .map_err(|e| h5err(path, "t_offset", format!("cannot open as a dataset: {e}")))?;
    let shape = ds.shape();
    if !(shape.is_empty() || shape == [1]) {
        return Err(h5err(
            path,
            "t_offset",
            format!("has shape {shape:?}; a scalar or shape (1,) is required"),
        ));
    }
    h5util::int_type(path, "t_offset", &ds)?;
    h5util::check_contiguous(path, "t_offset", &ds)?;
    let v: i64 = if shape.is_empty() {
        ds.read_scalar::<i64>()
    } else {
        ds.read_raw::<i64>().map(|v| v[0])
    }
    .map_err(|e| h5err(path, "t_offset", format!("cannot read: {e}")))?;
    if v.unsigned_abs() >= 1 << 62 {
        return Err(h5err(
            path,
            "t_offset",
            format!("value {v} µs is implausibly large"),
        ));
    }
    Ok(v)
}

/// `ms_to_idx`: 1-D integer, non-decreasing, every entry <= the event count.
pub(super) fn read_ms_to_idx(
    path: &Path,
    file: &hdf5::File,
    n: u64,
    max: u64,
) -> Result<Vec<u64>, IoError> {
    let c = IntColumn::open(path, file, "ms_to_idx")?;
    if c.len > max {
        return Err(h5err(
            path,
            "ms_to_idx",
            format!(
                "has {} entries, more than the {max} accepted (one per millisecond up to the \
                 last event, plus ten minutes); the file is corrupt",
                c.len
            ),
        ));
    }
    let v = if c.ty == IntType::U64 {
        c.read_native::<u64>(path, 0..c.len)? // DSEC's own type: no conversion copy
    } else {
        c.read_conv(path, 0..c.len, "an event index", |v| u64::try_from(v).ok())?
    };
    for (i, w) in v.windows(2).enumerate() {
        if w[1] < w[0] {
            return Err(h5err(
                path,
                "ms_to_idx",
                format!("decreases at entry {} ({} after {})", i + 1, w[1], w[0]),
            ));
        }
    }
    if let Some(&last) = v.last() {
        if last > n {
            return Err(h5err(
                path,
                "ms_to_idx",
                format!("last entry {last} is past the {n} events of events/t"),
            ));
        }
    }
    Ok(v)
}
