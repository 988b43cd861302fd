//! Raw recipe -> [`Recipe`]: defaults, paths relative to the recipe file, checks that point
//! at `line:column`, split leakage.

use super::dist::{Dist, DistValue};
use super::raw::*;
use super::span::{key_at, line_col};
use super::*;
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::ops::Range;
use std::path::{Path, PathBuf};

mod sources;

/// Read, parse and resolve a recipe file.
pub fn load(path: &Path) -> Result<Recipe, RecipeError> {
    let text = std::fs::read_to_string(path).map_err(|source| RecipeError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    parse_str(&text, path)
}

/// Parse and resolve recipe text; `path` is used for messages and relative paths.
pub fn parse_str(text: &str, path: &Path) -> Result<Recipe, RecipeError> {
    let cx = Cx { path, text };
    let raw: RawRecipe = toml::from_str(text).map_err(|e| cx.syntax(&e))?;
    cx.resolve(raw)
}

pub(super) struct Cx<'a> {
    pub path: &'a Path,
    pub text: &'a str,
}

pub(super) type R<T> = Result<T, RecipeError>;

impl Cx<'_> {
    fn syntax(&self, e: &toml::de::Error) -> RecipeError {
        let span = e.span().unwrap_or(0..0);
        let (line, col) = line_col(self.text, span.start);
        let message = e.message().trim().to_string();
        let mut key = key_at(self.text, &span);
        if let Some(field) = message
            .strip_prefix("unknown field `")
            .and_then(|m| m.split('`').next())
        {
            key = Some(match key {
                Some(k) if !k.ends_with(field) => format!("{k}.{field}"),
                Some(k) => k,
                None => field.to_string(),
            });
        }
        match key {
            Some(key) => RecipeError::Key {
                path: self.path.to_path_buf(),
                line,
                col,
                key,
                message,
            },
            None => RecipeError::Syntax {
                path: self.path.to_path_buf(),
                line,
                col,
                message,
            },
        }
    }

    pub fn err(&self, span: Range<usize>, key: &str, message: impl Into<String>) -> RecipeError {
        let (line, col) = line_col(self.text, span.start);
        RecipeError::Key {
            path: self.path.to_path_buf(),
            line,
            col,
            key: key.to_string(),
            message: message.into(),
        }
    }

    fn dir(&self) -> PathBuf {
        match self.path.parent() {
            Some(p) => p.to_path_buf(),
            None => PathBuf::new(),
        }
    }

    fn rel(&self, p: &str) -> PathBuf {
        let p = Path::new(p);
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.dir().join(p)
        }
    }

    fn resolve(&self, raw: RawRecipe) -> R<Recipe> {
        if *raw.version.get_ref() != RECIPE_VERSION {
            return Err(self.err(
                raw.version.span(),
                "version",
                format!(
                    "unsupported recipe version {} (this snowkey reads version {RECIPE_VERSION})",
                    raw.version.get_ref()
                ),
            ));
        }
        let name = match &raw.name {
            Some(n) => {
                self.plain_name(n, "name")?;
                n.get_ref().clone()
            }
            None => self
                .path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "recipe".into()),
        };
        let split_names = self.splits_names(&raw)?;
        let (background, backgrounds) = self.background(&raw.background, &split_names)?;
        let (snow, clips) = self.snow(&raw.snow, &split_names)?;
        let (mode, lighting) =
            super::lighting::resolve(self, &raw.lighting, &raw.background, &backgrounds)?;
        let mut splits = Vec::new();
        for (sname, s) in raw.splits.get_ref() {
            splits.push(self.split(
                sname,
                s,
                &raw.sampling,
                backgrounds.get(sname).cloned().unwrap_or_default(),
                clips.get(sname).cloned().unwrap_or_default(),
            )?);
        }
        let mut h = Sha256::new();
        h.update(self.text.as_bytes());
        Ok(Recipe {
            path: self.path.to_path_buf(),
            text: self.text.to_string(),
            hash: hex::encode(h.finalize()),
            name,
            seed: *raw.seed.get_ref(),
            splits,
            background,
            snow,
            sampling: self.sampling(&raw.sampling)?,
            params: self.params(&raw.haze, &raw.augment, &raw.lighting, mode)?,
            lighting,
            composite: self.composite(&raw.composite)?,
            layout: self.layout(&raw.output)?,
            compression: self.compression(&raw.output)?,
            depth: self.depth(raw.depth.as_ref(), &raw.background)?,
            report_bands: self.report_bands(raw.report.as_ref())?,
        })
    }

    /// A name that becomes part of an output path: no separators, no `..`, not hidden.
    pub fn plain_name(&self, n: &S<String>, key: &str) -> R<()> {
        check_plain(n.get_ref()).map_err(|m| self.err(n.span(), key, m))
    }

    fn splits_names(&self, raw: &RawRecipe) -> R<Vec<String>> {
        if raw.splits.get_ref().is_empty() {
            return Err(self.err(
                raw.splits.span(),
                "splits",
                "no splits: add e.g. [splits.train] with `sequences = N`",
            ));
        }
        for (name, s) in raw.splits.get_ref() {
            check_plain(name).map_err(|m| self.err(s.span(), &format!("splits.{name}"), m))?;
        }
        Ok(raw.splits.get_ref().keys().cloned().collect())
    }

    pub(super) fn known_split(
        &self,
        split: &str,
        span: Range<usize>,
        key: &str,
        names: &[String],
    ) -> R<()> {
        if names.iter().any(|n| n == split) {
            Ok(())
        } else {
            Err(self.err(
                span,
                &format!("{key}.{split}"),
                format!(
                    "unknown split `{split}` (the recipe's [splits] are: {})",
                    names.join(", ")
                ),
            ))
        }
    }

    fn split(
        &self,
        name: &str,
        s: &S<RawSplit>,
        sampling: &RawSampling,
        backgrounds: Vec<Background>,
        snow: Vec<SnowClip>,
    ) -> R<Split> {
        let key = format!("splits.{name}");
        let r = s.get_ref();
        let sequences = self.count(&r.sequences, &format!("{key}.sequences"), 1)?;
        let frames = match (&r.frames_per_sequence, &r.samples) {
            (Some(_), Some(b)) => {
                return Err(self.err(
                    b.span(),
                    &format!("{key}.samples"),
                    "give either `frames_per_sequence` or `samples`, not both",
                ))
            }
            (Some(f), None) => {
                FramesRule::PerSequence(self.count(f, &format!("{key}.frames_per_sequence"), 1)?)
            }
            (None, Some(t)) => {
                let total = self.count(t, &format!("{key}.samples"), 1)?;
                if total < sequences {
                    return Err(self.err(
                        t.span(),
                        &format!("{key}.samples"),
                        format!("{total} samples cannot fill {sequences} sequences"),
                    ));
                }
                FramesRule::Total(total)
            }
            (None, None) => match &sampling.frames_per_sequence {
                Some(f) => {
                    FramesRule::PerSequence(self.count(f, "sampling.frames_per_sequence", 1)?)
                }
                None => FramesRule::PerSequence(5),
            },
        };
        if backgrounds.is_empty() {
            return Err(self.err(
                s.span(),
                &key,
                format!("split `{name}` has no background sequences (list some under [background] for `{name}`)"),
            ));
        }
        if snow.is_empty() {
            return Err(self.err(
                s.span(),
                &key,
                format!("split `{name}` has no snow clips (list some under [snow] for `{name}`)"),
            ));
        }
        Ok(Split {
            name: name.to_string(),
            sequences,
            frames,
            backgrounds,
            snow,
        })
    }

    pub fn count(&self, v: &S<i64>, key: &str, min: i64) -> R<u32> {
        let x = *v.get_ref();
        if x < min || x > u32::MAX as i64 {
            Err(self.err(
                v.span(),
                key,
                format!("must be an integer >= {min}, got {x}"),
            ))
        } else {
            Ok(x as u32)
        }
    }

    pub(super) fn positive(&self, v: &Option<S<f64>>, key: &str, default: f64) -> R<f64> {
        match v {
            None => Ok(default),
            Some(s) if s.get_ref().is_finite() && *s.get_ref() > 0.0 => Ok(*s.get_ref()),
            Some(s) => Err(self.err(s.span(), key, format!("must be > 0, got {}", s.get_ref()))),
        }
    }

    fn sampling(&self, s: &RawSampling) -> R<Sampling> {
        let frame_stride = match &s.frame_stride {
            Some(v) => self.count(v, "sampling.frame_stride", 1)?,
            None => 1,
        };
        let window = match s.window.as_ref().map(|w| (w.get_ref().as_str(), w.span())) {
            None | Some(("default", _)) => WindowRule::Default,
            Some(("exposure", _)) => WindowRule::Exposure,
            Some(("fixed", sp)) => {
                let ms = s.window_ms.as_ref().ok_or_else(|| {
                    self.err(
                        sp,
                        "sampling.window_ms",
                        "missing: the length of a \"fixed\" window in ms",
                    )
                })?;
                let v = self.positive(&Some(ms.clone()), "sampling.window_ms", 0.0)?;
                WindowRule::Fixed(Micros((v * 1000.0).round() as i64))
            }
            Some((other, sp)) => {
                return Err(self.err(
                    sp,
                    "sampling.window",
                    format!(
                        "unknown window `{other}` (use \"default\", \"exposure\" or \"fixed\")"
                    ),
                ))
            }
        };
        if s.window_ms.is_some()
            && window != WindowRule::Default
            && !matches!(window, WindowRule::Fixed(_))
        {
            let sp = s.window_ms.as_ref().map(|w| w.span()).unwrap_or(0..0);
            return Err(self.err(
                sp,
                "sampling.window_ms",
                "only used with window = \"fixed\"",
            ));
        }
        Ok(Sampling {
            frame_stride,
            window,
        })
    }

    pub(super) fn dist<T: DistValue>(
        &self,
        d: &Option<S<Dist<T>>>,
        key: &str,
        default: Dist<T>,
        bounds: Option<(f64, f64)>,
    ) -> R<Dist<T>> {
        let Some(s) = d else { return Ok(default) };
        s.get_ref()
            .check()
            .map_err(|m| self.err(s.span(), key, m))?;
        if let Some((lo, hi)) = bounds {
            s.get_ref()
                .check_bounds(lo, hi)
                .map_err(|m| self.err(s.span(), key, m))?;
        }
        Ok(s.get_ref().clone())
    }

    /// `lighting`: the resolved `[lighting] mode` (recipe::lighting).
    fn params(
        &self,
        h: &RawHaze,
        a: &RawAugment,
        l: &RawLighting,
        lighting: Dist<String>,
    ) -> R<Params> {
        let inf = f64::INFINITY;
        let blend = a
            .blend
            .as_ref()
            .map(|b| b.get_ref().clone())
            .unwrap_or_else(|| "over".into());
        if blend != "over" && blend != "additive" {
            let sp = a.blend.as_ref().map(|b| b.span()).unwrap_or(0..0);
            return Err(self.err(
                sp,
                "augment.blend",
                format!("unknown blend `{blend}` (use \"over\" or \"additive\")"),
            ));
        }
        Ok(Params {
            haze_a: self.dist(
                &h.a,
                "haze.A",
                Dist::Uniform { min: 0.7, max: 1.0 },
                Some((0.0, 1.0)),
            )?,
            haze_beta: self.dist(
                &h.beta,
                "haze.beta",
                Dist::Uniform { min: 0.6, max: 1.8 },
                Some((0.0, inf)),
            )?,
            z_far_m: self.positive(&h.z_far_m, "haze.z_far_m", 100.0)?,
            speed: self.dist(
                &a.speed,
                "augment.speed",
                Dist::Const(1.0),
                Some((1e-6, inf)),
            )?,
            density: self.dist(
                &a.density,
                "augment.density",
                Dist::Const(1),
                Some((1.0, 16.0)),
            )?,
            flip: self.dist(
                &a.flip,
                "augment.flip",
                Dist::Choice {
                    values: vec![false, true],
                },
                None,
            )?,
            rotation_deg: self.dist(
                &a.rotation_deg,
                "augment.rotation_deg",
                Dist::Const(0.0),
                Some((-180.0, 180.0)),
            )?,
            scale: self.dist(
                &a.scale,
                "augment.scale",
                Dist::Const(1.0),
                Some((1e-3, 1e3)),
            )?,
            translate_px: self.dist(
                &a.translate_px,
                "augment.translate_px",
                Dist::Const(0.0),
                Some((-1e4, 1e4)),
            )?,
            alpha: self.dist(
                &a.alpha,
                "augment.alpha",
                Dist::Const(0.9),
                Some((0.0, 1.0)),
            )?,
            blend,
            lighting,
            night_a: self.dist(
                &l.night_a,
                "lighting.night_A",
                Dist::Uniform { min: 0.1, max: 0.3 },
                Some((0.0, 1.0)),
            )?,
            a_amb: self.dist(
                &l.a_amb,
                "lighting.a_amb",
                Dist::Const(0.9),
                Some((0.0, inf)),
            )?,
            a_loc: self.dist(
                &l.a_loc,
                "lighting.a_loc",
                Dist::Const(0.6),
                Some((0.0, inf)),
            )?,
            night_a_loc: self.dist(
                &l.night_a_loc,
                "lighting.night_a_loc",
                Dist::Const(
                    crate::render::SnowLight::for_lighting(crate::render::Lighting::Night).a_loc,
                ),
                Some((0.0, inf)),
            )?,
            light_sigma_px: self.positive(&l.light_sigma_px, "lighting.light_sigma_px", 15.0)?,
        })
    }

    fn composite(&self, c: &RawComposite) -> R<CompositeCfg> {
        let us = |v: &Option<S<i64>>, key: &str, d: i64, min: i64| -> R<Micros> {
            match v {
                None => Ok(Micros(d)),
                Some(x) => Ok(Micros(self.count(x, key, min)? as i64)),
            }
        };
        let polarity = c
            .polarity
            .as_ref()
            .map(|p| p.get_ref().clone())
            .unwrap_or_else(|| "recorded".into());
        if polarity != "recorded" && polarity != "physical" {
            let sp = c.polarity.as_ref().map(|p| p.span()).unwrap_or(0..0);
            return Err(self.err(
                sp,
                "composite.polarity",
                format!("unknown polarity `{polarity}` (use \"recorded\" or \"physical\")"),
            ));
        }
        let mask_threshold = match &c.mask_threshold {
            None => 0.0,
            Some(m) if (0.0..1.0).contains(m.get_ref()) => *m.get_ref(),
            Some(m) => {
                return Err(self.err(m.span(), "composite.mask_threshold", "must be in [0, 1)"))
            }
        };
        Ok(CompositeCfg {
            contrast: self.positive(&c.contrast, "composite.contrast", 0.2)?,
            overlap_window: us(&c.overlap_window_us, "composite.overlap_window_us", 500, 1)?,
            max_occlusion: us(&c.max_occlusion_us, "composite.max_occlusion_us", 10_000, 1)?,
            polarity,
            haze_thinning: c.haze_thinning.unwrap_or(false),
            refractory: us(&c.refractory_us, "composite.refractory_us", 0, 0)?,
            mask_threshold,
        })
    }

    fn layout(&self, o: &RawOutput) -> R<Layout> {
        match o.layout.as_ref().map(|l| (l.get_ref().as_str(), l.span())) {
            None | Some(("evsnow", _)) => Ok(Layout::Evsnow),
            Some(("dsec", _)) => Ok(Layout::Dsec),
            Some((other, sp)) => Err(self.err(
                sp,
                "output.layout",
                format!("unknown layout `{other}` (use \"evsnow\" or \"dsec\")"),
            )),
        }
    }

    fn depth(&self, d: Option<&S<RawDepth>>, bg: &S<RawBackground>) -> R<DepthCfg> {
        let synthetic = bg.get_ref().source.get_ref() == "synthetic";
        let Some(d) = d else {
            return if synthetic {
                Ok(DepthCfg::Known)
            } else {
                Err(self.err(
                    bg.span(),
                    "depth",
                    "missing: [depth] source = \"onnx\" (with model, preset) or \"dsec-disparity\"",
                ))
            };
        };
        let r = d.get_ref();
        let cfg = match r.source.get_ref().as_str() {
            "known" if synthetic => DepthCfg::Known,
            "known" => return Err(self.err(r.source.span(), "depth.source", "\"known\" depth exists only for synthetic backgrounds")),
            "dsec-disparity" if !synthetic => DepthCfg::DsecDisparity,
            "dsec-disparity" => return Err(self.err(r.source.span(), "depth.source", "\"dsec-disparity\" needs DSEC backgrounds")),
            "onnx" => {
                let model = r.model.as_ref().ok_or_else(|| self.err(d.span(), "depth.model", "missing: the .onnx file"))?;
                if let Some(p) = &r.preset {
                    if !["dpt", "midas-small", "depth-anything-v2"].contains(&p.get_ref().as_str()) {
                        return Err(self.err(p.span(), "depth.preset", format!("unknown preset `{}` (use \"dpt\", \"midas-small\" or \"depth-anything-v2\")", p.get_ref())));
                    }
                }
                DepthCfg::Onnx {
                    model: self.rel(model.get_ref()),
                    preset: r.preset.as_ref().map(|p| p.get_ref().clone()).unwrap_or_else(|| "dpt".into()),
                    threads: match &r.threads {
                        Some(t) => self.count(t, "depth.threads", 1)?,
                        None => 1,
                    },
                }
            }
            other => return Err(self.err(r.source.span(), "depth.source", format!("unknown depth source `{other}` (use \"known\", \"onnx\" or \"dsec-disparity\")"))),
        };
        if !matches!(cfg, DepthCfg::Onnx { .. }) && (r.model.is_some() || r.preset.is_some()) {
            return Err(self.err(
                d.span(),
                "depth.model",
                "`model` and `preset` are only for source = \"onnx\"",
            ));
        }
        Ok(cfg)
    }
}

fn leak_msg(what: &str, name: &str, a: &str, b: &str) -> String {
    format!("split leakage: {what} `{name}` is in both `{a}` and `{b}` (each background sequence and snow clip may belong to one split only)")
}

/// A name usable as one path component of the output.
pub fn check_plain(n: &str) -> Result<(), String> {
    let ok = !n.is_empty()
        && n.len() <= 128
        && !n.starts_with('.')
        && n.chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '.');
    if ok {
        Ok(())
    } else {
        Err(format!("`{n}` is not a plain name (letters, digits, `_`, `-`, `.`; no separators, not starting with `.`)"))
    }
}
