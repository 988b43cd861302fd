//! `snowkey render`.

use anyhow::Context;
use snowkey::stats::h5events::read_any;
use snowkey::stats::viz::{event_frame, sample_sheet, xyt, XytView};
use snowkey::stats::{read_rgb, save_png, scan};
use snowkey::{Events, Micros, SensorSize};
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    pub what: What,
}

/// Event file, time window and frame size shared by `events` and `xyt`.
#[derive(Debug, clap::Args)]
pub struct EventArgs {
    /// Event file: EVSnow sample .h5, DSEC events.h5, or any format `convert` reads.
    pub events: PathBuf,
    /// Window start, absolute µs (default: first event).
    #[arg(long)]
    pub t0: Option<i64>,
    /// Window end, absolute µs, exclusive (default: after the last event).
    #[arg(long)]
    pub t1: Option<i64>,
    /// Frame width (default: the image's, else 640, or larger if events lie outside).
    #[arg(long)]
    pub width: Option<u16>,
    /// Frame height (default like --width).
    #[arg(long)]
    pub height: Option<u16>,
    /// Output PNG.
    #[arg(long, short)]
    pub out: PathBuf,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ViewArg {
    Oblique,
    Slices,
}

#[derive(Debug, clap::Subcommand)]
pub enum What {
    /// Event frame (ON red, OFF blue) over an image or black.
    Events {
        #[command(flatten)]
        ev: EventArgs,
        /// Image to draw the events over (dimmed); sets the frame size.
        #[arg(long)]
        image: Option<PathBuf>,
    },
    /// x-y-t view of the window: an oblique projection or x-t / y-t slices.
    Xyt {
        #[command(flatten)]
        ev: EventArgs,
        #[arg(long, value_enum, default_value = "oblique")]
        view: ViewArg,
    },
    /// Sample sheet: snowy | events | ground truth | mask.
    Sheet {
        /// Dataset folder (EVSnow or DSEC-like layout).
        dataset: PathBuf,
        /// Sample as split/sequence/name.
        #[arg(long)]
        sample: String,
        /// Output PNG.
        #[arg(long, short)]
        out: PathBuf,
    },
}

fn window(a: &EventArgs) -> Option<(Micros, Micros)> {
    match (a.t0, a.t1) {
        (None, None) => None,
        (t0, t1) => Some((
            Micros(t0.unwrap_or(i64::MIN / 2)),
            Micros(t1.unwrap_or(i64::MAX / 2)),
        )),
    }
}

fn frame_size(a: &EventArgs, ev: &Events, image: Option<(u32, u32)>) -> anyhow::Result<SensorSize> {
    if let Some((w, h)) = image {
        let w = u16::try_from(w).context("image wider than 65535 pixels")?;
        let h = u16::try_from(h).context("image taller than 65535 pixels")?;
        return Ok(SensorSize::new(w, h));
    }
    let mx = ev.x.iter().max().map(|&v| v as u32 + 1).unwrap_or(0);
    let my = ev.y.iter().max().map(|&v| v as u32 + 1).unwrap_or(0);
    let w = a.width.unwrap_or(mx.max(640).min(u16::MAX as u32) as u16);
    let h = a.height.unwrap_or(my.max(480).min(u16::MAX as u32) as u16);
    Ok(SensorSize::new(w, h))
}

fn load(a: &EventArgs) -> anyhow::Result<Events> {
    if let (Some(t0), Some(t1)) = (a.t0, a.t1) {
        anyhow::ensure!(t1 > t0, "--t1 {t1} must be after --t0 {t0}");
    }
    Ok(read_any(&a.events, window(a))?.events)
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let (img, out) = match a.what {
        What::Events { ev, image } => {
            let events = load(&ev)?;
            let base = image.as_deref().map(read_rgb).transpose()?;
            let size = frame_size(&ev, &events, base.as_ref().map(|b| b.dimensions()))?;
            (event_frame(&events, size, base.as_ref())?, ev.out)
        }
        What::Xyt { ev, view } => {
            let events = load(&ev)?;
            let size = frame_size(&ev, &events, None)?;
            let t0 = ev.t0.map(Micros).or(events.first_t()).unwrap_or(Micros(0));
            let t1 = ev
                .t1
                .map(Micros)
                .or(events.last_t().map(|t| Micros(t.0 + 1)))
                .unwrap_or(Micros(1));
            let v = match view {
                ViewArg::Oblique => XytView::Oblique,
                ViewArg::Slices => XytView::Slices,
            };
            (xyt(&events, size, t0, t1, v)?, ev.out)
        }
        What::Sheet {
            dataset,
            sample,
            out,
        } => {
            let index = scan(&dataset)?;
            let s = index
                .samples
                .iter()
                .find(|s| s.id() == sample)
                .with_context(|| {
                    let ids: Vec<String> = index.samples.iter().take(5).map(|s| s.id()).collect();
                    format!(
                        "{}: no sample `{sample}` (samples look like: {})",
                        dataset.display(),
                        ids.join(", ")
                    )
                })?;
            (sample_sheet(s)?, out)
        }
    };
    save_png(&out, &img)?;
    println!(
        "wrote {} ({} x {})",
        out.display(),
        img.width(),
        img.height()
    );
    Ok(())
}
