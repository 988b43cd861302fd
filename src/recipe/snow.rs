//! `[snow.simulator]`: simulated snowfall clips, by flake count (`flakes`,
//! `fall_speed_px_s`) or by snowfall from physics (`snowfall` / `snowfall_mm_h` and the
//! recording set-up; docs/recipe.md, docs/simulate.md).

use super::dist::Dist;
use super::raw::{RawReport, RawSnowSim, S};
use super::resolve::{Cx, R};
use super::{ClipKind, ReportBand, SnowClip, SnowPhysicsCfg, SnowSimCfg};
use crate::events::{Micros, SensorSize};
use crate::simulate::snow::{Light, Physics, Preset};
use std::collections::BTreeMap;

impl Cx<'_> {
    pub(super) fn snow_sim(
        &self,
        sim: &S<RawSnowSim>,
        splits: &[String],
        out: &mut BTreeMap<String, Vec<SnowClip>>,
    ) -> R<SnowSimCfg> {
        let s = sim.get_ref();
        for (split, n) in s.clips.get_ref() {
            self.known_split(split, n.span(), "snow.simulator.clips", splits)?;
            let n = self.count(n, &format!("snow.simulator.clips.{split}"), 1)?;
            for i in 0..n {
                out.entry(split.clone()).or_default().push(SnowClip {
                    name: format!("snowsim_{split}_{i:02}"),
                    kind: ClipKind::Simulated { index: i },
                });
            }
        }
        let dim = |v: &Option<S<i64>>, key: &str, d: u16| -> R<u16> {
            match v {
                None => Ok(d),
                Some(x) => Ok(self.count(x, key, 1)?.min(u16::MAX as u32) as u16),
            }
        };
        let black_level = match &s.black_level {
            None => 0.002,
            Some(v) if v.get_ref().is_finite() && (0.0..1.0).contains(v.get_ref()) => *v.get_ref(),
            Some(v) => {
                return Err(self.err(
                    v.span(),
                    "snow.simulator.black_level",
                    format!("must be in [0, 1), got {}", v.get_ref()),
                ))
            }
        };
        let size = SensorSize::new(
            dim(&s.width, "snow.simulator.width", 1280)?,
            dim(&s.height, "snow.simulator.height", 720)?,
        );
        Ok(SnowSimCfg {
            size,
            duration: Micros::from_ms(match &s.duration_ms {
                Some(d) => self.count(d, "snow.simulator.duration_ms", 1)? as i64,
                None => 2000,
            }),
            flakes: self.positive(&s.flakes, "snow.simulator.flakes", 150.0)?,
            fall_speed_px_s: self.positive(
                &s.fall_speed_px_s,
                "snow.simulator.fall_speed_px_s",
                450.0,
            )?,
            contrast: self.positive(&s.contrast, "snow.simulator.contrast", 0.2)?,
            black_level,
            physics: self.snow_physics(s)?,
        })
    }

    /// The physics keys, if any is given; they exclude `flakes` and `fall_speed_px_s`.
    fn snow_physics(&self, s: &RawSnowSim) -> R<Option<SnowPhysicsCfg>> {
        let by_rate = s.snowfall.is_some() || s.snowfall_mm_h.is_some();
        let setup_span = [
            s.wind_m_s.as_ref().map(|v| (v.span(), "wind_m_s")),
            s.focal_px.as_ref().map(|v| (v.span(), "focal_px")),
            s.aperture_mm.as_ref().map(|v| (v.span(), "aperture_mm")),
            s.screen_m.as_ref().map(|v| (v.span(), "screen_m")),
            s.near_m.as_ref().map(|v| (v.span(), "near_m")),
            s.light.as_ref().map(|v| (v.span(), "light")),
        ]
        .into_iter()
        .flatten()
        .next();
        if !by_rate {
            if let Some((sp, key)) = setup_span {
                return Err(self.err(
                    sp,
                    &format!("snow.simulator.{key}"),
                    "a set-up key needs `snowfall = \"PRESET\"` or `snowfall_mm_h` in [snow.simulator]",
                ));
            }
            return Ok(None);
        }
        for (v, key) in [
            (&s.flakes, "flakes"),
            (&s.fall_speed_px_s, "fall_speed_px_s"),
        ] {
            if let Some(v) = v {
                return Err(self.err(
                    v.span(),
                    &format!("snow.simulator.{key}"),
                    "cannot be combined with `snowfall` / `snowfall_mm_h` (the snowfall derives the flakes)",
                ));
            }
        }
        let mut base = match &s.snowfall {
            None => Physics::default(),
            Some(p) => Physics::preset(
                p.get_ref()
                    .parse::<Preset>()
                    .map_err(|m| self.err(p.span(), "snow.simulator.snowfall", m))?,
            ),
        };
        let scalar = |v: &Option<S<f64>>, key: &str, d: f64| -> R<f64> {
            self.positive(v, &format!("snow.simulator.{key}"), d)
        };
        if s.focal_px.is_some() {
            base.focal_px = scalar(&s.focal_px, "focal_px", 1.0)?;
        }
        base.aperture_mm = scalar(&s.aperture_mm, "aperture_mm", base.aperture_mm)?;
        base.screen_m = scalar(&s.screen_m, "screen_m", base.screen_m)?;
        base.near_m = scalar(&s.near_m, "near_m", base.near_m)?;
        if let Some(l) = &s.light {
            base.light = match l.get_ref().as_str() {
                "flood" => Light::Flood,
                "camera" => Light::Camera,
                other => {
                    return Err(self.err(
                        l.span(),
                        "snow.simulator.light",
                        format!("unknown light `{other}` (use \"flood\" or \"camera\")"),
                    ))
                }
            };
        }
        if base.screen_m <= base.near_m {
            let sp = s
                .screen_m
                .as_ref()
                .or(s.near_m.as_ref())
                .map(|v| v.span())
                .unwrap_or(0..0);
            return Err(self.err(
                sp,
                "snow.simulator.screen_m",
                format!(
                    "the screen ({} m) must be beyond the near limit ({} m)",
                    base.screen_m, base.near_m
                ),
            ));
        }
        let rate_mm_h = self.dist(
            &s.snowfall_mm_h,
            "snow.simulator.snowfall_mm_h",
            Dist::Const(base.rate_mm_h),
            Some((1e-3, 100.0)),
        )?;
        let wind_m_s = self.dist(
            &s.wind_m_s,
            "snow.simulator.wind_m_s",
            Dist::Const(base.wind_m_s),
            Some((-50.0, 50.0)),
        )?;
        Ok(Some(SnowPhysicsCfg {
            base,
            rate_mm_h,
            wind_m_s,
        }))
    }

    /// `[report] bands`: each `{ name, min_pct, max_pct }` with `0 <= min_pct < max_pct <= 100`.
    pub(super) fn report_bands(&self, r: Option<&S<RawReport>>) -> R<Vec<ReportBand>> {
        let Some(r) = r else { return Ok(Vec::new()) };
        let mut out: Vec<ReportBand> = Vec::new();
        for (i, b) in r.get_ref().bands.iter().enumerate() {
            let b = b.get_ref();
            let key = format!("report.bands[{i}]");
            let (lo, hi) = (*b.min_pct.get_ref(), *b.max_pct.get_ref());
            if !(lo.is_finite() && (0.0..100.0).contains(&lo)) {
                return Err(self.err(
                    b.min_pct.span(),
                    &format!("{key}.min_pct"),
                    format!("must be in [0, 100), got {lo}"),
                ));
            }
            if !(hi.is_finite() && hi > lo && hi <= 100.0) {
                return Err(self.err(
                    b.max_pct.span(),
                    &format!("{key}.max_pct"),
                    format!("must be in (min_pct, 100], got {hi}"),
                ));
            }
            let name = b.name.get_ref().trim().to_string();
            if name.is_empty() || out.iter().any(|o| o.name == name) {
                return Err(self.err(
                    b.name.span(),
                    &format!("{key}.name"),
                    format!("must be a non-empty name used once, got `{name}`"),
                ));
            }
            out.push(ReportBand {
                name,
                min_pct: lo,
                max_pct: hi,
            });
        }
        Ok(out)
    }
}
