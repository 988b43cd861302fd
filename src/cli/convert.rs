//! `snowkey convert IN OUT`: stream events from any readable format into another.

use anyhow::bail;
use snowkey::io::{
    create_sink_with, open_events, CsvHeader, CsvOptions, DecodeReport, Format, OpenOptions,
    TimeUnit,
};
use snowkey::{Events, SensorSize};
use std::path::PathBuf;

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum TimeShift {
    /// Keep times as they are.
    None,
    /// Subtract the first event's time (the output starts at 0 µs).
    First,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum HeaderArg {
    Auto,
    Yes,
    No,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum UnitArg {
    Auto,
    Us,
    S,
}

/// Options shared by the commands that read event files.
#[derive(Debug, Clone, clap::Args)]
pub struct ReadArgs {
    /// Input format (default: detected from the content): evt3, evt2, dat, csv, npy, npz,
    /// dsec-h5, evsnow-h5.
    #[arg(long, value_parser = parse_format)]
    pub format: Option<Format>,
    /// Sensor width, overriding the file's (events outside are dropped and counted).
    #[arg(long, requires = "height")]
    pub width: Option<u16>,
    /// Sensor height, overriding the file's.
    #[arg(long, requires = "width")]
    pub height: Option<u16>,
    /// CSV / (N, 4) NumPy column order, e.g. `t,x,y,p` or `x,y,p,t`.
    #[arg(long, value_parser = CsvOptions::parse_columns)]
    pub csv_columns: Option<[snowkey::io::Column; 4]>,
    /// Whether a CSV file has a header line.
    #[arg(long, value_enum, default_value_t = HeaderArg::Auto)]
    pub csv_header: HeaderArg,
    /// Unit of CSV/NumPy times: auto (integers µs, decimals/floats seconds), us, s.
    #[arg(long, value_enum, default_value_t = UnitArg::Auto)]
    pub time_unit: UnitArg,
    /// RAW/DAT only: raise times that go back to the previous event's time (counted);
    /// without it such streams are kept as decoded (openeb) and sorted outputs refuse them.
    #[arg(long)]
    pub clamp_backwards: bool,
}

fn parse_format(s: &str) -> Result<Format, String> {
    s.parse()
}

impl ReadArgs {
    pub fn open_options(&self) -> OpenOptions {
        OpenOptions {
            format: self.format,
            size: match (self.width, self.height) {
                (Some(w), Some(h)) => Some(SensorSize::new(w, h)),
                _ => None,
            },
            csv: CsvOptions {
                columns: self.csv_columns,
                header: match self.csv_header {
                    HeaderArg::Auto => CsvHeader::Auto,
                    HeaderArg::Yes => CsvHeader::Yes,
                    HeaderArg::No => CsvHeader::No,
                },
                time_unit: match self.time_unit {
                    UnitArg::Auto => TimeUnit::Auto,
                    UnitArg::Us => TimeUnit::Micros,
                    UnitArg::S => TimeUnit::Seconds,
                },
            },
            clamp_backwards: self.clamp_backwards,
        }
    }
}

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Input event file.
    pub input: PathBuf,
    /// Output file (written to a temporary name, renamed on success).
    pub output: PathBuf,
    /// Output format (default: from the extension: .raw EVT 3.0, .dat, .csv, .npy, .npz,
    /// .h5 DSEC).
    #[arg(long, value_parser = parse_format)]
    pub to: Option<Format>,
    /// Shift times: `first` makes the output start at 0 µs.
    #[arg(long, value_enum, default_value_t = TimeShift::None)]
    pub time_shift: TimeShift,
    /// Keep only the region X,Y,W,H; coordinates become relative to (X, Y) and the
    /// output sensor is W x H.
    #[arg(long, value_parser = parse_roi)]
    pub roi: Option<Roi>,
    #[command(flatten)]
    pub read: ReadArgs,
    #[command(flatten)]
    pub compression: super::CompressionArg,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Roi {
    pub x: u16,
    pub y: u16,
    pub w: u16,
    pub h: u16,
}

fn parse_roi(s: &str) -> Result<Roi, String> {
    let v: Vec<u16> = s
        .split(',')
        .map(|p| p.trim().parse::<u16>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("`{s}`: expected X,Y,W,H (non-negative integers)"))?;
    match v.as_slice() {
        [x, y, w, h]
            if *w > 0 && *h > 0 && x.checked_add(*w).is_some() && y.checked_add(*h).is_some() =>
        {
            Ok(Roi {
                x: *x,
                y: *y,
                w: *w,
                h: *h,
            })
        }
        _ => Err(format!("`{s}`: expected X,Y,W,H with W, H > 0")),
    }
}

/// Apply the ROI in place; returns the number of events dropped.
fn apply_roi(e: &mut Events, r: Roi) -> u64 {
    let before = e.len();
    let (x1, y1) = (r.x as u32 + r.w as u32, r.y as u32 + r.h as u32);
    let (xs, ys) = (e.x.clone(), e.y.clone());
    e.retain_by_index(|i| {
        let (x, y) = (xs[i] as u32, ys[i] as u32);
        x >= r.x as u32 && x < x1 && y >= r.y as u32 && y < y1
    });
    for v in &mut e.x {
        *v -= r.x;
    }
    for v in &mut e.y {
        *v -= r.y;
    }
    (before - e.len()) as u64
}

fn needs_geometry(f: Format) -> bool {
    matches!(
        f,
        Format::Evt3 | Format::Evt2 | Format::Dat | Format::DsecH5 | Format::EvsnowH5
    )
}

/// Warning lines for a reader's report.
pub fn report_lines(r: &DecodeReport) -> Vec<String> {
    let mut v = r.notes.clone();
    let mut add = |n: u64, what: &str| {
        if n > 0 {
            v.push(format!("{n} {what}"));
        }
    };
    add(
        r.dropped_outside,
        "events outside the sensor geometry dropped",
    );
    add(r.dropped_invalid, "invalid records dropped");
    add(
        r.skipped_before_time,
        "words/events before the first TIME_HIGH skipped (no time yet)",
    );
    add(r.truncated_bytes, "bytes of a truncated last word ignored");
    add(r.triggers, "external trigger words skipped");
    add(
        r.backwards,
        "backward time steps in the input (kept as decoded, openeb semantics)",
    );
    add(
        r.clamped,
        "event times raised to the previous event's (--clamp-backwards)",
    );
    v
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let opts = a.read.open_options();
    let mut src = open_events(&a.input, &opts)?;
    let in_size = src.sensor_size();
    let to = match a.to.or_else(|| Format::from_extension(&a.output)) {
        Some(f) => f,
        None => bail!(
            "{}: cannot tell the output format from the extension (use .raw, .dat, .csv, .npy, \
             .npz, .h5, or pass --to)",
            a.output.display()
        ),
    };
    let out_size = match (a.roi, in_size) {
        (Some(r), _) => SensorSize::new(r.w, r.h),
        (None, Some(s)) => s,
        (None, None) if needs_geometry(to) => bail!(
            "{}: the input declares no sensor size, which {} output needs: pass --width and \
             --height (or --roi)",
            a.input.display(),
            to.describe()
        ),
        (None, None) => SensorSize::new(u16::MAX, u16::MAX),
    };
    const CONVERT_BATCH: usize = 1 << 18;
    let mut sink = create_sink_with(&a.output, Some(to), out_size, a.compression.compression)?;
    let (time_shift, roi) = (a.time_shift, a.roi);
    let (mut n_in, mut n_out, mut roi_dropped) = (0u64, 0u64, 0u64);
    let mut shift: Option<i64> = None;
    // A reader thread decodes (and shifts / crops) while this thread writes: batches go
    // through a bounded channel and their buffers come back for reuse. Up to ~5 batches are
    // alive at once (channel, reader, writer, the decoder's own), so a batch is 2^18 events
    // (~3.4 MB): memory stays ~20 MB above the decoder's whatever the input's length.
    let (full_tx, full_rx) = std::sync::mpsc::sync_channel::<Events>(2);
    let (free_tx, free_rx) = std::sync::mpsc::channel::<Events>();
    let (src_r, counts, shift_r) = (
        &mut src,
        (&mut n_in, &mut n_out, &mut roi_dropped),
        &mut shift,
    );
    let write_result = std::thread::scope(|s| {
        let reader = s.spawn(move || -> Result<(), snowkey::io::IoError> {
            let (src, shift) = (src_r, shift_r);
            let (n_in, n_out, roi_dropped) = counts;
            loop {
                let mut b = free_rx.try_recv().unwrap_or_default();
                if !src.next_batch_into(CONVERT_BATCH, &mut b)? {
                    return Ok(());
                }
                *n_in += b.len() as u64;
                if time_shift == TimeShift::First && !b.is_empty() {
                    let s = *shift.get_or_insert(b.t[0]);
                    for t in &mut b.t {
                        *t -= s;
                    }
                }
                if let Some(r) = roi {
                    *roi_dropped += apply_roi(&mut b, r);
                }
                *n_out += b.len() as u64;
                if !b.is_empty() && full_tx.send(b).is_err() {
                    // The writer stopped (its error is reported).
                    return Ok(());
                }
            }
        });
        let mut write_err = None;
        for b in full_rx.iter() {
            if let Err(e) = sink.write(&b) {
                write_err = Some(e);
                break;
            }
            let _ = free_tx.send(b);
        }
        drop(full_rx);
        let read = reader.join().expect("the reader thread panicked");
        (read, write_err)
    });
    let (read, write_err) = write_result;
    if let Some(e) = write_err {
        let back = src.report().backwards;
        if back > 0 && !a.read.clamp_backwards {
            return Err(anyhow::Error::new(e).context(format!(
                "{}: the input has {back} backward time step(s) so far (kept as decoded, \
                 as openeb does); pass --clamp-backwards to repair them",
                a.input.display()
            )));
        }
        return Err(anyhow::Error::new(e).context(format!("converting {}", a.input.display())));
    }
    read?;
    sink.finish()?;
    let report = src.report();
    let size_txt = in_size.map_or("no geometry".to_string(), |s| s.to_string());
    let out_txt = match (a.roi, in_size) {
        (None, None) => "no geometry".to_string(),
        _ => out_size.to_string(),
    };
    eprintln!(
        "{} ({size_txt}) -> {} ({}, {out_txt}): {n_in} events decoded, {n_out} written",
        a.input.display(),
        a.output.display(),
        to.name()
    );
    for l in report_lines(&report) {
        eprintln!("warning: {l}");
    }
    if roi_dropped > 0 {
        eprintln!("note: {roi_dropped} events outside the ROI dropped");
    }
    if let Some(s) = shift {
        eprintln!("note: times shifted by -{s} µs (--time-shift first)");
    }
    Ok(())
}
