//! `snowkey composite`: apply spec/compositing.md §4–§6 to two event files already in the
//! target frame (§8). Streams both inputs; writes DSEC layout plus `events/label`.

use anyhow::{bail, Context, Result};
use snowkey::composite::{
    presence, Blend, CompositeParams, Composited, Compositor, Counts, Frame, Polarity, ThinningKey,
};
use snowkey::events::{Events, Micros, SensorSize};
use snowkey::io::dsec::{DsecEventFile, DsecWriteOptions, DsecWriter};
use snowkey::io::{images, open_events, Compression, EventSource, OpenOptions};
use std::path::{Path, PathBuf};

/// The arguments, boxed to keep the subcommand enum small.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub opts: Box<CompositeArgs>,
}

#[derive(Debug, clap::Args)]
#[command(group(clap::ArgGroup::new("snow_brightness").required(true).args(["brightness", "brightness_value"])))]
pub struct CompositeArgs {
    /// Background events (DSEC .h5 or any format the toolkit reads), in the target frame.
    #[arg(long)]
    pub background: PathBuf,
    /// Occluder (snow) events, already placed in the target frame.
    #[arg(long)]
    pub snow: PathBuf,
    /// Hazy luminance L_haze, 8- or 16-bit grey PNG; its size is the sensor size.
    #[arg(long)]
    pub luminance: PathBuf,
    /// Snow brightness b per pixel, 8- or 16-bit grey PNG of the luminance's size.
    #[arg(long)]
    pub brightness: Option<PathBuf>,
    /// Snow brightness b, the same everywhere, in [0, 1].
    #[arg(long, allow_negative_numbers = true)]
    pub brightness_value: Option<f64>,
    /// Opacity alpha in [0, 1].
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub alpha: f64,
    /// over | additive.
    #[arg(long, default_value = "over")]
    pub blend: String,
    /// Contrast threshold C (log intensity).
    #[arg(long, default_value_t = 0.2, allow_negative_numbers = true)]
    pub contrast: f64,
    /// Overlap window w, µs (> 0).
    #[arg(long, default_value_t = 500, allow_negative_numbers = true)]
    pub overlap_window_us: i64,
    /// Maximum ON..OFF occlusion m, µs (> 0).
    #[arg(long, default_value_t = 10_000, allow_negative_numbers = true)]
    pub max_occlusion_us: i64,
    /// recorded | physical (invert kept snow polarity where the flake is darker).
    #[arg(long, default_value = "recorded")]
    pub polarity: String,
    /// Refractory period r, µs, for snow events per pixel and polarity (0 = off).
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    pub refractory_us: i64,
    /// Haze thinning: per-pixel keep probability of background events (16-bit grey PNG).
    #[arg(long, requires = "seed")]
    pub keep_probability: Option<PathBuf>,
    /// Seed of the thinning stream (with --keep-probability).
    #[arg(long, requires = "keep_probability")]
    pub seed: Option<u64>,
    /// Sequence name in the thinning stream's key (seed, sequence, sample, "thinning").
    #[arg(long, default_value = "")]
    pub sequence: String,
    /// Sample name in the thinning stream's key.
    #[arg(long, default_value = "")]
    pub sample: String,
    /// Exposure T0:T1 in absolute µs, for --matte.
    #[arg(long, requires = "matte", allow_hyphen_values = true)]
    pub exposure: Option<String>,
    /// Write the coverage matte of the exposure as a 16-bit PNG.
    #[arg(long, requires = "exposure")]
    pub matte: Option<PathBuf>,
    /// Output: DSEC-layout .h5 with events/label.
    #[arg(long)]
    pub out: PathBuf,
    /// Events per read batch (memory bound of the streaming merge). 2^16: batch buffers
    /// small enough to be reused from the allocator's free lists instead of fresh pages
    /// (faster than 2^20 and half the memory; docs/performance.md).
    #[arg(long, default_value_t = 1 << 16)]
    pub batch: usize,
    #[command(flatten)]
    pub compression: super::CompressionArg,
}

pub fn run(args: Args) -> Result<()> {
    let a = *args.opts;
    let frame = load_frame(&a)?;
    let params = params(&a)?;
    params.validate().context("invalid composite parameters")?;
    let exposure = a.exposure.as_deref().map(parse_exposure).transpose()?;
    let mut bg = open(&a.background, frame.size)?;
    let mut snow = open(&a.snow, frame.size)?;
    let bg_dsec = dsec_span(&a.background)?;
    let bg_offset = bg_dsec.map(|(off, _)| off);
    let mut c = Compositor::new(&frame, &params, 0).context("cannot set up the compositor")?;
    let comp = a.compression.compression.unwrap_or_default();
    let mut w = OutWriter::new(&a.out, bg_offset, comp);
    let look = params.presence().look_ahead().0;
    // The compositor decides a background event once it has seen the snow up to
    // t + w + m; read the snow that far ahead of the background.
    let ahead = params
        .overlap_window_us
        .saturating_add(params.max_occlusion_us);
    let mut matte_snow = Events::new();
    let (mut bg_last, mut snow_last) = (i64::MIN, i64::MIN);
    let (mut bg_done, mut snow_done) = (false, false);
    let mut out = Composited::default();
    let batch = a.batch.max(1);
    loop {
        if !snow_done && (bg_done || snow_last <= bg_last.saturating_add(ahead)) {
            match snow
                .next_batch(batch)
                .with_context(|| a.snow.display().to_string())?
            {
                Some(ev) => {
                    c.push_snow(&ev)
                        .with_context(|| format!("{}", a.snow.display()))?;
                    snow_last = ev.t.last().copied().unwrap_or(snow_last);
                    if let Some((t0, t1)) = exposure {
                        keep_for_matte(&mut matte_snow, &ev, t0 - look, t1 + look);
                    }
                }
                None => {
                    snow_done = true;
                    c.finish_snow();
                }
            }
        } else if !bg_done {
            match bg
                .next_batch(batch)
                .with_context(|| a.background.display().to_string())?
            {
                Some(ev) => {
                    c.push_background(&ev)
                        .with_context(|| format!("{}", a.background.display()))?;
                    bg_last = ev.t.last().copied().unwrap_or(bg_last);
                }
                None => {
                    bg_done = true;
                    c.finish_background();
                }
            }
        } else {
            break;
        }
        c.process(&mut out);
        w.write(&out)?;
        out.clear_events();
    }
    c.finish(&mut out);
    w.write(&out)?;
    let counts = c.counts();
    if let (Some((t0, t1)), Some(path)) = (exposure, &a.matte) {
        write_matte(path, &matte_snow, frame.size, t0, t1, &params)?;
    }
    // The output's `ms_to_idx` serves windows up to the background's end: its last event
    // + 1 µs, or as far as a DSEC background's own `ms_to_idx` reaches.
    let bg_end = [
        (bg_last > i64::MIN).then(|| bg_last.saturating_add(1)),
        bg_dsec.and_then(|(_, end)| end),
    ];
    let written = w.finish(bg_end.into_iter().flatten().max())?;
    print_counts(counts, written);
    Ok(())
}

fn params(a: &CompositeArgs) -> Result<CompositeParams> {
    let blend: Blend = a.blend.parse().map_err(anyhow::Error::msg)?;
    let polarity: Polarity = a.polarity.parse().map_err(anyhow::Error::msg)?;
    Ok(CompositeParams {
        contrast: a.contrast,
        overlap_window_us: a.overlap_window_us,
        max_occlusion_us: a.max_occlusion_us,
        alpha: a.alpha,
        blend,
        polarity,
        refractory_us: a.refractory_us,
        thinning: a
            .seed
            .map(|s| ThinningKey::new(s, a.sequence.clone(), a.sample.clone())),
    })
}

fn load_frame(a: &CompositeArgs) -> Result<Frame> {
    let lum = images::read_grey(&a.luminance)?;
    let (w, h) = lum.dims();
    let (Ok(wu), Ok(hu)) = (u16::try_from(w), u16::try_from(h)) else {
        bail!(
            "{}: {w} x {h} is larger than a sensor can be (65535 x 65535 at most)",
            a.luminance.display()
        );
    };
    let size = SensorSize::new(wu, hu);
    let brightness = match (&a.brightness, a.brightness_value) {
        (Some(p), _) => images::read_grey_sized(p, (w, h))?.data,
        (None, Some(v)) => {
            if !(0.0..=1.0).contains(&v) {
                bail!("--brightness-value {v}: snow brightness must be in [0, 1]");
            }
            vec![v; size.pixels()]
        }
        (None, None) => bail!("give --brightness B.png or --brightness-value V"),
    };
    let keep_probability = match &a.keep_probability {
        Some(p) => Some(images::read_grey_sized(p, (w, h))?.data),
        None => None,
    };
    Ok(Frame {
        size,
        luminance: lum.data,
        brightness,
        keep_probability,
    })
}

fn parse_exposure(s: &str) -> Result<(i64, i64)> {
    let err = || anyhow::anyhow!("--exposure `{s}`: expected T0:T1 in absolute µs with T1 > T0");
    let (a, b) = s.split_once(':').ok_or_else(err)?;
    let t0: i64 = a.trim().parse().map_err(|_| err())?;
    let t1: i64 = b.trim().parse().map_err(|_| err())?;
    if t1 <= t0 {
        return Err(err());
    }
    Ok((t0, t1))
}

/// Open an event file; a size the file declares (non-HDF5 formats) must be the sensor's.
fn open(path: &Path, size: SensorSize) -> Result<Box<dyn EventSource>> {
    let src = open_events(path, &OpenOptions::default())?;
    let declares = !snowkey::io::detect::is_hdf5_file(path)?;
    if let (true, Some(s)) = (declares, src.sensor_size()) {
        if s != size {
            bail!(
                "{}: sensor is {s} but the luminance image is {size}; all inputs must be in \
                 the same target frame",
                path.display()
            );
        }
    }
    Ok(src)
}

/// `t_offset` of a DSEC-layout background file (None for other formats).
/// A DSEC background's `t_offset` and the end of the windows its `ms_to_idx` serves
/// (`t_offset + 1000 (len - 1)` µs; `None` for an empty table); `None` for other formats.
fn dsec_span(path: &Path) -> Result<Option<(i64, Option<i64>)>> {
    if !snowkey::io::detect::is_hdf5_file(path)? {
        return Ok(None);
    }
    match snowkey::io::detect::hdf5_kind(path)? {
        "dsec" => {
            let f = DsecEventFile::open(path)?;
            let off = f.t_offset();
            let n = f.ms_to_idx().len() as i64;
            let end = (n > 0).then(|| off.saturating_add((n - 1) * 1000));
            Ok(Some((off, end)))
        }
        _ => Ok(None),
    }
}

fn keep_for_matte(dst: &mut Events, ev: &Events, a: i64, b: i64) {
    let r = ev.window_range(Micros(a), Micros(b.saturating_add(1)));
    dst.extend_from(&ev.slice(r));
}

fn write_matte(
    path: &Path,
    snow: &Events,
    size: SensorSize,
    t0: i64,
    t1: i64,
    p: &CompositeParams,
) -> Result<()> {
    let m = presence::coverage_matte(snow, size, Micros(t0), Micros(t1), p.presence());
    images::write_grey16_raw(path, size.width as usize, size.height as usize, &m)?;
    Ok(())
}

/// Creates the DSEC writer at the first output batch, so that `t_offset` can be the
/// background's or the first output event's time, whichever is earlier.
struct OutWriter {
    path: PathBuf,
    bg_offset: Option<i64>,
    compression: Compression,
    w: Option<DsecWriter>,
}

impl OutWriter {
    fn new(path: &Path, bg_offset: Option<i64>, compression: Compression) -> Self {
        Self {
            path: path.to_path_buf(),
            bg_offset,
            compression,
            w: None,
        }
    }

    fn writer(&mut self, first: Option<i64>) -> Result<&mut DsecWriter> {
        if self.w.is_none() {
            let t_offset = match (self.bg_offset, first) {
                (Some(o), Some(f)) => Some(o.min(f)),
                (o, f) => o.or(f),
            };
            let opts = DsecWriteOptions {
                t_offset,
                with_label: true,
                compression: self.compression,
                ..Default::default()
            };
            self.w = Some(DsecWriter::create(&self.path, opts)?);
        }
        Ok(self.w.as_mut().expect("writer was just created"))
    }

    fn write(&mut self, out: &Composited) -> Result<()> {
        if out.is_empty() {
            return Ok(());
        }
        let first = out.events.t.first().copied();
        self.writer(first)?.write(&out.events, Some(&out.labels))?;
        Ok(())
    }

    /// Close the file; `ms_to_idx` covers windows up to `end` (absolute µs, exclusive).
    fn finish(mut self, end: Option<i64>) -> Result<u64> {
        self.writer(None)?;
        let mut w = self.w.take().expect("writer exists");
        if let Some(end) = end {
            w.cover_until(end);
        }
        let n = w.len();
        w.finish()?;
        Ok(n)
    }
}

fn print_counts(c: Counts, written: u64) {
    let mut v = serde_json::to_value(c).unwrap_or_default();
    if let Some(m) = v.as_object_mut() {
        m.insert("events_written".into(), written.into());
    }
    println!("{v}");
}
