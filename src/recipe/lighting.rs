//! Lighting of the backgrounds: `[lighting] mode` (`"auto"`, or a day / night draw that
//! forces the mode) and the per-sequence table `[background.lighting]` (docs/recipe.md).
//!
//! For DSEC backgrounds the default is `"auto"`: each sequence is classified from its own
//! frames when the plan is built (`pipeline::lighting`). A table entry wins over `mode`.
//! Synthetic scenes know their own lighting (`[background.synthetic] lighting`), so `auto`
//! and the table are errors there.

use super::raw::{RawBackground, RawLighting, S};
use super::resolve::Cx;
use super::{Background, Dist, RecipeError};
use crate::render::Lighting;
use serde::Serialize;
use std::collections::BTreeMap;

/// Default threshold of `auto` on the luma statistic of `pipeline::lighting` (the median
/// luma of the upper half of a frame, median over the sampled frames): below it a
/// sequence is night. Chosen from measured values, see docs/recipe.md.
pub const AUTO_THRESHOLD: f64 = 0.2;

/// How the lighting of a background is chosen when the table has no entry for it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LightingMode {
    /// Classify each DSEC sequence from its frames.
    Auto,
    /// Draw `[lighting] mode` (`Params::lighting`) per output sequence: a forced mode.
    /// Synthetic scenes' own lighting still wins.
    Draw,
}

/// The resolved lighting rules of a recipe.
#[derive(Debug, Clone, Serialize)]
pub struct LightingCfg {
    pub mode: LightingMode,
    /// `[background.lighting]`: background name -> its lighting; wins over `mode`.
    pub table: BTreeMap<String, Lighting>,
    /// Threshold of `auto` (and of the check of a forced mode against `auto`).
    pub auto_threshold: f64,
}

impl LightingCfg {
    /// The table entry of a background, if any.
    pub fn fixed(&self, background: &str) -> Option<Lighting> {
        self.table.get(background).copied()
    }
}

type R<T> = Result<T, RecipeError>;

fn parse_lighting(s: &str) -> Result<Lighting, String> {
    s.parse()
        .map_err(|_| format!("unknown lighting `{s}` (use \"day\" or \"night\")"))
}

/// Resolve `[lighting] mode`, `[lighting] auto_threshold` and `[background.lighting]`.
/// Returns the draw of `mode` (`"auto"` as a constant when `mode` is auto) and the rules.
pub(super) fn resolve(
    cx: &Cx,
    l: &RawLighting,
    bg: &S<RawBackground>,
    backgrounds: &BTreeMap<String, Vec<Background>>,
) -> R<(Dist<String>, LightingCfg)> {
    let dsec = bg.get_ref().source.get_ref() == "dsec";
    let (draw, mode) = match &l.mode {
        None if dsec => (Dist::Const("auto".to_string()), LightingMode::Auto),
        None => (Dist::Const("day".to_string()), LightingMode::Draw),
        Some(m) if matches!(m.get_ref(), Dist::Const(v) if v == "auto") => {
            if !dsec {
                return Err(cx.err(
                    m.span(),
                    "lighting.mode",
                    "\"auto\" classifies DSEC sequences from their frames; synthetic scenes have their own lighting (set [background.synthetic] lighting, or draw mode \"day\" / \"night\")",
                ));
            }
            (m.get_ref().clone(), LightingMode::Auto)
        }
        Some(m) => {
            let d = cx.dist(&l.mode, "lighting.mode", Dist::Const("day".into()), None)?;
            let values: Vec<String> = match &d {
                Dist::Const(v) => vec![v.clone()],
                Dist::Choice { values } => values.clone(),
                _ => vec![],
            };
            for v in &values {
                if v == "auto" {
                    return Err(cx.err(
                        m.span(),
                        "lighting.mode",
                        "\"auto\" cannot be drawn: write `mode = \"auto\"`, or choose among \"day\" and \"night\"",
                    ));
                }
                parse_lighting(v).map_err(|e| cx.err(m.span(), "lighting.mode", e))?;
            }
            (d, LightingMode::Draw)
        }
    };
    let auto_threshold = match &l.auto_threshold {
        None => AUTO_THRESHOLD,
        Some(t) if t.get_ref().is_finite() && *t.get_ref() > 0.0 && *t.get_ref() < 1.0 => {
            *t.get_ref()
        }
        Some(t) => {
            return Err(cx.err(
                t.span(),
                "lighting.auto_threshold",
                format!("must be in (0, 1), got {}", t.get_ref()),
            ))
        }
    };
    let mut table = BTreeMap::new();
    if let Some(tab) = &bg.get_ref().lighting {
        if !dsec {
            return Err(cx.err(
                tab.span(),
                "background.lighting",
                "only for source = \"dsec\" (synthetic scenes: [background.synthetic] lighting)",
            ));
        }
        let names: Vec<&str> = backgrounds
            .values()
            .flatten()
            .map(|b| b.name.as_str())
            .collect();
        for (name, v) in tab.get_ref() {
            let key = format!("background.lighting.{name}");
            if !names.contains(&name.as_str()) {
                let mut known = names.iter().take(8).copied().collect::<Vec<_>>().join(", ");
                if names.len() > 8 {
                    known.push_str(&format!(", ... ({} in all)", names.len()));
                }
                return Err(cx.err(
                    v.span(),
                    &key,
                    format!("unknown sequence `{name}`: not one of [background.sequences] (the last path component names a sequence: {known})"),
                ));
            }
            let lighting = parse_lighting(v.get_ref()).map_err(|e| cx.err(v.span(), &key, e))?;
            table.insert(name.clone(), lighting);
        }
    }
    Ok((
        draw,
        LightingCfg {
            mode,
            table,
            auto_threshold,
        },
    ))
}
