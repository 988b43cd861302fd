//! Flakes: sizes, depths, fall velocities, wind gusts, flutter and respawning.
//!
//! Positions are in pixels of the sensor; a flake at depth `d` (relative, 1 = reference)
//! has radius `r / d`, falls at `speed * jitter / d` px/s and drifts sideways at
//! `(wind + gust(t)) / d` px/s, plus a sinusoidal flutter of amplitude `flutter / d`.

use super::SnowParams;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// One snowflake.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Flake {
    /// Centre without flutter, in pixels.
    pub x: f64,
    pub y: f64,
    /// Relative depth (larger is farther).
    pub depth: f64,
    /// Radius at depth 1, pixels.
    pub radius: f64,
    /// Peak brightness in [0, 1].
    pub brightness: f64,
    /// Fall speed at depth 1, px/s (`speed * jitter`, or from the flake's size).
    pub fall: f64,
    pub flutter_freq_hz: f64,
    pub flutter_phase: f64,
}

impl Flake {
    /// Radius on the sensor, pixels.
    pub fn radius_px(&self) -> f64 {
        self.radius / self.depth
    }

    /// Horizontal flutter offset at time `t_s` (seconds), pixels.
    pub fn flutter_dx(&self, p: &SnowParams, t_s: f64) -> f64 {
        p.flutter / self.depth
            * (std::f64::consts::TAU * self.flutter_freq_hz * t_s + self.flutter_phase).sin()
    }

    /// Rendered centre at time `t_s` (seconds).
    pub fn centre(&self, p: &SnowParams, t_s: f64) -> (f64, f64) {
        (self.x + self.flutter_dx(p, t_s), self.y)
    }
}

/// Wind gusts: a smooth random signal of unit scale made of a few sinusoids.
#[derive(Debug, Clone)]
pub struct Gusts {
    parts: Vec<(f64, f64, f64)>, // (amplitude, angular frequency rad/s, phase)
}

impl Gusts {
    pub fn new(rng: &mut ChaCha8Rng, period_s: f64) -> Self {
        let base = std::f64::consts::TAU / period_s.max(1e-6);
        let parts = (0..4)
            .map(|k| {
                let f = base * rng.random_range(0.5..1.5) * (1.0 + k as f64 * 0.7);
                let a = 1.0 / (1.0 + k as f64);
                (a, f, rng.random_range(0.0..std::f64::consts::TAU))
            })
            .collect::<Vec<_>>();
        Self { parts }
    }

    /// Gust factor in about [-1, 1] at time `t_s`.
    pub fn at(&self, t_s: f64) -> f64 {
        let norm: f64 = self.parts.iter().map(|p| p.0).sum();
        self.parts
            .iter()
            .map(|&(a, w, ph)| a * (w * t_s + ph).sin())
            .sum::<f64>()
            / norm
    }
}

/// Horizontal and vertical velocity (px/s) of a flake given the current wind (px/s).
pub fn velocity(f: &Flake, wind: f64) -> (f64, f64) {
    (wind / f.depth, f.fall / f.depth)
}

/// How far outside the frame a flake's footprint reaches, pixels.
pub fn extent(f: &Flake, p: &SnowParams) -> f64 {
    3.0 * super::render::sigma(f, p) + p.flutter / f.depth + 1.0
}

/// A new flake with random attributes, placed at `(0, 0)`. Flakes in view have depths
/// uniform in `depth` and speed factors uniform in `1 ± speed_jitter`. A flake that enters
/// (`entering`) is drawn in proportion to its speed (log-uniform depth, speed factor
/// weighted by itself), since faster flakes cross the view sooner: so the mixture in view
/// stays the same over the whole recording.
///
/// With [`SnowParams::physics`], sizes, distances and speeds follow the snowfall instead
/// ([`draw_physical`]).
pub fn draw_flake(rng: &mut ChaCha8Rng, p: &SnowParams, entering: bool) -> Flake {
    if let Some(ph) = &p.physics {
        return draw_physical(rng, p, ph, entering);
    }
    let (r0, r1) = p.flake_size;
    // Log-uniform radius: many small flakes, few large ones.
    let radius = if r1 > r0 {
        (r0.ln() + rng.random::<f64>() * (r1.ln() - r0.ln())).exp()
    } else {
        r0
    };
    let (d0, d1) = p.depth;
    let depth = match (d1 > d0, entering) {
        (false, _) => d0,
        (true, false) => rng.random_range(d0..d1),
        (true, true) => (d0.ln() + rng.random::<f64>() * (d1.ln() - d0.ln())).exp(),
    };
    let j = p.speed_jitter;
    let speed_factor = if j > 0.0 {
        loop {
            let f = rng.random_range(1.0 - j..1.0 + j);
            if !entering || rng.random::<f64>() * (1.0 + j) < f {
                break f;
            }
        }
    } else {
        1.0
    };
    let (b0, b1) = p.brightness;
    let brightness = if b1 > b0 {
        rng.random_range(b0..b1)
    } else {
        b0
    };
    Flake {
        x: 0.0,
        y: 0.0,
        depth,
        radius,
        brightness,
        fall: p.speed * speed_factor,
        flutter_freq_hz: p.flutter_hz * rng.random_range(0.6..1.4),
        flutter_phase: rng.random_range(0.0..std::f64::consts::TAU),
    }
}

/// A flake of a physical snowfall (`p` are the effective parameters, `ph` the physics):
/// melted diameter from Gunn & Marshall, size and fall speed from Locatelli & Hobbs
/// (scattered by `1 ± speed_scatter`), distance uniform in the viewing volume. A flake that
/// enters is drawn in proportion to its image speed (`v / z`): distance `∝ z`, diameter
/// weighted by its fall speed, scatter weighted by itself.
pub fn draw_physical(
    rng: &mut ChaCha8Rng,
    p: &SnowParams,
    ph: &super::Physics,
    entering: bool,
) -> Flake {
    use super::physics::{fall_speed_m_s, flake_diameter_mm, DM_MAX_MM};
    let f = ph.focal(p.size.width);
    let v_max = fall_speed_m_s(flake_diameter_mm(DM_MAX_MM));
    let (d_mm, v) = loop {
        let d = flake_diameter_mm(ph.draw_melted(rng));
        let v = fall_speed_m_s(d);
        if !entering || rng.random::<f64>() * v_max < v {
            break (d, v);
        }
    };
    let depth = ph.draw_distance(rng, entering);
    let j = ph.speed_scatter;
    let scatter = if j > 0.0 {
        loop {
            let s = rng.random_range(1.0 - j..1.0 + j);
            if !entering || rng.random::<f64>() * (1.0 + j) < s {
                break s;
            }
        }
    } else {
        1.0
    };
    let (b0, b1) = p.brightness;
    let albedo = if b1 > b0 {
        rng.random_range(b0..b1)
    } else {
        b0
    };
    let light = match ph.light {
        super::Light::Flood => 1.0,
        super::Light::Camera => (ph.near_m / depth).powi(2),
    };
    Flake {
        x: 0.0,
        y: 0.0,
        depth,
        // f D / z across: radius f D / 2 at 1 m (D in mm).
        radius: f * d_mm * 1e-3 / 2.0,
        brightness: albedo * light,
        // f v / z px/s: f v at 1 m.
        fall: f * v * scatter,
        flutter_freq_hz: p.flutter_hz * rng.random_range(0.6..1.4),
        flutter_phase: rng.random_range(0.0..std::f64::consts::TAU),
    }
}

/// Place a flake uniformly in the frame (start of the recording).
pub fn place_anywhere(rng: &mut ChaCha8Rng, f: &mut Flake, p: &SnowParams) {
    let e = extent(f, p);
    f.x = rng.random_range(-e..p.size.width as f64 + e);
    f.y = rng.random_range(-e..p.size.height as f64 + e);
}

/// Place a flake just outside the frame where the flow enters it: on the top edge or the
/// upwind side, chosen in proportion to the flux through each.
pub fn place_entering(rng: &mut ChaCha8Rng, f: &mut Flake, p: &SnowParams, wind: f64) {
    let e = extent(f, p);
    let (w, h) = (p.size.width as f64, p.size.height as f64);
    let (vx, vy) = velocity(f, wind);
    let top_flux = w * vy.abs();
    let side_flux = h * vx.abs();
    let u = rng.random::<f64>() * (top_flux + side_flux);
    if u < top_flux || side_flux == 0.0 {
        f.x = rng.random_range(-e..w + e);
        f.y = -e;
    } else {
        f.x = if vx > 0.0 { -e } else { w + e };
        f.y = rng.random_range(-e..h + e);
    }
}

/// True once a flake has left the frame for good (below it, or downwind of a side).
pub fn has_left(f: &Flake, p: &SnowParams) -> bool {
    let e = extent(f, p);
    let (w, h) = (p.size.width as f64, p.size.height as f64);
    f.y > h + e || f.y < -2.0 * e - h || f.x < -e - 1.0 || f.x > w + e + 1.0
}
