//! The snowfall recorder: flakes falling in front of a black screen, rendered as log
//! intensity every `step` and seen through the [`EventCamera`]. Streaming: events go to a
//! sink in time chunks, so memory does not grow with the duration. Deterministic given
//! [`SnowParams::seed`]; the output does not depend on the chunk length.
//!
//! Every parameter and its default is documented in docs/simulate.md.

pub mod flakes;
pub mod physics;
pub mod render;

use super::camera::{CameraParams, EventCamera};
use super::{sub_seed, SimError};
use crate::events::{Events, Micros, SensorSize};
use flakes::{Flake, Gusts};
pub use physics::{Light, Physics, Preset};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Parameters of the snowfall simulator (defaults in [`SnowParams::default`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SnowParams {
    /// Sensor size (`--width`, `--height`).
    pub size: SensorSize,
    /// Length of the recording (`--duration-ms`); events lie in `(start, start + duration]`.
    pub duration: Micros,
    /// Time of the first frame (`--start-us`).
    pub start: Micros,
    /// Seed of everything random (`--seed`).
    pub seed: u64,
    /// Rendering time step (`--step-us`).
    pub step: Micros,
    /// Sim time per batch handed to the sink (`--chunk-ms`).
    pub chunk: Micros,
    /// Mean number of flakes in view (`--density`).
    pub density: f64,
    /// Flake radius range at depth 1, pixels, log-uniform (`--flake-size MIN:MAX`).
    pub flake_size: (f64, f64),
    /// Relative depth range, uniform (`--depth MIN:MAX`); size and speed scale as 1/depth.
    pub depth: (f64, f64),
    /// Fall speed at depth 1, px/s (`--speed`).
    pub speed: f64,
    /// Relative spread of the fall speed per flake (`--speed-jitter`), in [0, 1).
    pub speed_jitter: f64,
    /// Mean horizontal wind at depth 1, px/s, positive to the right (`--wind`).
    pub wind: f64,
    /// Gust amplitude added to the wind, px/s (`--gust`).
    pub gust: f64,
    /// Typical gust period, ms (`--gust-period-ms`).
    pub gust_period_ms: f64,
    /// Sideways flutter amplitude at depth 1, pixels (`--flutter`).
    pub flutter: f64,
    /// Mean flutter frequency, Hz (`--flutter-hz`).
    pub flutter_hz: f64,
    /// Defocus blur sigma at the nearest depth, pixels (`--blur`); 0 at the farthest.
    pub blur: f64,
    /// Peak flake brightness range in (0, 1] (`--brightness MIN:MAX`).
    pub brightness: (f64, f64),
    /// Intensity of the black screen (`--black-level`).
    pub black_level: f64,
    /// The event-camera model.
    pub camera: CameraParams,
    /// Snowfall from physics (`--snowfall`): when set, the flake population (number in
    /// view, sizes, distances, fall speeds, wind, flutter and defocus) is derived from the
    /// rate and the set-up, and `density`, `flake_size`, `depth`, `speed`, `speed_jitter`,
    /// `wind`, `gust`, `flutter` and `blur` are not used ([`SnowParams::effective`]).
    pub physics: Option<Physics>,
}

impl Default for SnowParams {
    fn default() -> Self {
        Self {
            size: SensorSize::new(1280, 720),
            duration: Micros(1_000_000),
            start: Micros(0),
            seed: 0,
            step: Micros(200),
            chunk: Micros(10_000),
            density: 150.0,
            flake_size: (0.8, 4.0),
            depth: (0.6, 3.0),
            speed: 450.0,
            speed_jitter: 0.2,
            wind: 60.0,
            gust: 120.0,
            gust_period_ms: 800.0,
            flutter: 1.5,
            flutter_hz: 1.5,
            blur: 2.0,
            brightness: (0.5, 1.0),
            black_level: 0.002,
            camera: CameraParams::default(),
            physics: None,
        }
    }
}

fn check(
    ok: bool,
    flag: &'static str,
    v: impl std::fmt::Display,
    why: &str,
) -> Result<(), SimError> {
    if ok {
        Ok(())
    } else {
        Err(SimError::invalid(flag, v, why))
    }
}

fn range_str(r: (f64, f64)) -> String {
    format!("{}:{}", r.0, r.1)
}

impl SnowParams {
    /// Check every value; errors name the CLI flag.
    pub fn validate(&self) -> Result<(), SimError> {
        if let Some(ph) = &self.physics {
            ph.validate()?;
            let n = ph.flakes_in_view(self.size.width, self.size.height);
            check(
                n <= 1e6,
                "--snowfall",
                format!("{} mm/h", ph.rate_mm_h),
                &format!("gives {n:.0} flakes in view, at most 1e6 (lower the rate or --screen-m)"),
            )?;
            let b = ph.blur_near_px(self.size.width);
            check(
                b <= 100.0,
                "--aperture-mm",
                ph.aperture_mm,
                &format!("gives a defocus blur of {b:.0} px at --near-m, at most 100"),
            )?;
            let eff = self.effective();
            eff.validate_timing()?;
            eff.validate_flakes()?;
            eff.validate_motion()?;
            return eff.camera.validate();
        }
        self.validate_timing()?;
        self.validate_flakes()?;
        self.validate_motion()?;
        self.camera.validate()
    }

    fn validate_timing(&self) -> Result<(), SimError> {
        check(
            self.size.width > 0,
            "--width",
            self.size.width,
            "must be at least 1",
        )?;
        check(
            self.size.height > 0,
            "--height",
            self.size.height,
            "must be at least 1",
        )?;
        let ms = |m: Micros| format!("{} ms", m.0 as f64 / 1000.0);
        check(
            self.duration.0 > 0,
            "--duration-ms",
            ms(self.duration),
            "must be > 0",
        )?;
        check(self.start.0 >= 0, "--start-us", self.start, "must be >= 0")?;
        check(
            self.step.0 > 0,
            "--step-us",
            self.step,
            "must be > 0 (e.g. 100-250)",
        )?;
        check(
            self.chunk.0 > 0,
            "--chunk-ms",
            ms(self.chunk),
            "must be > 0",
        )?;
        Ok(())
    }

    fn validate_flakes(&self) -> Result<(), SimError> {
        let fin = |v: f64| v.is_finite();
        let d = self.density;
        check(fin(d) && d >= 0.0, "--density", d, "must be a number >= 0")?;
        check(d <= 1e6, "--density", d, "at most 1e6 flakes in view")?;
        let (r0, r1) = self.flake_size;
        let fs = range_str(self.flake_size);
        check(
            fin(r0) && fin(r1) && r0 > 0.0,
            "--flake-size",
            &fs,
            "radii must be > 0",
        )?;
        check(r0 <= r1, "--flake-size", &fs, "MIN must not exceed MAX")?;
        check(r1 <= 200.0, "--flake-size", &fs, "radius at most 200 px")?;
        let (d0, d1) = self.depth;
        let ds = range_str(self.depth);
        check(
            fin(d0) && fin(d1) && d0 > 0.0,
            "--depth",
            &ds,
            "depths must be > 0",
        )?;
        check(d0 <= d1, "--depth", &ds, "MIN must not exceed MAX")?;
        let (b0, b1) = self.brightness;
        let bs = range_str(self.brightness);
        let ok = fin(b0) && fin(b1) && b0 > 0.0 && b1 <= 1.0;
        check(ok, "--brightness", &bs, "values must be in (0, 1]")?;
        check(b0 <= b1, "--brightness", &bs, "MIN must not exceed MAX")?;
        let bl = self.black_level;
        check(
            fin(bl) && (0.0..1.0).contains(&bl),
            "--black-level",
            bl,
            "must be in [0, 1)",
        )
    }

    fn validate_motion(&self) -> Result<(), SimError> {
        let fin = |v: f64| v.is_finite();
        let sp = self.speed;
        check(fin(sp) && sp > 0.0, "--speed", sp, "must be > 0 px/s")?;
        let j = self.speed_jitter;
        check(
            fin(j) && (0.0..1.0).contains(&j),
            "--speed-jitter",
            j,
            "must be in [0, 1)",
        )?;
        check(fin(self.wind), "--wind", self.wind, "must be finite")?;
        let g = self.gust;
        check(fin(g) && g >= 0.0, "--gust", g, "must be >= 0")?;
        let gp = self.gust_period_ms;
        check(fin(gp) && gp > 0.0, "--gust-period-ms", gp, "must be > 0")?;
        let fl = self.flutter;
        check(fin(fl) && fl >= 0.0, "--flutter", fl, "must be >= 0")?;
        let fh = self.flutter_hz;
        check(fin(fh) && fh >= 0.0, "--flutter-hz", fh, "must be >= 0")?;
        let b = self.blur;
        check(
            fin(b) && (0.0..=100.0).contains(&b),
            "--blur",
            b,
            "must be in [0, 100]",
        )
    }
}

impl SnowParams {
    /// The parameters the simulator runs with: these, or with [`SnowParams::physics`] set,
    /// the flake population derived from it (the lens focal length `f` in pixels turns
    /// metres at 1 m into pixels: sizes, speeds, wind and flutter are given "at depth 1",
    /// i.e. at 1 m, and the depth range is the lit volume in metres).
    pub fn effective(&self) -> SnowParams {
        let Some(ph) = &self.physics else {
            return self.clone();
        };
        let (w, h) = (self.size.width, self.size.height);
        let f = ph.focal(w);
        SnowParams {
            density: ph.flakes_in_view(w, h),
            depth: (ph.near_m, ph.screen_m),
            // Fall speed at 1 m of a flake falling at 1 m/s; each flake scales it by its own
            // speed in m/s (flakes::draw_flake).
            speed: f,
            speed_jitter: ph.speed_scatter,
            wind: f * ph.wind_m_s,
            gust: f * ph.gust_m_s,
            flutter: f * ph.flutter_m,
            blur: ph.blur_near_px(w),
            ..self.clone()
        }
    }
}

/// The expected occluded-pixel fraction of a frame with exposure `exposure` (presence rule
/// of spec/compositing.md §4 with overlap window `overlap`), estimated from the flake
/// population without simulating: each flake in view occludes a streak as wide as the part
/// of its blob that crosses one contrast threshold against the screen, `2 sigma
/// sqrt(2 ln(peak / theta))` with `theta = (black + eps) (e^C - 1)`, and as long as that
/// width plus its image speed times `exposure + 2 overlap`; streaks overlap at random, so
/// the fraction is `1 - exp(-sum of areas / sensor area)`. Deterministic (fixed sample of
/// 8192 flakes drawn from the seed).
pub fn expected_occlusion(params: &SnowParams, exposure: Micros, overlap: Micros) -> f64 {
    let p = params.effective();
    let mut rng = ChaCha8Rng::seed_from_u64(sub_seed(p.seed, &["snow", "estimate"]));
    let c = p.camera.contrast_on.min(p.camera.contrast_off) as f64;
    let theta = (p.black_level + p.camera.log_eps as f64) * (c.exp() - 1.0);
    let span = (exposure.0 + 2 * overlap.0).max(0) as f64 * 1e-6;
    let m = 8192;
    let mut area = 0.0;
    for _ in 0..m {
        let fl = flakes::draw_flake(&mut rng, &p, false);
        let s = render::sigma(&fl, &p);
        let r = fl.radius_px();
        let peak = (fl.brightness * (r * r / 2.0) / (s * s)).min(1.0);
        if peak <= theta {
            continue;
        }
        let width = (2.0 * s * (2.0 * (peak / theta).ln()).sqrt()).max(1.0);
        let (vx, vy) = flakes::velocity(&fl, p.wind);
        area += width * (width + vx.hypot(vy) * span);
    }
    let pixels = p.size.pixels() as f64;
    1.0 - (-(area / m as f64) * p.density / pixels).exp()
}

/// What a run produced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SnowSummary {
    pub events: u64,
    pub on: u64,
    pub off: u64,
    /// Flakes that entered the view after the start (respawns).
    pub flakes_entered: u64,
    /// Simulated time covered.
    pub duration: Micros,
}

/// Simulate a snowfall and hand time-sorted batches (one per `chunk` of sim time, possibly
/// empty ones skipped) to `sink`. Returns the totals.
pub fn simulate_snow(
    params: &SnowParams,
    sink: &mut dyn FnMut(Events) -> Result<(), SimError>,
) -> Result<SnowSummary, SimError> {
    params.validate()?;
    let eff = params.effective();
    let mut sim = Sim::new(&eff)?;
    let mut summary = SnowSummary {
        duration: params.duration,
        ..SnowSummary::default()
    };
    let end = params.start + params.duration;
    let mut batch = Events::new();
    let mut next_flush = params.start + params.chunk;
    let mut t = params.start;
    sim.frame(t, &mut batch)?;
    while t < end {
        t = Micros((t.0 + params.step.0).min(end.0));
        sim.frame(t, &mut batch)?;
        if t >= next_flush || t >= end {
            while next_flush <= t {
                next_flush = next_flush + params.chunk;
            }
            summary.events += batch.len() as u64;
            let on = batch.p.iter().filter(|&&p| p == 1).count() as u64;
            summary.on += on;
            summary.off += batch.len() as u64 - on;
            if !batch.is_empty() {
                sink(std::mem::take(&mut batch))?;
            }
        }
    }
    summary.flakes_entered = sim.entered;
    Ok(summary)
}

/// The whole recording in memory (for tests and short durations).
pub fn simulate_snow_to_events(params: &SnowParams) -> Result<Events, SimError> {
    let mut all = Events::new();
    simulate_snow(params, &mut |b| {
        all.extend_from(&b);
        Ok(())
    })?;
    Ok(all)
}

/// State of one run.
struct Sim<'a> {
    p: &'a SnowParams,
    rng: ChaCha8Rng,
    gusts: Gusts,
    flakes: Vec<Flake>,
    renderer: render::Renderer,
    camera: EventCamera,
    last_t: Option<Micros>,
    entered: u64,
}

impl<'a> Sim<'a> {
    fn new(p: &'a SnowParams) -> Result<Self, SimError> {
        let mut rng = ChaCha8Rng::seed_from_u64(sub_seed(p.seed, &["snow", "flakes"]));
        let mut grng = ChaCha8Rng::seed_from_u64(sub_seed(p.seed, &["snow", "gusts"]));
        let gusts = Gusts::new(&mut grng, p.gust_period_ms * 1e-3);
        let n = p.density.round() as usize;
        let flakes = (0..n)
            .map(|_| {
                let mut f = flakes::draw_flake(&mut rng, p, false);
                flakes::place_anywhere(&mut rng, &mut f, p);
                f
            })
            .collect();
        let camera = EventCamera::new(p.size, p.camera, sub_seed(p.seed, &["snow", "camera"]))?;
        Ok(Self {
            p,
            rng,
            gusts,
            flakes,
            renderer: render::Renderer::new(p),
            camera,
            last_t: None,
            entered: 0,
        })
    }

    fn wind_at(&self, t_s: f64) -> f64 {
        self.p.wind + self.p.gust * self.gusts.at(t_s)
    }

    /// Advance the flakes to `t`, render, and feed the camera.
    fn frame(&mut self, t: Micros, out: &mut Events) -> Result<(), SimError> {
        let t_s = t.as_secs_f64();
        if let Some(prev) = self.last_t {
            let dt = (t.0 - prev.0) as f64 * 1e-6;
            let wind = self.wind_at(t_s);
            for f in self.flakes.iter_mut() {
                let (vx, vy) = flakes::velocity(f, wind);
                f.x += vx * dt;
                f.y += vy * dt;
                if flakes::has_left(f, self.p) {
                    *f = flakes::draw_flake(&mut self.rng, self.p, true);
                    flakes::place_entering(&mut self.rng, f, self.p, wind);
                    self.entered += 1;
                }
            }
        }
        self.renderer.render(&self.flakes, self.p, t_s);
        if self.last_t.is_none() {
            self.camera.step(t, &self.renderer.log, out)?;
        } else {
            let r = &self.renderer;
            self.camera.step_pixels(t, &r.log, &r.changed, out)?;
        }
        self.last_t = Some(t);
        Ok(())
    }
}
