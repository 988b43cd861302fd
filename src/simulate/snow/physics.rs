//! Snowfall from physics: a precipitation rate and a recording set-up, from which the
//! flake population of [`super::SnowParams`] is derived (docs/simulate.md, "Snowfall from
//! physics", names the sources).
//!
//! - **Size distribution** (Gunn & Marshall 1958): `N(Dm) = N0 exp(-Λ Dm)` per m³ and mm of
//!   melted diameter `Dm`, `N0 = 3.8e3 R^-0.87` m⁻³ mm⁻¹, `Λ = 2.55 R^-0.48` mm⁻¹, `R` the
//!   rate in mm/h water equivalent; truncated to `[DM_MIN_MM, DM_MAX_MM]`.
//! - **Flake size and fall speed** (Locatelli & Hobbs 1974, aggregates of unrimed radiating
//!   assemblages of plates, side planes, bullets and columns): mass `m = 0.037 D^1.9` mg and
//!   speed `v = 0.69 D^0.41` m/s for the maximum dimension `D` in mm; `D` from the melted
//!   mass `m = π Dm³ / 6` mg (never smaller than `Dm`).
//! - **Geometry**: flakes fill the viewing frustum uniformly between the near limit of the
//!   lit volume and the black screen; a flake at distance `z` is `f D / z` pixels across,
//!   falls at `f v / z` px/s and drifts with the wind at `f u / z` px/s; the lens is focused
//!   on the screen, so its blur disc is `f a |1/z - 1/z_screen|` pixels across (aperture
//!   diameter `a`), a Gaussian of sigma a quarter of that.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Smallest and largest melted diameter drawn, mm. Below 0.1 mm a flake is well under a
/// pixel at any distance of the set-up; above 6 mm Gunn & Marshall's fit has no data.
pub const DM_MIN_MM: f64 = 0.1;
pub const DM_MAX_MM: f64 = 6.0;

/// Named snowfall intensities (rate in mm/h water equivalent, mean wind in m/s).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    Light,
    Moderate,
    Heavy,
    Blizzard,
}

impl Preset {
    pub const ALL: [Preset; 4] = [
        Preset::Light,
        Preset::Moderate,
        Preset::Heavy,
        Preset::Blizzard,
    ];

    /// Precipitation rate, mm/h water equivalent.
    pub fn rate_mm_h(self) -> f64 {
        match self {
            Preset::Light => 0.5,
            Preset::Moderate => 1.5,
            Preset::Heavy => 4.0,
            Preset::Blizzard => 8.0,
        }
    }

    /// Mean horizontal wind, m/s.
    pub fn wind_m_s(self) -> f64 {
        match self {
            Preset::Light => 0.5,
            Preset::Moderate => 1.0,
            Preset::Heavy => 2.0,
            Preset::Blizzard => 8.0,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Preset::Light => "light",
            Preset::Moderate => "moderate",
            Preset::Heavy => "heavy",
            Preset::Blizzard => "blizzard",
        }
    }
}

impl std::str::FromStr for Preset {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Preset::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| {
                format!("unknown snowfall `{s}` (expected light, moderate, heavy, blizzard or a rate in mm/h)")
            })
    }
}

/// How the flakes are lit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Light {
    /// Flood lights beside the screen light the volume evenly (brightness independent of
    /// distance).
    #[default]
    Flood,
    /// A lamp at the camera: brightness falls as `(near / z)^2`.
    Camera,
}

/// Snowfall intensity and recording set-up (`simulate snow --snowfall ...`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Physics {
    /// Precipitation rate, mm/h water equivalent (`--snowfall`).
    pub rate_mm_h: f64,
    /// Mean horizontal wind, m/s, positive to the right (`--wind-m-s`).
    pub wind_m_s: f64,
    /// Gust amplitude, m/s (`--gust-m-s`).
    pub gust_m_s: f64,
    /// Lens focal length in pixels (`--focal-px`, or `--lens-mm` / `--pixel-pitch-um`);
    /// 0 = `0.87 * width` (DSEC's event camera: 556 px at 640 px, 60° across).
    pub focal_px: f64,
    /// Lens aperture diameter, mm (focal length / f-number) (`--aperture-mm`).
    pub aperture_mm: f64,
    /// Distance from the camera to the black screen (far limit, in focus), m (`--screen-m`).
    pub screen_m: f64,
    /// Near limit of the lit volume, m (`--near-m`).
    pub near_m: f64,
    /// Sideways flutter amplitude, m (`--flutter-m`).
    pub flutter_m: f64,
    /// Relative scatter of fall speeds about the size relation (`--speed-jitter`).
    pub speed_scatter: f64,
    /// How the flakes are lit (`--light`).
    pub light: Light,
}

impl Default for Physics {
    fn default() -> Self {
        Self::preset(Preset::Moderate)
    }
}

/// Check a condition; the error names the flag.
fn need(ok: bool, flag: &'static str, v: f64, why: &str) -> Result<(), super::SimError> {
    if ok {
        Ok(())
    } else {
        Err(super::SimError::invalid(flag, v, why))
    }
}

impl Physics {
    /// The preset's rate and wind with the default set-up.
    pub fn preset(p: Preset) -> Self {
        Self {
            rate_mm_h: p.rate_mm_h(),
            wind_m_s: p.wind_m_s(),
            gust_m_s: 0.5 * p.wind_m_s(),
            focal_px: 0.0,
            aperture_mm: 4.0,
            screen_m: 2.5,
            near_m: 0.25,
            flutter_m: 0.004,
            speed_scatter: 0.15,
            light: Light::Flood,
        }
    }

    pub fn validate(&self) -> Result<(), super::SimError> {
        let fin = |v: f64| v.is_finite();
        let r = self.rate_mm_h;
        need(
            fin(r) && r > 0.0 && r <= 100.0,
            "--snowfall",
            r,
            "rate must be in (0, 100] mm/h",
        )?;
        need(
            fin(self.wind_m_s),
            "--wind-m-s",
            self.wind_m_s,
            "must be finite",
        )?;
        let g = self.gust_m_s;
        need(fin(g) && g >= 0.0, "--gust-m-s", g, "must be >= 0")?;
        let f = self.focal_px;
        need(
            fin(f) && f >= 0.0,
            "--focal-px",
            f,
            "must be > 0 (0 = default)",
        )?;
        let a = self.aperture_mm;
        need(
            fin(a) && (0.0..=200.0).contains(&a),
            "--aperture-mm",
            a,
            "must be in [0, 200] mm",
        )?;
        let n = self.near_m;
        need(fin(n) && n > 0.0, "--near-m", n, "must be > 0 m")?;
        let s = self.screen_m;
        need(
            fin(s) && s > n,
            "--screen-m",
            s,
            "must be beyond --near-m (the lit volume lies between them)",
        )?;
        let fl = self.flutter_m;
        need(fin(fl) && fl >= 0.0, "--flutter-m", fl, "must be >= 0")?;
        let j = self.speed_scatter;
        need(
            fin(j) && (0.0..1.0).contains(&j),
            "--speed-jitter",
            j,
            "must be in [0, 1)",
        )
    }

    /// Focal length in pixels for a sensor `width` pixels wide.
    pub fn focal(&self, width: u16) -> f64 {
        if self.focal_px > 0.0 {
            self.focal_px
        } else {
            0.87 * width as f64
        }
    }

    /// Gunn & Marshall's intercept `N0`, m⁻³ mm⁻¹.
    pub fn n0(&self) -> f64 {
        3.8e3 * self.rate_mm_h.powf(-0.87)
    }

    /// Gunn & Marshall's slope `Λ`, mm⁻¹.
    pub fn lambda(&self) -> f64 {
        2.55 * self.rate_mm_h.powf(-0.48)
    }

    /// Flakes per m³ with melted diameter in `[DM_MIN_MM, DM_MAX_MM]`.
    pub fn number_density(&self) -> f64 {
        let l = self.lambda();
        self.n0() / l * ((-l * DM_MIN_MM).exp() - (-l * DM_MAX_MM).exp())
    }

    /// Mean melted diameter (mm) of the truncated distribution.
    pub fn mean_melted_mm(&self) -> f64 {
        truncated_exp_mean(self.lambda(), DM_MIN_MM, DM_MAX_MM)
    }

    /// Volume of the viewing frustum between the near limit and the screen, m³.
    pub fn frustum_m3(&self, width: u16, height: u16) -> f64 {
        let f = self.focal(width);
        let (n, s) = (self.near_m, self.screen_m);
        width as f64 * height as f64 / (f * f) * (s.powi(3) - n.powi(3)) / 3.0
    }

    /// Mean number of flakes in view.
    pub fn flakes_in_view(&self, width: u16, height: u16) -> f64 {
        self.number_density() * self.frustum_m3(width, height)
    }

    /// Defocus blur sigma (px) at the near limit: a quarter of the blur disc `f a (1/z - 1/z_s)`.
    pub fn blur_near_px(&self, width: u16) -> f64 {
        let a = self.aperture_mm * 1e-3;
        self.focal(width) * a * (1.0 / self.near_m - 1.0 / self.screen_m) / 4.0
    }

    /// Draw a melted diameter (mm) from the truncated exponential.
    pub fn draw_melted(&self, rng: &mut ChaCha8Rng) -> f64 {
        let l = self.lambda();
        let (a, b) = ((-l * DM_MIN_MM).exp(), (-l * DM_MAX_MM).exp());
        let u: f64 = rng.random();
        -(a - u * (a - b)).ln() / l
    }

    /// Draw a distance (m): `∝ z²` in view (uniform in volume), `∝ z` for a flake entering
    /// (uniform in volume weighted by its image speed `∝ 1/z`).
    pub fn draw_distance(&self, rng: &mut ChaCha8Rng, entering: bool) -> f64 {
        let (n, s) = (self.near_m, self.screen_m);
        let u: f64 = rng.random();
        if entering {
            (n * n + u * (s * s - n * n)).sqrt()
        } else {
            (n.powi(3) + u * (s.powi(3) - n.powi(3))).cbrt()
        }
    }
}

/// Maximum dimension (mm) of an aggregate of melted diameter `dm` (mm), Locatelli & Hobbs.
pub fn flake_diameter_mm(dm: f64) -> f64 {
    let mass_mg = std::f64::consts::PI / 6.0 * dm.powi(3);
    (mass_mg / 0.037).powf(1.0 / 1.9).max(dm)
}

/// Terminal fall speed (m/s) of an aggregate of maximum dimension `d` (mm), Locatelli & Hobbs.
pub fn fall_speed_m_s(d: f64) -> f64 {
    0.69 * d.powf(0.41)
}

/// Mean of `Exp(l)` truncated to `[a, b]`.
pub fn truncated_exp_mean(l: f64, a: f64, b: f64) -> f64 {
    let (ea, eb) = ((-l * a).exp(), (-l * b).exp());
    ((a + 1.0 / l) * ea - (b + 1.0 / l) * eb) / (ea - eb)
}

/// Second moment of `Exp(l)` truncated to `[a, b]`.
pub fn truncated_exp_m2(l: f64, a: f64, b: f64) -> f64 {
    let (ea, eb) = ((-l * a).exp(), (-l * b).exp());
    let g = |x: f64| x * x + 2.0 * x / l + 2.0 / (l * l);
    (g(a) * ea - g(b) * eb) / (ea - eb)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn gunn_marshall_constants() {
        let p = Physics {
            rate_mm_h: 1.0,
            ..Physics::default()
        };
        assert!((p.n0() - 3800.0).abs() < 1e-9);
        assert!((p.lambda() - 2.55).abs() < 1e-12);
        // Untruncated N0 / Λ, minus the two tails.
        let full = 3800.0 / 2.55;
        let tails = full * (1.0 - (-0.255f64).exp()) + full * (-15.3f64).exp();
        assert!((p.number_density() - (full - tails)).abs() < 1e-6);
    }

    #[test]
    fn truncated_moments_match_sampling() {
        let p = Physics {
            rate_mm_h: 2.0,
            ..Physics::default()
        };
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let n = 200_000;
        let (mut s1, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let d = p.draw_melted(&mut rng);
            assert!((DM_MIN_MM..=DM_MAX_MM).contains(&d));
            s1 += d;
            s2 += d * d;
        }
        let (m1, m2) = (s1 / n as f64, s2 / n as f64);
        let l = p.lambda();
        let e1 = truncated_exp_mean(l, DM_MIN_MM, DM_MAX_MM);
        let e2 = truncated_exp_m2(l, DM_MIN_MM, DM_MAX_MM);
        // Untruncated from below only, the mean would be a + 1/Λ.
        assert!((e1 - (DM_MIN_MM + 1.0 / l)).abs() < 1e-3);
        assert!((m1 - e1).abs() < 0.01 * e1, "{m1} vs {e1}");
        assert!((m2 - e2).abs() < 0.02 * e2, "{m2} vs {e2}");
    }

    #[test]
    fn distances_fill_the_frustum_uniformly() {
        let p = Physics::default();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let n = 100_000;
        // In view: the share beyond the middle distance is its share of the volume.
        let mid = 0.5 * (p.near_m + p.screen_m);
        let far = (0..n)
            .filter(|_| p.draw_distance(&mut rng, false) > mid)
            .count() as f64
            / n as f64;
        let c = |z: f64| z.powi(3);
        let want = (c(p.screen_m) - c(mid)) / (c(p.screen_m) - c(p.near_m));
        assert!((far - want).abs() < 0.01, "{far} vs {want}");
    }

    #[test]
    fn presets_are_ordered_and_parse() {
        let r: Vec<f64> = Preset::ALL.iter().map(|p| p.rate_mm_h()).collect();
        assert!(r.windows(2).all(|w| w[0] < w[1]));
        assert_eq!("heavy".parse::<Preset>(), Ok(Preset::Heavy));
        assert!("sleet".parse::<Preset>().unwrap_err().contains("sleet"));
    }

    #[test]
    fn locatelli_hobbs_relations() {
        // 1 mm melted: 0.5236 mg -> D = (0.5236 / 0.037)^(1/1.9) mm.
        let d = flake_diameter_mm(1.0);
        assert!((d - (std::f64::consts::FRAC_PI_6 / 0.037).powf(1.0 / 1.9)).abs() < 1e-9);
        assert!((fall_speed_m_s(1.0) - 0.69).abs() < 1e-12);
        assert!(fall_speed_m_s(4.0) > fall_speed_m_s(1.0));
        assert!(flake_diameter_mm(0.05) >= 0.05);
    }
}
