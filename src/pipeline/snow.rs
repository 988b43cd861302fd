//! The snow of a sample: the sequence's draws (speed, flip, density, placement jitter) and
//! layer offsets as an [`augment::SnowAugment`], applied by `augment` (spec/compositing.md
//! §3: time map, flip, placement homography `H_i = S_i · B`, layers merged in (time,
//! layer, source index) order) to the source ranges of the sample, which are read from
//! the clip in one pass.

use super::plan::SequencePlan;
use super::sources::ClipEvents;
use super::PipelineError;
use crate::augment::{self, LayerAugment, Similarity, SnowAugment};
use crate::dataset::meta::SnowRef;
use crate::events::{Events, Micros, SensorSize};
use crate::recipe::seed;

/// Offsets `o_i` of every layer into the clip (source µs), drawn once per sequence so
/// that the layer covers the whole sequence at the drawn speed.
pub fn layer_offsets(
    recipe_seed: u64,
    seq: &SequencePlan,
    clip: &ClipEvents,
) -> Result<Vec<i64>, PipelineError> {
    let s = seq.draw.speed;
    let need = ((seq.t_end - seq.t_seq).0 as f64 * s).ceil() as i64 + 1;
    let room = (clip.end - clip.start).0 - need;
    if room < 0 {
        return Err(PipelineError::Plan(format!(
            "snow clip `{}` ({}) lasts {} ms; sequence `{}` needs {} ms at speed {s:.3} (use a longer clip or lower speeds)",
            seq.snow.name,
            clip.label,
            (clip.end - clip.start).0 / 1000,
            seq.name,
            need / 1000
        )));
    }
    let mut rng = seed::rng(recipe_seed, &seq.name, seed::SEQUENCE_LEVEL, "snow-offset");
    Ok((0..seq.draw.density)
        .map(|_| {
            let u = crate::recipe::Dist::Uniform {
                min: 0.0,
                max: room as f64,
            }
            .sample(&mut rng);
            clip.start.0 + u.floor() as i64
        })
        .collect())
}

/// The sequence's augmentation: drawn speed and flip, one layer per density with its
/// offset into the clip and its placement jitter (drawn in degrees, held in radians).
pub fn augmentation(
    recipe_seed: u64,
    seq: &SequencePlan,
    clip: &ClipEvents,
) -> Result<SnowAugment, PipelineError> {
    let offsets = layer_offsets(recipe_seed, seq, clip)?;
    let layers = offsets
        .iter()
        .enumerate()
        .map(|(i, &offset_us)| {
            let [rot, scale, tx, ty] = seq
                .draw
                .jitter
                .get(i)
                .copied()
                .unwrap_or([0.0, 1.0, 0.0, 0.0]);
            LayerAugment {
                offset_us,
                jitter: Similarity {
                    rotation_rad: rot.to_radians(),
                    scale,
                    tx,
                    ty,
                },
            }
        })
        .collect();
    let a = SnowAugment {
        speed: seq.draw.speed,
        flip: seq.draw.flip,
        layers,
    };
    a.validate()
        .map_err(|e| PipelineError::Plan(format!("sequence `{}`: [{e}]", seq.name)))?;
    Ok(a)
}

/// The placed snow of one sample.
#[derive(Debug)]
pub struct PlacedSnow {
    /// Snow events of `[a, b]` (output µs) in the target frame, time-sorted.
    pub events: Events,
    /// The source range read per layer.
    pub refs: Vec<SnowRef>,
    /// Events of the range that fall outside the target frame.
    pub outside: u64,
    pub augment: SnowAugment,
}

/// Placed snow of `[a, b]` (output µs).
pub fn place(
    recipe_seed: u64,
    seq: &SequencePlan,
    clip: &ClipEvents,
    dst: SensorSize,
    (a, b): (Micros, Micros),
) -> Result<PlacedSnow, PipelineError> {
    let aug = augmentation(recipe_seed, seq, clip)?;
    let s = aug.speed;
    let t_seq = seq.t_seq.0;
    // Source range of each layer: a little wider than [a, b] maps back to.
    let ranges: Vec<(Micros, Micros)> = aug
        .layers
        .iter()
        .map(|l| {
            let o = l.offset_us;
            let s0 = o + ((a.0 - t_seq) as f64 * s).floor() as i64 - 1;
            let s1 = o + ((b.0 - t_seq) as f64 * s).ceil() as i64 + 2;
            (Micros(s0), Micros(s1))
        })
        .collect();
    let refs = ranges
        .iter()
        .enumerate()
        .map(|(li, &(s0, s1))| SnowRef {
            path: clip.label.clone(),
            layer: li as u32,
            offset_us: aug.layers[li].offset_us,
            t0: s0.0,
            t1: s1.0,
        })
        .collect();
    let sources = clip.read_ranges(&ranges)?;
    let mut placed = Vec::with_capacity(sources.len());
    let mut outside = 0u64;
    for (li, ev) in sources.iter().enumerate() {
        // The source events whose mapped time falls in [a, b] (the time map is monotone).
        let o = aug.layers[li].offset_us;
        let tm = |t: i64| augment::time_map(t, o, s, t_seq);
        let i0 = ev.t.partition_point(|&t| tm(t) < a.0);
        let i1 = ev.t.partition_point(|&t| tm(t) <= b.0).max(i0);
        let inr = ev.slice(i0..i1);
        let layer = augment::apply_layer(&inr, clip.size, dst, &aug, li, t_seq);
        outside += (inr.len() - layer.len()) as u64;
        placed.push(layer);
    }
    let refs_ev: Vec<&Events> = placed.iter().collect();
    Ok(PlacedSnow {
        events: crate::events::kmerge(&refs_ev),
        refs,
        outside,
        augment: aug,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recipe::{Background, BackgroundKind, ClipKind, SnowClip};

    fn seq(speed: f64, flip: bool, jitter: Vec<[f64; 4]>) -> SequencePlan {
        SequencePlan {
            index: 0,
            split: "train".into(),
            name: "s".into(),
            background: Background {
                name: "b".into(),
                kind: BackgroundKind::Dsec { dir: "b".into() },
            },
            snow: SnowClip {
                name: "c".into(),
                kind: ClipKind::Simulated { index: 0 },
            },
            draw: crate::pipeline::SeqDraw {
                lighting: "day".into(),
                haze_a: 0.8,
                haze_beta: 1.0,
                speed,
                density: jitter.len() as u32,
                flip,
                alpha: 1.0,
                a_amb: 0.9,
                a_loc: 0.6,
                jitter,
            },
            t_seq: Micros(1_000_000),
            t_end: Micros(1_050_000),
            samples: vec![],
            lighting: crate::pipeline::lighting::BackgroundLighting {
                split: "train".into(),
                background: "b".into(),
                source: crate::pipeline::lighting::LightingSource::Table,
                lighting: Some(crate::render::Lighting::Day),
                auto: None,
            },
        }
    }

    #[test]
    fn placement_is_augment_applied_to_the_clip_and_cut_to_the_range() {
        let src = SensorSize::new(64, 48);
        let mut ev = Events::new();
        for i in 0..20_000i64 {
            ev.push(
                (i % 64) as u16,
                ((i / 64) % 48) as u16,
                i * 7,
                (i % 2) as u8,
            );
        }
        let clip = ClipEvents::memory(ev.clone(), src, Micros(0), Micros(140_000), "m".into());
        let sq = seq(
            1.3,
            true,
            vec![[4.0, 1.05, 3.0, -2.0], [-2.0, 0.95, 0.0, 5.0]],
        );
        let dst = SensorSize::new(32, 24);
        let (a, b) = (Micros(1_010_000), Micros(1_030_000));
        let p = place(7, &sq, &clip, dst, (a, b)).unwrap();
        // The same as augment over the whole clip, then cut to [a, b].
        let all = augment::apply(&ev, src, dst, &p.augment, sq.t_seq.0);
        let r = all.t.partition_point(|&t| t < a.0)..all.t.partition_point(|&t| t <= b.0);
        assert_eq!(p.events, all.slice(r));
        assert!(p.events.len() > 1000 && p.outside > 0);
        assert_eq!(p.augment.layers.len(), 2);
        assert!((p.augment.layers[0].jitter.rotation_rad - 4f64.to_radians()).abs() < 1e-15);
    }
}
