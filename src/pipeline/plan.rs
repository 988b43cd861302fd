//! The plan: which output sequences, which samples, every sequence-level draw. Built from
//! the resolved recipe, the backgrounds' frame timestamps and, for `auto` lighting, a few
//! of their frames (`pipeline::lighting`; no event data), identical on every machine and
//! for every shard.

use super::lighting::{self, BackgroundLighting};
use super::PipelineError;
use crate::events::Micros;
use crate::recipe::{seed, Background, Recipe, SnowClip};
use serde::Serialize;

/// Frame timing of a background clip (from `timestamps.txt` and the exposures).
#[derive(Debug, Clone)]
pub struct BackgroundTiming {
    pub frame_t: Vec<Micros>,
    pub exposures: Vec<(Micros, Micros)>,
}

/// Per-sequence parameters (one draw per output sequence).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SeqDraw {
    pub lighting: String,
    pub haze_a: f64,
    pub haze_beta: f64,
    pub speed: f64,
    pub density: u32,
    pub flip: bool,
    pub alpha: f64,
    pub a_amb: f64,
    pub a_loc: f64,
    /// Placement jitter per density layer: (rotation deg, scale, tx, ty).
    pub jitter: Vec<[f64; 4]>,
}

#[derive(Debug, Clone, Serialize)]
pub struct SamplePlan {
    /// Sample name: the background frame index, 6 digits.
    pub name: String,
    pub frame_index: usize,
    pub frame_t: Micros,
    pub exposure: (Micros, Micros),
    /// Event window `[W0, W1)`.
    pub window: (Micros, Micros),
}

#[derive(Debug, Clone, Serialize)]
pub struct SequencePlan {
    /// Position in the plan (shard assignment: `index % N == I`).
    pub index: usize,
    pub split: String,
    pub name: String,
    pub background: Background,
    pub snow: SnowClip,
    pub draw: SeqDraw,
    /// `T_seq`: output time where the snowfall starts (first processed µs).
    pub t_seq: Micros,
    /// Last processed µs of the sequence (end of the last sample's range).
    pub t_end: Micros,
    pub samples: Vec<SamplePlan>,
    /// Why the sequence has its lighting (the background's decision).
    pub lighting: BackgroundLighting,
}

#[derive(Debug, Clone, Serialize)]
pub struct Plan {
    pub sequences: Vec<SequencePlan>,
    /// The lighting decision of every background, in recipe order.
    pub lighting: Vec<BackgroundLighting>,
    /// Problems worth telling (a forced lighting mode that contradicts `auto`), one per
    /// background at most.
    pub warnings: Vec<String>,
}

impl Plan {
    pub fn samples(&self) -> usize {
        self.sequences.iter().map(|s| s.samples.len()).sum()
    }

    /// The sequences of shard `i` of `n` (deterministic, disjoint, covering).
    pub fn shard(&self, i: usize, n: usize) -> Vec<&SequencePlan> {
        self.sequences.iter().filter(|s| s.index % n == i).collect()
    }
}

/// Draw the sequence-level parameters of output sequence `name`.
/// `night`: the background's lighting when it is fixed (a synthetic scene's own, the
/// `[background.lighting]` table or `auto`), which then wins over the `[lighting] mode` draw.
/// `A` and `a_loc` follow the lighting: `[haze] A` / `[lighting] a_loc` by day,
/// `night_A` / `night_a_loc` at night.
pub fn draw_sequence(recipe: &Recipe, name: &str, night: Option<bool>) -> SeqDraw {
    draw_sequence_seeded(recipe, recipe.seed, name, night)
}

/// The seed of the draws of `epoch` (augmentation, placement, haze, lighting, thinning):
/// the recipe seed at epoch 0 (what `generate` writes), else one derived from
/// (recipe seed, epoch). Backgrounds, snow clips and frames do not depend on it.
pub fn epoch_seed(recipe_seed: u64, epoch: u64) -> u64 {
    if epoch == 0 {
        recipe_seed
    } else {
        seed::derive(recipe_seed, "", "", &format!("epoch-{epoch}"))
    }
}

/// [`draw_sequence`] with another draw seed (see [`epoch_seed`]).
pub fn draw_sequence_seeded(
    recipe: &Recipe,
    draw_seed: u64,
    name: &str,
    night: Option<bool>,
) -> SeqDraw {
    let p = &recipe.params;
    let mut rng = seed::rng(draw_seed, name, seed::SEQUENCE_LEVEL, "params");
    let drawn = p.lighting.sample(&mut rng);
    let lighting = match night {
        Some(true) => "night".to_string(),
        Some(false) => "day".to_string(),
        None => drawn,
    };
    let day_a = p.haze_a.sample(&mut rng);
    let night_a = p.night_a.sample(&mut rng);
    let haze_beta = p.haze_beta.sample(&mut rng);
    let speed = p.speed.sample(&mut rng);
    let density = p.density.sample(&mut rng).max(1);
    let flip = p.flip.sample(&mut rng);
    let alpha = p.alpha.sample(&mut rng);
    let a_amb = p.a_amb.sample(&mut rng);
    let day_a_loc = p.a_loc.sample(&mut rng);
    let night_a_loc = p.night_a_loc.sample(&mut rng);
    let night = lighting == "night";
    let mut jr = seed::rng(draw_seed, name, seed::SEQUENCE_LEVEL, "placement");
    let jitter = (0..density)
        .map(|_| {
            [
                p.rotation_deg.sample(&mut jr),
                p.scale.sample(&mut jr),
                p.translate_px.sample(&mut jr),
                p.translate_px.sample(&mut jr),
            ]
        })
        .collect();
    SeqDraw {
        haze_a: if night { night_a } else { day_a },
        lighting,
        haze_beta,
        speed,
        density,
        flip,
        alpha,
        a_amb,
        a_loc: if night { night_a_loc } else { day_a_loc },
        jitter,
    }
}

/// What the planner needs to know of a background.
pub trait BackgroundInfo: Sync {
    fn timing(&self, bg: &Background) -> Result<BackgroundTiming, PipelineError>;
    /// The background's lighting decision (`pipeline::lighting::decide`).
    fn lighting(&self, split: &str, bg: &Background) -> Result<BackgroundLighting, PipelineError>;
}

/// Build the plan from the recipe and what `info` knows of the backgrounds.
pub fn build(recipe: &Recipe, info: &dyn BackgroundInfo) -> Result<Plan, PipelineError> {
    use rayon::prelude::*;
    let mut sequences = Vec::new();
    let mut all_lighting = Vec::new();
    let mut warnings = Vec::new();
    let margin = recipe.composite.margin();
    let stride = recipe.sampling.frame_stride as usize;
    for split in &recipe.splits {
        let mut timings = Vec::new();
        for bg in &split.backgrounds {
            timings.push(info.timing(bg)?);
        }
        // `auto` reads a few frames per background: in parallel, in recipe order.
        let lights: Vec<BackgroundLighting> = split
            .backgrounds
            .par_iter()
            .map(|bg| info.lighting(&split.name, bg))
            .collect::<Result<_, _>>()?;
        let first = sequences.len();
        for k in 0..split.sequences {
            let bi = k as usize % split.backgrounds.len();
            let bg = &split.backgrounds[bi];
            let tm = &timings[bi];
            let bl = &lights[bi];
            let name = format!("{}_s{k:03}", bg.name);
            let frames = split.frames.frames_of(k, split.sequences) as usize;
            let span = (frames - 1) * stride + 1;
            let avail = tm.frame_t.len().min(tm.exposures.len());
            if avail < span {
                return Err(PipelineError::Plan(format!(
                    "split `{}`: background `{}` has {avail} frames, output sequence `{name}` needs {span} ({frames} frames, stride {stride}); lower frames_per_sequence/samples or use longer sequences",
                    split.name, bg.name
                )));
            }
            let mut rng = seed::rng(recipe.seed, &name, seed::SEQUENCE_LEVEL, "start");
            let start = crate::recipe::Dist::Uniform {
                min: 0u32,
                max: (avail - span) as u32,
            }
            .sample(&mut rng) as usize;
            let mut samples = Vec::with_capacity(frames);
            for j in 0..frames {
                let fi = start + j * stride;
                let (t0, t1) = tm.exposures[fi];
                if t1 <= t0 {
                    return Err(PipelineError::Plan(format!(
                        "background `{}` frame {fi}: exposure [{}, {}] is empty",
                        bg.name, t0.0, t1.0
                    )));
                }
                let window = recipe.sampling.window.window(t0, t1, tm.frame_t[fi]);
                samples.push(SamplePlan {
                    name: format!("{fi:06}"),
                    frame_index: fi,
                    frame_t: tm.frame_t[fi],
                    exposure: (t0, t1),
                    window,
                });
            }
            let t_seq = samples
                .iter()
                .map(|s| s.window.0.min(s.exposure.0))
                .min()
                .unwrap_or_default()
                - margin;
            let t_end = samples
                .iter()
                .map(|s| s.window.1.max(s.exposure.1))
                .max()
                .unwrap_or_default()
                + margin;
            sequences.push(SequencePlan {
                index: sequences.len(),
                split: split.name.clone(),
                draw: draw_sequence(
                    recipe,
                    &name,
                    bl.lighting.map(|l| l == crate::render::Lighting::Night),
                ),
                name,
                background: bg.clone(),
                snow: split.snow[k as usize % split.snow.len()].clone(),
                t_seq,
                t_end,
                samples,
                lighting: bl.clone(),
            });
        }
        for bl in &lights {
            let drawn: Vec<&str> = sequences[first..]
                .iter()
                .filter(|s: &&SequencePlan| s.background.name == bl.background)
                .map(|s| s.draw.lighting.as_str())
                .collect();
            warnings.extend(lighting::contradiction(bl, &drawn));
        }
        all_lighting.extend(lights);
    }
    Ok(Plan {
        sequences,
        lighting: all_lighting,
        warnings,
    })
}
