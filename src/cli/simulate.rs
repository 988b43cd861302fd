//! `snowkey simulate`: `snow` (a snowfall recording in front of a black screen) and
//! `scene` (a synthetic driving scene). Argument handling only; the work is in
//! `snowkey::simulate`.

use anyhow::{bail, Context};
use clap::{Args as ClapArgs, Subcommand};
use snowkey::io::dsec::{DsecWriteOptions, DsecWriter};
use snowkey::io::{create_sink_with, EventSink, Format};
use snowkey::simulate::snow::{expected_occlusion, Light, Physics, Preset};
use snowkey::simulate::{simulate_snow, CameraParams, SimError, SnowParams, SnowSummary};
use snowkey::{Events, Micros, SensorSize};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    pub command: SimCommand,
}

#[derive(Debug, Subcommand)]
pub enum SimCommand {
    /// A snowfall recording: flakes in front of a black screen through an event camera.
    Snow(Box<SnowArgs>),
    /// A synthetic driving scene (events, frames, known depth).
    Scene(SceneArgs),
}

#[path = "simulate_scene.rs"]
mod scene_cmd;
pub use scene_cmd::SceneArgs;

/// The event-camera model's flags, shared by `snow` and `scene`.
#[derive(Debug, Clone, ClapArgs)]
pub struct CameraArgs {
    /// ON contrast threshold (log intensity).
    #[arg(long, default_value_t = 0.2)]
    pub contrast_on: f32,
    /// OFF contrast threshold (log intensity, positive).
    #[arg(long, default_value_t = 0.2)]
    pub contrast_off: f32,
    /// Per-pixel threshold mismatch, standard deviation (log intensity).
    #[arg(long, default_value_t = 0.03)]
    pub mismatch_sigma: f32,
    /// Refractory period per pixel, µs.
    #[arg(long, default_value_t = 200, allow_negative_numbers = true)]
    pub refractory_us: i64,
    /// Background-activity noise per pixel, Hz.
    #[arg(long, default_value_t = 0.1, allow_negative_numbers = true)]
    pub background_rate_hz: f64,
    /// Number of hot pixels.
    #[arg(long, default_value_t = 4)]
    pub hot_pixels: u32,
    /// Event rate of each hot pixel, Hz.
    #[arg(long, default_value_t = 200.0, allow_negative_numbers = true)]
    pub hot_pixel_rate_hz: f64,
    /// eps of ln(I + eps).
    #[arg(long, default_value_t = 1e-3)]
    pub log_eps: f32,
}

impl CameraArgs {
    pub fn params(&self) -> CameraParams {
        CameraParams {
            contrast_on: self.contrast_on,
            contrast_off: self.contrast_off,
            mismatch_sigma: self.mismatch_sigma,
            refractory: Micros(self.refractory_us),
            background_rate_hz: self.background_rate_hz,
            hot_pixels: self.hot_pixels,
            hot_pixel_rate_hz: self.hot_pixel_rate_hz,
            log_eps: self.log_eps,
        }
    }
}

/// Arguments of `snowkey simulate snow` (defaults: docs/simulate.md).
#[derive(Debug, clap::Args)]
#[command(allow_negative_numbers = true)]
pub struct SnowArgs {
    /// Output file: `.raw` (EVT 3.0) or `.h5` (DSEC layout); `.dat`, `.csv`, `.npy`, `.npz` too.
    #[arg(long)]
    pub out: PathBuf,
    /// Output format instead of the extension: evt3, dsec-h5 (or evt2, dat, csv, npy, npz).
    #[arg(long)]
    pub format: Option<Format>,
    #[command(flatten)]
    pub compression: super::CompressionArg,
    #[arg(long, default_value_t = 1280)]
    pub width: u16,
    #[arg(long, default_value_t = 720)]
    pub height: u16,
    /// Length of the recording, ms.
    #[arg(long, default_value_t = 1000.0)]
    pub duration_ms: f64,
    /// Time of the first frame, µs (events follow it).
    #[arg(long, default_value_t = 0)]
    pub start_us: i64,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Rendering time step, µs.
    #[arg(long, default_value_t = 200)]
    pub step_us: i64,
    /// Simulated time per batch written, ms.
    #[arg(long, default_value_t = 10.0)]
    pub chunk_ms: f64,
    /// Mean number of flakes in view.
    #[arg(long, default_value_t = 150.0)]
    pub density: f64,
    /// Flake radius range MIN:MAX at depth 1, px (log-uniform); one value for a fixed size.
    #[arg(long, default_value = "0.8:4", value_parser = parse_range)]
    pub flake_size: (f64, f64),
    /// Relative depth range MIN:MAX (uniform); size and speed scale with 1/depth.
    #[arg(long, default_value = "0.6:3", value_parser = parse_range)]
    pub depth: (f64, f64),
    /// Fall speed at depth 1, px/s.
    #[arg(long, default_value_t = 450.0)]
    pub speed: f64,
    /// Relative spread of the fall speed per flake, in [0, 1).
    #[arg(long, default_value_t = 0.2)]
    pub speed_jitter: f64,
    /// Mean horizontal wind at depth 1, px/s (positive: to the right).
    #[arg(long, default_value_t = 60.0)]
    pub wind: f64,
    /// Gust amplitude added to the wind, px/s.
    #[arg(long, default_value_t = 120.0)]
    pub gust: f64,
    /// Typical gust period, ms.
    #[arg(long, default_value_t = 800.0)]
    pub gust_period_ms: f64,
    /// Sideways flutter amplitude at depth 1, px.
    #[arg(long, default_value_t = 1.5)]
    pub flutter: f64,
    /// Mean flutter frequency, Hz.
    #[arg(long, default_value_t = 1.5)]
    pub flutter_hz: f64,
    /// Defocus blur (Gaussian sigma, px) of the nearest flakes; 0 at the farthest depth.
    #[arg(long, default_value_t = 2.0)]
    pub blur: f64,
    /// Peak flake brightness range MIN:MAX in (0, 1].
    #[arg(long, default_value = "0.5:1", value_parser = parse_range)]
    pub brightness: (f64, f64),
    /// Intensity of the black screen, in [0, 1).
    #[arg(long, default_value_t = 0.002)]
    pub black_level: f64,
    #[command(flatten)]
    pub physics: PhysicsArgs,
    #[command(flatten)]
    pub camera: CameraArgs,
}

/// Snowfall from physics (docs/simulate.md): a rate and the set-up instead of a flake count.
#[derive(Debug, Clone, ClapArgs)]
pub struct PhysicsArgs {
    /// Snowfall from physics: light, moderate, heavy, blizzard, or a rate in mm/h water
    /// equivalent. Derives the flakes in view, their sizes, speeds and blur from the set-up.
    #[arg(long, conflicts_with_all = ["density", "flake_size", "depth", "speed", "speed_jitter", "wind", "gust", "flutter", "blur"])]
    pub snowfall: Option<String>,
    /// Mean horizontal wind, m/s (default: the preset's, else 1).
    #[arg(long, requires = "snowfall")]
    pub wind_m_s: Option<f64>,
    /// Gust amplitude, m/s (default: half the wind).
    #[arg(long, requires = "snowfall")]
    pub gust_m_s: Option<f64>,
    /// Lens focal length in pixels (default 0.87 x width: DSEC's event camera).
    #[arg(long, requires = "snowfall", conflicts_with_all = ["lens_mm", "pixel_pitch_um"])]
    pub focal_px: Option<f64>,
    /// Lens focal length, mm (with --pixel-pitch-um).
    #[arg(long, requires_all = ["snowfall", "pixel_pitch_um"])]
    pub lens_mm: Option<f64>,
    /// Sensor pixel pitch, µm (with --lens-mm).
    #[arg(long, requires_all = ["snowfall", "lens_mm"])]
    pub pixel_pitch_um: Option<f64>,
    /// Lens aperture diameter, mm (default 4).
    #[arg(long, requires = "snowfall", conflicts_with = "f_number")]
    pub aperture_mm: Option<f64>,
    /// Lens f-number (with --lens-mm): aperture = lens / f-number.
    #[arg(long, requires_all = ["snowfall", "lens_mm"])]
    pub f_number: Option<f64>,
    /// Distance from the camera to the black screen, m (default 2.5; the lens focuses there).
    #[arg(long, requires = "snowfall")]
    pub screen_m: Option<f64>,
    /// Near limit of the lit volume, m (default 0.25).
    #[arg(long, requires = "snowfall")]
    pub near_m: Option<f64>,
    /// Sideways flutter amplitude, m (default 0.004).
    #[arg(long, requires = "snowfall")]
    pub flutter_m: Option<f64>,
    /// Lighting of the flakes: flood (even) or camera (a lamp at the camera, 1/z^2).
    #[arg(long, requires = "snowfall")]
    pub light: Option<String>,
    /// Exposure of the frames the snow will be composited under, µs: reported with the
    /// expected occluded-pixel fraction.
    #[arg(long, default_value_t = 5000)]
    pub exposure_us: i64,
}

impl PhysicsArgs {
    /// The physics, if `--snowfall` is given.
    pub fn physics(&self) -> anyhow::Result<Option<Physics>> {
        let Some(s) = &self.snowfall else {
            return Ok(None);
        };
        let mut ph = match s.parse::<Preset>() {
            Ok(p) => Physics::preset(p),
            Err(e) => match s.parse::<f64>() {
                Ok(rate) => Physics {
                    rate_mm_h: rate,
                    ..Physics::default()
                },
                Err(_) => bail!("--snowfall: {e}"),
            },
        };
        if let Some(w) = self.wind_m_s {
            ph.wind_m_s = w;
            ph.gust_m_s = 0.5 * w.abs();
        }
        if let Some(g) = self.gust_m_s {
            ph.gust_m_s = g;
        }
        if let Some(f) = self.focal_px {
            ph.focal_px = f;
        }
        if let (Some(mm), Some(um)) = (self.lens_mm, self.pixel_pitch_um) {
            if !(mm.is_finite() && um.is_finite()) || mm <= 0.0 || um <= 0.0 {
                bail!("--lens-mm {mm} / --pixel-pitch-um {um}: both must be > 0");
            }
            ph.focal_px = mm * 1000.0 / um;
        }
        if let Some(a) = self.aperture_mm {
            ph.aperture_mm = a;
        }
        if let (Some(n), Some(mm)) = (self.f_number, self.lens_mm) {
            if !n.is_finite() || n <= 0.0 {
                bail!("--f-number: invalid value {n}: must be > 0");
            }
            ph.aperture_mm = mm / n;
        }
        if let Some(v) = self.screen_m {
            ph.screen_m = v;
        }
        if let Some(v) = self.near_m {
            ph.near_m = v;
        }
        if let Some(v) = self.flutter_m {
            ph.flutter_m = v;
        }
        if let Some(l) = &self.light {
            ph.light = match l.as_str() {
                "flood" => Light::Flood,
                "camera" => Light::Camera,
                _ => bail!("--light: invalid value {l}: expected flood or camera"),
            };
        }
        Ok(Some(ph))
    }
}

fn parse_range(s: &str) -> Result<(f64, f64), String> {
    let num = |v: &str| {
        v.trim()
            .parse::<f64>()
            .map_err(|_| format!("`{v}` is not a number (expected MIN:MAX, e.g. 0.8:4)"))
    };
    match s.split_once(':') {
        Some((a, b)) => Ok((num(a)?, num(b)?)),
        None => {
            let v = num(s)?;
            Ok((v, v))
        }
    }
}

/// Milliseconds (may be fractional or negative; validation happens in the library).
fn ms_to_micros(ms: f64) -> Micros {
    Micros((ms * 1000.0).round() as i64)
}

impl SnowArgs {
    pub fn params(&self) -> anyhow::Result<SnowParams> {
        Ok(SnowParams {
            size: SensorSize::new(self.width, self.height),
            duration: ms_to_micros(self.duration_ms),
            start: Micros(self.start_us),
            seed: self.seed,
            step: Micros(self.step_us),
            chunk: ms_to_micros(self.chunk_ms),
            density: self.density,
            flake_size: self.flake_size,
            depth: self.depth,
            speed: self.speed,
            speed_jitter: self.speed_jitter,
            wind: self.wind,
            gust: self.gust,
            gust_period_ms: self.gust_period_ms,
            flutter: self.flutter,
            flutter_hz: self.flutter_hz,
            blur: self.blur,
            brightness: self.brightness,
            black_level: self.black_level,
            camera: self.camera.params(),
            physics: self.physics.physics()?,
        })
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        SimCommand::Snow(a) => run_snow(*a),
        SimCommand::Scene(a) => run_scene(a),
    }
}

fn run_scene(args: SceneArgs) -> anyhow::Result<()> {
    scene_cmd::run(args)
}

/// Output format: `--format`, else the extension (`.raw` EVT 3.0, `.h5` DSEC, and the
/// other formats `snowkey convert` writes).
fn out_format(path: &Path, forced: Option<Format>) -> anyhow::Result<Format> {
    let Some(f) = forced.or_else(|| Format::from_extension(path)) else {
        bail!(
            "{}: cannot tell the output format from the extension (use .raw or .h5, or \
             --format evt3|evt2|dat|csv|npy|npz|dsec-h5)",
            path.display()
        )
    };
    if matches!(f, Format::EvsnowH5 | Format::MetavisionH5) {
        bail!(
            "{}: --format {f} is not an output format of simulate snow (use evt3 or dsec-h5)",
            path.display()
        );
    }
    Ok(f)
}

fn open_sink(
    path: &Path,
    format: Format,
    p: &SnowParams,
    compression: Option<snowkey::io::Compression>,
) -> anyhow::Result<Box<dyn EventSink>> {
    Ok(match format {
        // DSEC layout with `t_offset` = the recording's start, so times stay absolute;
        // `ms_to_idx` covers the whole recording (events lie in `(start, start + duration]`).
        Format::DsecH5 => {
            let opts = DsecWriteOptions {
                t_offset: Some(p.start.0),
                compression: compression.unwrap_or_default(),
                ..DsecWriteOptions::default()
            };
            let mut w = DsecWriter::create(path, opts)?;
            w.cover_until(p.start.0.saturating_add(p.duration.0).saturating_add(1));
            Box::new(w)
        }
        f => create_sink_with(path, Some(f), p.size, compression)?,
    })
}

/// Progress lines: an indicatif bar on a terminal, plain lines every 10 % otherwise.
struct Progress {
    bar: Option<indicatif::ProgressBar>,
    total: i64,
    start: i64,
    next_pct: i64,
}

impl Progress {
    fn new(p: &SnowParams) -> Self {
        let total = p.duration.0.max(1);
        let bar = std::io::stderr().is_terminal().then(|| {
            let b = indicatif::ProgressBar::new(total as u64);
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "simulate snow [{bar:40}] {percent}% {msg} (eta {eta})",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            b
        });
        Self {
            bar,
            total,
            start: p.start.0,
            next_pct: 10,
        }
    }

    fn update(&mut self, batch: &Events, events_so_far: u64) {
        let Some(t) = batch.last_t() else { return };
        let done = (t.0 - self.start).clamp(0, self.total);
        if let Some(b) = &self.bar {
            b.set_position(done as u64);
            b.set_message(format!("{events_so_far} events"));
        } else if done * 100 / self.total >= self.next_pct {
            eprintln!(
                "simulate snow: {}% ({events_so_far} events)",
                done * 100 / self.total
            );
            self.next_pct = done * 100 / self.total / 10 * 10 + 10;
        }
    }

    fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

fn run_snow(args: SnowArgs) -> anyhow::Result<()> {
    let params = args.params()?;
    params.validate()?;
    if let Some(ph) = &params.physics {
        let eff = params.effective();
        let occ = expected_occlusion(&params, Micros(args.physics.exposure_us), Micros(500));
        eprintln!(
            "simulate snow: {} mm/h: {:.0} flakes/m^3, {:.0} in view ({:.2} m^3 between {} m and {} m, \
             f = {:.0} px), defocus sigma {:.1} px at the near limit; expected occluded pixels \
             at a {} µs exposure ~{:.1} %",
            ph.rate_mm_h,
            ph.number_density(),
            eff.density,
            ph.frustum_m3(params.size.width, params.size.height),
            ph.near_m,
            ph.screen_m,
            ph.focal(params.size.width),
            eff.blur,
            args.physics.exposure_us,
            occ * 100.0,
        );
    }
    let format = out_format(&args.out, args.format)?;
    let mut sink = open_sink(&args.out, format, &params, args.compression.compression)?;
    let mut progress = Progress::new(&params);
    let clock = Instant::now();
    let mut written = 0u64;
    let out = args.out.clone();
    let summary: SnowSummary = simulate_snow(&params, &mut |batch| {
        sink.write(&batch)?;
        written += batch.len() as u64;
        progress.update(&batch, written);
        Ok::<(), SimError>(())
    })
    .with_context(|| format!("{}: simulation failed", out.display()))?;
    progress.finish();
    sink.finish()?;
    print_summary(&args.out, &params, &summary, clock.elapsed().as_secs_f64());
    Ok(())
}

fn print_summary(out: &Path, p: &SnowParams, s: &SnowSummary, wall_s: f64) {
    let sim_s = p.duration.as_secs_f64();
    eprintln!(
        "simulate snow: wrote {}: {} events ({} ON, {} OFF) over {:.3} s of {} sensor: \
         {:.2} M events/s of recording; {} flakes entered; {:.1} s wall ({:.2} M events/s)",
        out.display(),
        s.events,
        s.on,
        s.off,
        sim_s,
        p.size,
        s.events as f64 / sim_s / 1e6,
        s.flakes_entered,
        wall_s,
        s.events as f64 / wall_s.max(1e-9) / 1e6,
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Debug, Parser)]
    struct Wrap {
        #[command(subcommand)]
        cmd: SimCommand,
    }

    #[test]
    fn cli_defaults_are_the_library_defaults() {
        let w = Wrap::try_parse_from(["x", "snow", "--out", "a.raw"]).unwrap();
        let SimCommand::Snow(a) = w.cmd else {
            panic!("not snow")
        };
        assert_eq!(a.params().unwrap(), SnowParams::default());
    }

    /// The defaults docs/cli.md lists under "Main options" of `simulate snow` are the CLI's:
    /// passing every documented `--flag value` gives the same parameters as passing none.
    #[test]
    fn cli_defaults_are_the_documented_defaults() {
        let doc = include_str!("../../docs/cli.md");
        let start = doc
            .find("Main options (all with defaults")
            .expect("docs/cli.md: simulate snow's Main options");
        let end = start + doc[start..].find("A summary").expect("end of the list");
        let mut argv = vec!["x", "snow", "--out", "a.raw"];
        let mut flags = Vec::new();
        // The backticked spans of the paragraph hold `--flag value` pairs.
        for span in doc[start..end].split('`').skip(1).step_by(2) {
            let words: Vec<&str> = span.split_whitespace().collect();
            if !words.first().is_some_and(|w| w.starts_with("--")) {
                continue;
            }
            for pair in words.chunks(2) {
                assert!(pair.len() == 2 && pair[0].starts_with("--"), "{span}");
                argv.extend_from_slice(pair);
                flags.push(pair[0]);
            }
        }
        assert!(flags.len() >= 25, "documented flags: {flags:?}");
        let documented = Wrap::try_parse_from(&argv)
            .unwrap_or_else(|e| panic!("docs/cli.md's defaults do not parse: {e}"));
        let bare = Wrap::try_parse_from(["x", "snow", "--out", "a.raw"]).unwrap();
        let (SimCommand::Snow(d), SimCommand::Snow(b)) = (documented.cmd, bare.cmd) else {
            panic!("not snow")
        };
        // Every field, the flags outside SnowParams (--chunk-ms, ...) included.
        assert_eq!(
            format!("{d:#?}"),
            format!("{b:#?}"),
            "a default in docs/cli.md differs from the CLI's"
        );
        assert_eq!(d.params().unwrap(), b.params().unwrap());
    }

    #[test]
    fn ranges_and_formats_parse() {
        assert_eq!(parse_range("1:2.5"), Ok((1.0, 2.5)));
        assert_eq!(parse_range("3"), Ok((3.0, 3.0)));
        assert!(parse_range("a:2").is_err());
        let f = |p: &str, forced| out_format(Path::new(p), forced).ok();
        assert_eq!(f("a.RAW", None), Some(Format::Evt3));
        assert_eq!(f("a.h5", None), Some(Format::DsecH5));
        assert_eq!(f("a.bin", Some(Format::Evt3)), Some(Format::Evt3));
        assert_eq!(f("a.bin", None), None);
        assert_eq!(f("a.h5", Some(Format::EvsnowH5)), None);
    }
}
