//! `snowkey inspect PATH [--json] [--format F]`: summarise an event file or a DSEC
//! sequence folder (a folder also gets its day / night lighting as `auto` classifies it).

use anyhow::{bail, Context};
use snowkey::io::dsec::report::{self, InspectReport};
use snowkey::io::{open_events, Format, OpenOptions};
use snowkey::pipeline::lighting::{self, AutoLighting};
use snowkey::SensorSize;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// An event file (DSEC events.h5, EVSnow per-sample .h5) or a DSEC sequence folder.
    pub path: PathBuf,
    /// Print one JSON object instead of the text report.
    #[arg(long)]
    pub json: bool,
    /// Force the input format instead of detecting it from content: dsec, evsnow, or any
    /// format `snowkey convert` reads (evt3, evt2, dat, csv, npy, npz).
    #[arg(long, value_name = "F")]
    pub format: Option<String>,
    /// Sensor width for formats that declare none (RAW without geometry, CSV, NumPy).
    #[arg(long)]
    pub width: Option<u16>,
    /// Sensor height for formats that declare none.
    #[arg(long)]
    pub height: Option<u16>,
    /// DSEC sequence folder: the threshold of the day / night classification (the
    /// recipe's `[lighting] auto_threshold`).
    #[arg(long, value_name = "T", default_value_t = snowkey::recipe::lighting::AUTO_THRESHOLD)]
    pub auto_threshold: f64,
}

/// The report with, for a DSEC sequence folder, `auto`'s lighting classification.
#[derive(serde::Serialize)]
struct Full {
    #[serde(flatten)]
    report: InspectReport,
    #[serde(skip_serializing_if = "Option::is_none")]
    lighting: Option<AutoLighting>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if !(args.auto_threshold > 0.0 && args.auto_threshold < 1.0) {
        bail!(
            "--auto-threshold must be in (0, 1), got {}",
            args.auto_threshold
        );
    }
    let report = build(&args)?;
    let lighting = match &report.sequence {
        Some(_) => sequence_lighting(&args)?,
        None => None,
    };
    let r = Full { report, lighting };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
    } else {
        print!("{}", text(&r.report));
        if r.report.sequence.is_some() {
            println!("{:<12}{}", "lighting", lighting_text(r.lighting.as_ref()));
        }
    }
    Ok(())
}

/// `auto`'s classification of a sequence folder; `None` when it has no frames.
fn sequence_lighting(args: &Args) -> anyhow::Result<Option<AutoLighting>> {
    let seq = snowkey::io::dsec::DsecSequence::open(&args.path)?;
    if seq.frames.is_empty() {
        return Ok(None);
    }
    Ok(Some(lighting::classify_sequence(
        &seq,
        args.auto_threshold,
    )?))
}

fn lighting_text(l: Option<&AutoLighting>) -> String {
    let Some(l) = l else {
        return "- (no frames to classify)".into();
    };
    let frames: Vec<String> = l
        .frames
        .iter()
        .zip(&l.frame_values)
        .map(|(i, v)| format!("{i}: {v:.3}"))
        .collect();
    format!(
        "{} (auto: upper-half median luma {:.3} {} threshold {:.3}; frames {})",
        l.lighting,
        l.value,
        if l.value < l.threshold { "<" } else { ">=" },
        l.threshold,
        frames.join(", ")
    )
}

fn build(args: &Args) -> anyhow::Result<InspectReport> {
    let p = &args.path;
    let meta = std::fs::metadata(p).with_context(|| format!("{}: cannot read", p.display()))?;
    if meta.is_dir() {
        if args.format.as_deref().is_some_and(|f| f != "dsec") {
            bail!(
                "{}: a folder is read as a DSEC sequence; --format must be dsec",
                p.display()
            );
        }
        return Ok(report::inspect_sequence(p)?);
    }
    let format = match &args.format {
        Some(f) => f.clone(),
        None if snowkey::io::detect::is_hdf5_file(p)? => {
            snowkey::io::detect::hdf5_kind(p)?.to_string()
        }
        None if has_hdf5_extension(p) => bail!(
            "{}: not an HDF5 file, although its name says so (the content has no HDF5 \
             signature; pass --format to read it as another format)",
            p.display()
        ),
        None => return inspect_other(args, None),
    };
    Ok(match format.as_str() {
        "dsec" => report::inspect_dsec_file(p)?,
        "evsnow" => report::inspect_evsnow_file(p)?,
        other => {
            let f: Format = other
                .parse()
                .map_err(|e: String| anyhow::anyhow!("{}: --format: {e}", p.display()))?;
            inspect_other(args, Some(f))?
        }
    })
}

/// Any other codec, through the format dispatch of `io::open_events`.
fn inspect_other(args: &Args, format: Option<Format>) -> anyhow::Result<InspectReport> {
    let size = match (args.width, args.height) {
        (Some(w), Some(h)) => Some(SensorSize::new(w, h)),
        (None, None) => None,
        _ => bail!("--width and --height go together"),
    };
    let opts = OpenOptions {
        format,
        size,
        ..Default::default()
    };
    let mut src = open_events(&args.path, &opts)?;
    let name = format.map(|f| f.name()).unwrap_or("detected");
    Ok(report::inspect_source(&args.path, name, src.as_mut())?)
}

fn opt<T: std::fmt::Display>(v: Option<T>) -> String {
    v.map_or_else(|| "-".to_string(), |v| v.to_string())
}

/// The human-readable report.
fn text(r: &InspectReport) -> String {
    let mut s = String::new();
    let mut line = |k: &str, v: String| s.push_str(&format!("{k:<12}{v}\n"));
    line("path", r.path.clone());
    let mut fmt = r.format.clone();
    if let Some(d) = &r.dtypes {
        fmt += &format!(" (x {}, y {}, t {}, p {})", d[0], d[1], d[2], d[3]);
    }
    line("format", fmt);
    line("events", r.events.to_string());
    line("first t", format!("{} µs", opt(r.t_first)));
    line("last t", format!("{} µs", opt(r.t_last)));
    if let Some(o) = r.t_offset {
        line("t_offset", format!("{o} µs"));
    }
    line("duration", format!("{:.6} s", r.duration_us as f64 * 1e-6));
    line(
        "rate",
        r.rate_hz.map_or("-".into(), |v| format!("{:.0} ev/s", v)),
    );
    let size_note = match r.size_source.as_str() {
        "default" => " (DSEC default; the file declares none)",
        "data" => " (grown to hold the events)",
        _ => "",
    };
    line("sensor", format!("{} x {}{size_note}", r.width, r.height));
    line("max x, y", format!("{}, {}", opt(r.max_x), opt(r.max_y)));
    let frac = r
        .on_fraction
        .map_or("-".into(), |f| format!("{:.2} %", f * 100.0));
    line("polarity", format!("ON {} ({frac}), OFF {}", r.on, r.off));
    if let Some(q) = &r.sequence {
        line("sequence", q.name.clone());
        line(
            "frames",
            format!(
                "{} ({} .. {} µs)",
                q.frames,
                opt(q.frame_t_first),
                opt(q.frame_t_last)
            ),
        );
        let exp = match (q.exposure_us_min, q.exposure_us_max, q.exposure_us_mean) {
            (Some(a), Some(b), Some(m)) => format!(
                "{} windows, {a} .. {b} µs (mean {m:.1} µs)",
                q.exposures.len()
            ),
            _ => "-".into(),
        };
        line("exposure", exp);
        line("disparity", format!("{} maps", q.disparity_maps));
        line("rectify map", opt(q.rectify_map.clone()));
        line("calibration", opt(q.calibration.clone()));
    }
    s
}

fn has_hdf5_extension(p: &std::path::Path) -> bool {
    p.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| matches!(e.to_ascii_lowercase().as_str(), "h5" | "hdf5" | "hdf"))
}
