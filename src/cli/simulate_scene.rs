//! `snowkey simulate scene`: argument handling of the driving-scene generator (the work
//! is in `snowkey::simulate::scene`).

use super::CameraArgs;
use anyhow::Context;
use snowkey::simulate::scene::{generate_sequence, Progress, SceneConfig};
use std::io::IsTerminal;
use std::path::PathBuf;

/// Arguments of `snowkey simulate scene` (see docs/simulate-scene.md).
#[derive(Debug, clap::Args)]
pub struct SceneArgs {
    /// Root folder; the sequence is written to DIR/NAME in DSEC's layout.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Sequence folder name.
    #[arg(long, default_value = "zurich_sim_00_a")]
    pub name: String,
    /// Number of frames.
    #[arg(long, default_value_t = 20)]
    pub frames: u32,
    /// Frame rate, Hz.
    #[arg(long, default_value_t = 20.0)]
    pub fps: f64,
    /// Night: dark ambient, lit windows, street lamps with glow, headlights.
    #[arg(long)]
    pub night: bool,
    /// Seed of the street layout, the sun and the camera noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Forward speed of the car, m/s.
    #[arg(long, default_value_t = 8.0)]
    pub speed_mps: f64,
    /// Yaw rate of a slight constant turn, degrees per second (positive turns right).
    #[arg(long, default_value_t = 2.0, allow_negative_numbers = true)]
    pub yaw_rate_dps: f64,
    /// Frame exposure, µs.
    #[arg(long, default_value_t = 8000)]
    pub exposure_us: i64,
    /// Time step of the event view's rendering, µs.
    #[arg(long, default_value_t = 1000)]
    pub dt_us: i64,
    /// Sub-frames averaged over the exposure (motion blur); 1 = none.
    #[arg(long, default_value_t = 2)]
    pub blur_samples: u32,
    /// Absolute start time of the sequence (t_offset of events.h5), µs.
    #[arg(long, default_value_t = 50_000_000_000)]
    pub t0_us: i64,
    /// Height of the event camera above the road, m.
    #[arg(long, default_value_t = 1.35)]
    pub camera_height_m: f64,
    /// Downward pitch of the rig, degrees.
    #[arg(long, default_value_t = 1.5, allow_negative_numbers = true)]
    pub pitch_deg: f64,
    /// Replace DIR/NAME if it exists and is not empty.
    #[arg(long)]
    pub force: bool,
    #[command(flatten)]
    pub camera: CameraArgs,
    #[command(flatten)]
    pub compression: crate::cli::CompressionArg,
}

impl SceneArgs {
    pub fn config(&self) -> SceneConfig {
        SceneConfig {
            frames: self.frames,
            fps: self.fps,
            night: self.night,
            seed: self.seed,
            speed_mps: self.speed_mps,
            yaw_rate_dps: self.yaw_rate_dps,
            exposure_us: self.exposure_us,
            dt_us: self.dt_us,
            blur_samples: self.blur_samples,
            t0_us: self.t0_us,
            camera_height_m: self.camera_height_m,
            pitch_deg: self.pitch_deg,
            camera: self.camera.params(),
            compression: self.compression.compression.unwrap_or_default(),
        }
    }
}

fn check_name(name: &str) -> anyhow::Result<()> {
    let ok = !name.is_empty()
        && name != "."
        && name != ".."
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'));
    if ok {
        Ok(())
    } else {
        anyhow::bail!(
            "--name: invalid value {name:?}: use letters, digits, '_', '-' or '.' (a folder name)"
        )
    }
}

/// Progress: an indicatif bar on a terminal, plain lines every 10 % per stage otherwise.
struct Bar {
    bar: Option<indicatif::ProgressBar>,
    stage: &'static str,
    next_pct: u64,
}

impl Bar {
    fn update(&mut self, p: Progress) {
        if p.stage != self.stage {
            self.stage = p.stage;
            self.next_pct = 10;
            if let Some(b) = &self.bar {
                b.set_length(p.total);
                b.set_message(p.stage);
            }
        }
        let pct = p.done * 100 / p.total.max(1);
        if let Some(b) = &self.bar {
            b.set_position(p.done);
        } else if pct >= self.next_pct {
            eprintln!(
                "simulate scene: {} {pct}% ({}/{})",
                p.stage, p.done, p.total
            );
            self.next_pct = pct / 10 * 10 + 10;
        }
    }
}

pub fn run(args: SceneArgs) -> anyhow::Result<()> {
    check_name(&args.name)?;
    let config = args.config();
    let dest = args.out.join(&args.name);
    let bar = std::io::stderr().is_terminal().then(|| {
        let b = indicatif::ProgressBar::new(1);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "simulate scene {msg} [{bar:40}] {pos}/{len} (eta {eta})",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    });
    let mut bar = Bar {
        bar,
        stage: "",
        next_pct: 10,
    };
    let wall = std::time::Instant::now();
    let result = generate_sequence(&config, &dest, args.force, &mut |p| bar.update(p));
    if let Some(b) = &bar.bar {
        b.finish_and_clear();
    }
    let s = result.with_context(|| format!("simulate scene: {}", dest.display()))?;
    let secs = wall.elapsed().as_secs_f64();
    let dur = (s.timeline.t_end.0 - s.timeline.t0.0) as f64 * 1e-6;
    eprintln!(
        "wrote {}: {} frames, {} events over {:.3} s ({:.1} % ON), {} in {:.1} s \
         (events {:.1} s, {:.2e} events/s; frames {:.1} s)",
        s.path.display(),
        s.frames,
        s.events,
        dur,
        100.0 * s.on_events as f64 / (s.events.max(1)) as f64,
        if config.night { "night" } else { "day" },
        secs,
        s.seconds_events,
        s.events as f64 / s.seconds_events.max(1e-9),
        s.seconds_frames,
    );
    Ok(())
}
