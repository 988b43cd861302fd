//! The synthetic driving-scene generator: a textured 3D street seen from a car driving at
//! constant speed, written as a DSEC sequence (raw distorted events with their rectify
//! map, rectified 1440 x 1080 frames, timestamps, exposures, `cam_to_cam.yaml`) plus the
//! true depth of the event view. See docs/simulate-scene.md.
//!
//! Pipeline: [`SceneConfig`] -> [`generate_sequence`]: build the street from the seed
//! ([`geometry`]), then stream the event view (ray cast per raw pixel at `dt_us` steps,
//! log luminance fed to the shared [`EventCamera`]) into `events.h5`, then render each
//! frame (motion-blurred over its exposure) and its depth map.

pub mod calib;
pub mod geometry;
pub mod raycast;
pub mod render;
pub mod shade;
pub mod texture;
pub mod writer;

use super::{sub_seed, CameraParams, EventCamera, SimError};
use crate::events::{Events, Micros};
use crate::io::dsec::{write_rectify_map, DsecWriteOptions, DsecWriter, RectifyMap, DSEC_SENSOR};
use crate::io::IoError;
use calib::SceneCalibration;
use geometry::{generate_street, Trajectory, V3};
use rand::{Rng, SeedableRng};
use render::{SceneModel, View};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Errors of the scene generator. Parameter errors name the CLI flag.
#[derive(Debug, Error)]
pub enum SceneError {
    #[error("{flag}: invalid value {value}: {reason}")]
    Invalid {
        flag: &'static str,
        value: String,
        reason: &'static str,
    },
    #[error("{}: {what}", path.display())]
    Exists { path: PathBuf, what: &'static str },
    #[error("{}: {source}", path.display())]
    Os {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: cannot encode PNG: {message}", path.display())]
    Png { path: PathBuf, message: String },
    #[error(transparent)]
    Io(#[from] IoError),
    #[error(transparent)]
    Sim(#[from] SimError),
}

fn invalid(flag: &'static str, v: impl std::fmt::Display, reason: &'static str) -> SceneError {
    SceneError::Invalid {
        flag,
        value: v.to_string(),
        reason,
    }
}

/// Every parameter of a synthetic sequence (the CLI flags of `snowkey simulate scene`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SceneConfig {
    /// Number of frames (`--frames`).
    pub frames: u32,
    /// Frame rate in Hz (`--fps`).
    pub fps: f64,
    /// Night variant (`--night`).
    pub night: bool,
    /// Seed of the street layout, the sun and the camera noise (`--seed`).
    pub seed: u64,
    /// Forward speed of the car, m/s (`--speed-mps`).
    pub speed_mps: f64,
    /// Yaw rate of a slight constant turn, degrees per second, positive to the right
    /// (`--yaw-rate-dps`).
    pub yaw_rate_dps: f64,
    /// Frame exposure, µs (`--exposure-us`).
    pub exposure_us: i64,
    /// Time step of the event view's rendering, µs (`--dt-us`).
    pub dt_us: i64,
    /// Sub-frames averaged over each exposure for motion blur (`--blur-samples`).
    pub blur_samples: u32,
    /// Absolute time of the sequence start = `t_offset` of events.h5, µs (`--t0-us`).
    pub t0_us: i64,
    /// Height of the event camera above the road, m (`--camera-height-m`).
    pub camera_height_m: f64,
    /// Downward pitch of the rig, degrees (`--pitch-deg`).
    pub pitch_deg: f64,
    /// The event-camera model (thresholds, noise, refractory period).
    pub camera: CameraParams,
    /// Compression of events.h5 (`--compression`); not part of the scene description.
    #[serde(skip)]
    pub compression: crate::io::Compression,
}

impl Default for SceneConfig {
    fn default() -> Self {
        Self {
            frames: 20,
            fps: 20.0,
            night: false,
            seed: 0,
            speed_mps: 8.0,
            yaw_rate_dps: 2.0,
            exposure_us: 8000,
            dt_us: 1000,
            blur_samples: 2,
            t0_us: 50_000_000_000,
            camera_height_m: 1.35,
            pitch_deg: 1.5,
            camera: CameraParams::default(),
            compression: crate::io::Compression::DEFAULT,
        }
    }
}

impl SceneConfig {
    /// Check every value; errors name the flag and the allowed range.
    pub fn validate(&self) -> Result<(), SceneError> {
        let c = self;
        if !(1..=100_000).contains(&c.frames) {
            return Err(invalid("--frames", c.frames, "must be 1..=100000"));
        }
        if !(c.fps.is_finite() && c.fps > 0.0 && c.fps <= 1000.0) {
            return Err(invalid("--fps", c.fps, "must be in (0, 1000]"));
        }
        let period = self.period_us();
        if c.exposure_us < 1 || c.exposure_us >= period {
            return Err(invalid(
                "--exposure-us",
                c.exposure_us,
                "must be >= 1 and shorter than the frame period",
            ));
        }
        if !(50..=20_000).contains(&c.dt_us) {
            return Err(invalid("--dt-us", c.dt_us, "must be 50..=20000 µs"));
        }
        if !(1..=32).contains(&c.blur_samples) {
            return Err(invalid("--blur-samples", c.blur_samples, "must be 1..=32"));
        }
        if !(c.speed_mps.is_finite() && (0.0..=40.0).contains(&c.speed_mps)) {
            return Err(invalid(
                "--speed-mps",
                c.speed_mps,
                "must be in [0, 40] m/s",
            ));
        }
        if !(c.yaw_rate_dps.is_finite() && c.yaw_rate_dps.abs() <= 10.0) {
            return Err(invalid(
                "--yaw-rate-dps",
                c.yaw_rate_dps,
                "must be in [-10, 10] degrees per second",
            ));
        }
        if !(c.camera_height_m.is_finite() && (0.3..=3.0).contains(&c.camera_height_m)) {
            return Err(invalid(
                "--camera-height-m",
                c.camera_height_m,
                "must be in [0.3, 3] m",
            ));
        }
        if !(c.pitch_deg.is_finite() && c.pitch_deg.abs() <= 15.0) {
            return Err(invalid(
                "--pitch-deg",
                c.pitch_deg,
                "must be in [-15, 15] degrees",
            ));
        }
        if c.t0_us < 0 || c.t0_us > i64::MAX / 4 {
            return Err(invalid(
                "--t0-us",
                c.t0_us,
                "must be a non-negative time in µs",
            ));
        }
        let tl = self.timeline();
        if tl.t_end.0 - tl.t0.0 > u32::MAX as i64 {
            return Err(invalid(
                "--frames",
                c.frames,
                "the sequence is longer than DSEC's u32 µs event times allow",
            ));
        }
        c.camera.validate()?;
        Ok(())
    }

    /// Frame period in µs (rounded).
    pub fn period_us(&self) -> i64 {
        (1e6 / self.fps).round() as i64
    }

    /// The sequence's clock: frame mid-exposure times, exposure windows and event span.
    pub fn timeline(&self) -> Timeline {
        let t0 = self.t0_us;
        let period = self.period_us();
        let e = self.exposure_us;
        let lead = period / 2;
        let mid: Vec<Micros> = (0..self.frames as i64)
            .map(|i| Micros(t0 + lead + i * period))
            .collect();
        let exposures = mid
            .iter()
            .map(|m| (Micros(m.0 - e / 2), Micros(m.0 - e / 2 + e)))
            .collect();
        let last = mid.last().map_or(t0, |m| m.0);
        let tail = (period - lead).max(e.max(10_000));
        Timeline {
            t0: Micros(t0),
            t_end: Micros(last + tail),
            mid,
            exposures,
        }
    }
}

/// The clock of a sequence, absolute µs.
#[derive(Debug, Clone, PartialEq)]
pub struct Timeline {
    /// Start of the event stream (= `t_offset`).
    pub t0: Micros,
    /// End of the event stream (events lie in `(t0, t_end]`).
    pub t_end: Micros,
    /// Mid-exposure time of each frame (`images/timestamps.txt`).
    pub mid: Vec<Micros>,
    /// `[start, end]` of each exposure.
    pub exposures: Vec<(Micros, Micros)>,
}

/// What a finished run produced.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneSummary {
    pub path: PathBuf,
    pub events: u64,
    pub on_events: u64,
    pub frames: usize,
    pub timeline: Timeline,
    /// Wall time of the event pass and of the frame pass, seconds.
    pub seconds_events: f64,
    pub seconds_frames: f64,
}

/// Progress of [`generate_sequence`]: `done` of `total` units of `stage`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Progress {
    pub stage: &'static str,
    pub done: u64,
    pub total: u64,
}

/// Everything needed to render a sequence: calibration, views and the scene.
pub struct SceneSetup {
    pub config: SceneConfig,
    pub calibration: SceneCalibration,
    pub model: SceneModel,
    pub timeline: Timeline,
}

impl SceneSetup {
    /// Build the street and the drive from the config's seed (checks the config).
    pub fn new(config: &SceneConfig) -> Result<Self, SceneError> {
        config.validate()?;
        let timeline = config.timeline();
        let duration = (timeline.t_end.0 - timeline.t0.0) as f32 * 1e-6;
        let length = config.speed_mps as f32 * duration;
        let street_seed = sub_seed(config.seed, &["scene", "street"]);
        let street = generate_street(street_seed, 0.0, length);
        let mut rng =
            rand_chacha::ChaCha8Rng::seed_from_u64(sub_seed(config.seed, &["scene", "sun"]));
        let side: f32 = if rng.random_bool(0.5) { -1.0 } else { 1.0 };
        let elev = rng.random_range(28.0f32..50.0).to_radians();
        let az = rng.random_range(30.0f32..70.0).to_radians();
        let sun = V3::new(
            side * elev.cos() * az.sin(),
            elev.sin(),
            elev.cos() * az.cos(),
        );
        let trajectory = Trajectory {
            start: V3::new(1.6, config.camera_height_m as f32, 0.0),
            speed_mps: config.speed_mps as f32,
            turn_rad: (config.yaw_rate_dps as f32 * duration).to_radians(),
            duration_s: duration,
            pitch: (config.pitch_deg as f32).to_radians(),
        };
        Ok(Self {
            config: config.clone(),
            calibration: SceneCalibration::default(),
            model: SceneModel {
                street,
                trajectory,
                night: config.night,
                sun,
                sky_marker: None,
            },
            timeline,
        })
    }

    /// Seconds since the start of the sequence.
    pub fn secs(&self, t: Micros) -> f32 {
        ((t.0 - self.timeline.t0.0) as f64 * 1e-6) as f32
    }
}

/// Events are handed to the writer in batches of about this many.
const EVENT_BATCH: usize = 1 << 20;

/// Write the whole sequence to `dest` (a folder that does not exist or is empty, unless
/// `force`). Output appears at `dest` only when complete.
pub fn generate_sequence(
    config: &SceneConfig,
    dest: &Path,
    force: bool,
    progress: &mut dyn FnMut(Progress),
) -> Result<SceneSummary, SceneError> {
    let setup = SceneSetup::new(config)?;
    let staging = writer::Staging::new(dest, force)?;
    let cal = &setup.calibration;
    write_rectify_map(
        staging.path(writer::RECTIFY_MAP),
        &RectifyMap {
            size: DSEC_SENSOR,
            map: cal.rectify_map(),
        },
    )?;
    writer::write_text(&staging.path(writer::CALIBRATION), &cal.to_yaml())?;
    writer::write_text(
        &staging.path(writer::TIMESTAMPS),
        &writer::timestamps_text(&setup.timeline.mid),
    )?;
    writer::write_text(
        &staging.path(writer::EXPOSURES),
        &writer::exposures_text(&setup.timeline.exposures),
    )?;
    let t = std::time::Instant::now();
    let (events, on_events) = write_events(&setup, &staging.path(writer::EVENTS), progress)?;
    let seconds_events = t.elapsed().as_secs_f64();
    let t = std::time::Instant::now();
    write_frames(&setup, &staging, progress)?;
    let seconds_frames = t.elapsed().as_secs_f64();
    let path = staging.commit()?;
    Ok(SceneSummary {
        path,
        events,
        on_events,
        frames: setup.timeline.mid.len(),
        timeline: setup.timeline,
        seconds_events,
        seconds_frames,
    })
}

/// Times at which the event view is rendered: `t0, t0 + dt, ...`, the last one `t_end`.
pub fn event_steps(tl: &Timeline, dt: i64) -> Vec<Micros> {
    let mut v: Vec<Micros> = (0..)
        .map(|k| Micros(tl.t0.0 + k * dt))
        .take_while(|t| t.0 < tl.t_end.0)
        .collect();
    v.push(tl.t_end);
    v
}

/// Render the event view step by step, feed the camera model and stream to `events.h5`.
/// Rendering of the next step overlaps the camera update of the current one.
fn write_events(
    setup: &SceneSetup,
    path: &Path,
    progress: &mut dyn FnMut(Progress),
) -> Result<(u64, u64), SceneError> {
    let view = View::event_raw(&setup.calibration);
    let n = view.width * view.height;
    let params = setup.config.camera;
    let mut cam = EventCamera::new(
        DSEC_SENSOR,
        params,
        sub_seed(setup.config.seed, &["scene", "camera"]),
    )?;
    let opts = DsecWriteOptions {
        t_offset: Some(setup.timeline.t0.0),
        compression: setup.config.compression,
        ..DsecWriteOptions::default()
    };
    let mut out = DsecWriter::create(path, opts)?;
    // Events lie in `(t0, t_end]`: `ms_to_idx` serves windows up to `t_end + 1`.
    out.cover_until(setup.timeline.t_end.0 + 1);
    let steps = event_steps(&setup.timeline, setup.config.dt_us);
    let eps = params.log_eps;
    let (mut cur, mut next) = (vec![0f32; n], vec![0f32; n]);
    setup
        .model
        .render_log_luma(&view, setup.secs(steps[0]), eps, &mut cur);
    let mut buf = Events::with_capacity(EVENT_BATCH + n / 4);
    let (mut total, mut on) = (0u64, 0u64);
    for k in 0..steps.len() {
        let (stepped, ()) = rayon::join(
            || cam.step(steps[k], &cur, &mut buf),
            || {
                if let Some(&t) = steps.get(k + 1) {
                    setup
                        .model
                        .render_log_luma(&view, setup.secs(t), eps, &mut next);
                }
            },
        );
        stepped?;
        std::mem::swap(&mut cur, &mut next);
        if buf.len() >= EVENT_BATCH || k + 1 == steps.len() {
            total += buf.len() as u64;
            on += buf.p.iter().map(|&p| p as u64).sum::<u64>();
            out.write(&buf, None)?;
            buf.clear();
        }
        progress(Progress {
            stage: "events",
            done: k as u64 + 1,
            total: steps.len() as u64,
        });
    }
    out.finish()?;
    Ok((total, on))
}

/// Render every frame (motion blur over its exposure) and its depth map.
fn write_frames(
    setup: &SceneSetup,
    staging: &writer::Staging,
    progress: &mut dyn FnMut(Progress),
) -> Result<(), SceneError> {
    let cal = &setup.calibration;
    let fview = View::frame_rect1(cal);
    let dview = View::event_rect(cal);
    let mut rgb = vec![[0f32; 3]; fview.width * fview.height];
    let mut bytes = vec![0u8; fview.width * fview.height * 3];
    let mut depth = vec![0f32; dview.width * dview.height];
    let nb = setup.config.blur_samples;
    let total = setup.timeline.mid.len() as u64;
    for (i, (&mid, &(a, b))) in setup
        .timeline
        .mid
        .iter()
        .zip(&setup.timeline.exposures)
        .enumerate()
    {
        rgb.iter_mut().for_each(|c| *c = [0.0; 3]);
        for j in 0..nb {
            let t = a.0 as f64 + (b.0 - a.0) as f64 * (j as f64 + 0.5) / nb as f64;
            let s = ((t - setup.timeline.t0.0 as f64) * 1e-6) as f32;
            setup
                .model
                .accumulate_rgb(&fview, s, 1.0 / nb as f32, &mut rgb);
        }
        render::to_srgb_bytes(&rgb, &mut bytes);
        let png = staging.path(&format!(
            "{}/{}",
            writer::FRAMES_DIR,
            writer::frame_name(i, "png")
        ));
        writer::write_png(&png, fview.width as u32, fview.height as u32, &bytes)?;
        setup
            .model
            .render_depth(&dview, setup.secs(mid), &mut depth);
        let exr = staging.path(&format!(
            "{}/{}",
            writer::DEPTH_DIR,
            writer::frame_name(i, "exr")
        ));
        crate::io::images::write_exr_z(&exr, dview.width, dview.height, &depth)?;
        progress(Progress {
            stage: "frames",
            done: i as u64 + 1,
            total,
        });
    }
    Ok(())
}
