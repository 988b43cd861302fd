//! Lighting of each background (day or night), decided when the plan is built:
//! `[background.lighting]` table > forced `[lighting] mode` draw > `auto`, which classifies
//! a DSEC sequence from its own frames. Synthetic scenes keep the lighting they were
//! generated with.
//!
//! **The `auto` rule.** [`AUTO_FRAMES`] frames spread evenly over the sequence (first and
//! last included) are read; for each, the statistic is the median luma
//! (`0.299 R + 0.587 G + 0.114 B` of the 8-bit values / 255, no linearisation) of the upper
//! half of the frame, where a forward-looking car camera sees the sky and the façades.
//! The sequence's value is the median of the frame statistics, and it is night when the
//! value is below the threshold (`[lighting] auto_threshold`, default
//! [`crate::recipe::lighting::AUTO_THRESHOLD`]). Medians make the value robust to lamps,
//! headlights and lit windows at night (small bright areas) and to a single odd frame
//! (a tunnel, a glare). Measured values and why the threshold lies where it does:
//! docs/recipe.md, "Day and night".

use super::PipelineError;
use crate::io::dsec::DsecSequence;
use crate::io::images;
use crate::recipe::{Background, BackgroundKind, LightingMode, Recipe};
use crate::render::Lighting;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Frames read by `auto` per sequence (fewer if the sequence has fewer).
pub const AUTO_FRAMES: usize = 5;

/// What `auto` saw in a sequence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AutoLighting {
    pub lighting: Lighting,
    /// Median over the sampled frames of each frame's upper-half median luma, in [0, 1].
    pub value: f64,
    /// Below it: night.
    pub threshold: f64,
    /// The frames read (indices into `images/left/rectified/`) and their statistics.
    pub frames: Vec<usize>,
    pub frame_values: Vec<f64>,
}

/// The statistic of one frame: the median luma of its upper half (rows `0 .. ceil(h/2)`).
pub fn frame_statistic(img: &images::Rgb) -> f64 {
    let (w, h) = img.dims();
    let n = w * h.div_ceil(2);
    let [r, g, b] = &img.planes;
    let mut y: Vec<f64> = (0..n)
        .map(|i| 0.299 * r[i] + 0.587 * g[i] + 0.114 * b[i])
        .collect();
    median_in_place(&mut y)
}

/// Indices of the frames `auto` reads out of `n`: [`AUTO_FRAMES`] evenly spread.
pub fn auto_frames(n: usize) -> Vec<usize> {
    let k = AUTO_FRAMES.min(n);
    match k {
        0 => vec![],
        1 => vec![0],
        _ => (0..k)
            .map(|i| (i * (n - 1) + (k - 1) / 2) / (k - 1))
            .collect(),
    }
}

/// The median (mean of the two middle values for an even count); NaN when empty.
fn median_in_place(v: &mut [f64]) -> f64 {
    let n = v.len();
    if n == 0 {
        return f64::NAN;
    }
    let (_, hi, _) = v.select_nth_unstable_by(n / 2, f64::total_cmp);
    let hi = *hi;
    if n % 2 == 1 {
        return hi;
    }
    let lo = v[..n / 2].iter().copied().fold(f64::NEG_INFINITY, f64::max);
    0.5 * (lo + hi)
}

/// Classify a sequence from its frame files (`frames`: all frames, in order).
pub fn classify_frames(frames: &[PathBuf], threshold: f64) -> Result<AutoLighting, PipelineError> {
    let idx = auto_frames(frames.len());
    if idx.is_empty() {
        return Err(PipelineError::Missing {
            stage: "lighting",
            what: "no frames to classify (images/left/rectified/ is empty)".into(),
        });
    }
    let mut values = Vec::with_capacity(idx.len());
    for &i in &idx {
        values.push(frame_statistic(&images::read_rgb(&frames[i])?));
    }
    let value = median_in_place(&mut values.clone());
    Ok(AutoLighting {
        lighting: if value < threshold {
            Lighting::Night
        } else {
            Lighting::Day
        },
        value,
        threshold,
        frames: idx,
        frame_values: values,
    })
}

/// Classify a DSEC sequence folder.
pub fn classify_sequence(
    seq: &DsecSequence,
    threshold: f64,
) -> Result<AutoLighting, PipelineError> {
    classify_frames(&seq.frames, threshold).map_err(|e| match e {
        PipelineError::Missing { stage, what } => PipelineError::Missing {
            stage,
            what: format!("{}: {what}", seq.root.display()),
        },
        e => e,
    })
}

/// Where a background's lighting comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LightingSource {
    /// `mode = "auto"`: classified from the frames.
    Auto,
    /// `[background.lighting]`.
    Table,
    /// The `[lighting] mode` draw, per output sequence (a forced mode).
    Drawn,
    /// A synthetic scene's own lighting.
    Scene,
}

impl LightingSource {
    pub fn name(self) -> &'static str {
        match self {
            LightingSource::Auto => "auto",
            LightingSource::Table => "table",
            LightingSource::Drawn => "drawn",
            LightingSource::Scene => "scene",
        }
    }
}

/// The lighting decision for one background.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BackgroundLighting {
    pub split: String,
    pub background: String,
    pub source: LightingSource,
    /// The background's lighting; `None` when drawn per output sequence.
    pub lighting: Option<Lighting>,
    /// `auto`'s classification (source `auto`, and a forced draw over a DSEC sequence,
    /// which is checked against it).
    pub auto: Option<AutoLighting>,
}

/// Decide the lighting of `bg`. `scene_night`: a synthetic scene's own lighting;
/// `frames`: the frame files of a DSEC background (read only when `auto` is needed).
pub fn decide(
    recipe: &Recipe,
    split: &str,
    bg: &Background,
    scene_night: Option<bool>,
    frames: &dyn Fn() -> Result<Vec<PathBuf>, PipelineError>,
) -> Result<BackgroundLighting, PipelineError> {
    let cfg = &recipe.lighting;
    let mut out = BackgroundLighting {
        split: split.to_string(),
        background: bg.name.clone(),
        source: LightingSource::Drawn,
        lighting: None,
        auto: None,
    };
    if let Some(night) = scene_night {
        out.source = LightingSource::Scene;
        out.lighting = Some(if night {
            Lighting::Night
        } else {
            Lighting::Day
        });
        return Ok(out);
    }
    if let Some(l) = cfg.fixed(&bg.name) {
        out.source = LightingSource::Table;
        out.lighting = Some(l);
        return Ok(out);
    }
    if !matches!(bg.kind, BackgroundKind::Dsec { .. }) {
        return Ok(out);
    }
    let auto = classify_frames(&frames()?, cfg.auto_threshold).map_err(|e| {
        PipelineError::Stage(format!("background `{}`: lighting \"auto\": {e}", bg.name))
    })?;
    if cfg.mode == LightingMode::Auto {
        out.source = LightingSource::Auto;
        out.lighting = Some(auto.lighting);
    }
    out.auto = Some(auto);
    Ok(out)
}

/// The warning for a forced mode that contradicts `auto` on `n_wrong` of the `n` output
/// sequences drawn over a background; `None` when none does.
pub fn contradiction(bl: &BackgroundLighting, drawn: &[&str]) -> Option<String> {
    let auto = bl
        .auto
        .as_ref()
        .filter(|_| bl.source == LightingSource::Drawn)?;
    let seen = auto.lighting.to_string();
    let wrong = drawn.iter().filter(|d| **d != seen).count();
    (wrong > 0).then(|| {
        format!(
            "background `{}` (split `{}`): [lighting] mode forces {} on {wrong} of {} output sequences, but \"auto\" sees {seen} (upper-half median luma {:.3} {} threshold {:.3}); remove `mode` to let \"auto\" decide, or fix it in [background.lighting]",
            bl.background,
            bl.split,
            if seen == "day" { "night" } else { "day" },
            drawn.len(),
            auto.value,
            if auto.lighting == Lighting::Night { "<" } else { ">=" },
            auto.threshold,
        )
    })
}

/// The frame files of a DSEC sequence folder.
pub fn frames_of(dir: &Path) -> Result<Vec<PathBuf>, PipelineError> {
    Ok(DsecSequence::open(dir)?.frames)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn img(w: usize, h: usize, f: impl Fn(usize, usize) -> f64) -> images::Rgb {
        let p: Vec<f64> = (0..w * h).map(|i| f(i % w, i / w)).collect();
        images::Rgb::from_planes(w, h, [p.clone(), p.clone(), p]).unwrap()
    }

    #[test]
    fn the_statistic_is_the_median_of_the_upper_half() {
        // Dark sky over a bright road: the road does not count.
        assert_eq!(
            frame_statistic(&img(4, 4, |_, y| if y < 2 { 0.1 } else { 0.9 })),
            0.1
        );
        // Small lamps in a dark sky do not move the median.
        let lamps = img(10, 10, |x, y| if y < 5 && x == 3 { 1.0 } else { 0.05 });
        assert!((frame_statistic(&lamps) - 0.05).abs() < 1e-12);
        // Odd height: the middle row belongs to the upper half; even count: mean of middles.
        let v = frame_statistic(&img(2, 3, |x, y| {
            if y == 2 {
                1.0
            } else {
                (x + 2 * y) as f64 * 0.1
            }
        }));
        assert!((v - 0.15).abs() < 1e-12, "{v}");
        // Grey channels: BT.601 weights.
        let p = vec![1.0; 4];
        let z = vec![0.0; 4];
        let g = images::Rgb::from_planes(2, 2, [z.clone(), p, z]).unwrap();
        assert!((frame_statistic(&g) - 0.587).abs() < 1e-12);
    }

    #[test]
    fn frames_are_spread_over_the_sequence() {
        assert_eq!(auto_frames(0), Vec::<usize>::new());
        assert_eq!(auto_frames(1), vec![0]);
        assert_eq!(auto_frames(3), vec![0, 1, 2]);
        assert_eq!(auto_frames(5), vec![0, 1, 2, 3, 4]);
        assert_eq!(auto_frames(101), vec![0, 25, 50, 75, 100]);
        assert_eq!(auto_frames(8), vec![0, 2, 4, 5, 7]);
    }

    #[test]
    fn a_sequence_without_frames_is_an_error() {
        let e = classify_frames(&[], 0.2).unwrap_err().to_string();
        assert!(e.contains("no frames"), "{e}");
    }

    fn bl(source: LightingSource, auto: Lighting) -> BackgroundLighting {
        BackgroundLighting {
            split: "train".into(),
            background: "seq".into(),
            source,
            lighting: None,
            auto: Some(AutoLighting {
                lighting: auto,
                value: 0.08,
                threshold: 0.2,
                frames: vec![0],
                frame_values: vec![0.08],
            }),
        }
    }

    #[test]
    fn only_a_contradicting_draw_warns() {
        let b = bl(LightingSource::Drawn, Lighting::Night);
        let w = contradiction(&b, &["day", "night", "day"]).unwrap();
        assert!(w.contains("forces day on 2 of 3 output sequences"), "{w}");
        assert!(w.contains("luma 0.080 < threshold 0.200"), "{w}");
        assert_eq!(contradiction(&b, &["night", "night"]), None);
        let a = bl(LightingSource::Auto, Lighting::Night);
        assert_eq!(contradiction(&a, &["day"]), None);
    }
}
