//! The snow of a sample: the sequence's draws (speed, flip, density, placement jitter) and
//! layer offsets as an [`augment::SnowAugment`], applied by `augment` (spec/compositing.md
//! §3: time map, flip, placement homography `H_i = S_i · B`, layers merged in (time,
//! layer, source index) order) to the source ranges of the sample, which are read from
//! the clip in one pass.

use super::clip::RangeReader;
use super::plan::SequencePlan;
use super::sources::ClipEvents;
use super::PipelineError;
use crate::augment::{self, Keep, LayerAugment, Similarity, SnowAugment};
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

/// Placed snow of `[a, b]` (output µs), whole (the events of [`SnowStream`] in one piece).
pub fn place(
    recipe_seed: u64,
    seq: &SequencePlan,
    clip: &ClipEvents,
    dst: SensorSize,
    span: (Micros, Micros),
) -> Result<PlacedSnow, PipelineError> {
    let mut s = SnowStream::open(recipe_seed, seq, clip, dst, span)?;
    let events = s.next(None)?;
    Ok(PlacedSnow {
        events,
        refs: s.refs(),
        outside: s.outside(),
        augment: s.aug,
    })
}

/// The placed snow of `[a, b]` (output µs) in pieces of output time, so that memory
/// follows the piece rather than the sample's range: each layer's source range is read in
/// consecutive, disjoint pieces (every source event once), mapped through its layer, and
/// the layers are merged in (time, layer, source index) order up to the first time a
/// later piece of some layer could still reach (the time map is monotone). The pieces
/// joined are exactly [`place`]'s events, for any piece boundaries.
pub struct SnowStream<'a> {
    aug: SnowAugment,
    reader: RangeReader<'a>,
    label: String,
    src: SensorSize,
    dst: SensorSize,
    t_seq: i64,
    span: (Micros, Micros),
    /// Source range `[s0, s1)` of each layer: a little wider than `[a, b]` maps back to.
    ranges: Vec<(Micros, Micros)>,
    /// Per layer, the next source µs to read.
    pos: Vec<i64>,
    /// Per layer, placed events not returned yet.
    pending: Vec<Events>,
    outside: u64,
    /// ON events placed after this output µs are dropped (see [`SnowStream::drop_ons_after`]).
    ons_until: i64,
}

impl<'a> SnowStream<'a> {
    /// The sequence's augmentation and each layer's source range for `[a, b]`; reads
    /// nothing yet (but formats without an index, see [`ClipEvents::range_reader`]).
    pub fn open(
        recipe_seed: u64,
        seq: &SequencePlan,
        clip: &'a ClipEvents,
        dst: SensorSize,
        (a, b): (Micros, Micros),
    ) -> Result<Self, PipelineError> {
        let aug = augmentation(recipe_seed, seq, clip)?;
        let s = aug.speed;
        let t_seq = seq.t_seq.0;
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
        let reader = clip.range_reader(&ranges)?;
        let n = ranges.len();
        Ok(Self {
            pos: ranges.iter().map(|r| r.0 .0).collect(),
            pending: vec![Events::new(); n],
            aug,
            reader,
            label: clip.label.clone(),
            src: clip.size,
            dst,
            t_seq,
            span: (a, b),
            ranges,
            outside: 0,
            ons_until: i64::MAX,
        })
    }

    /// From now on, drop the ON events placed after output µs `t` (they still count in
    /// [`SnowStream::outside`]). For a caller to whom no ON after `t` matters: the pairing
    /// of §4 looks back from an OFF to earlier ONs, never forward, so the OFFs after `t`
    /// still close and extend the ONs up to `t` exactly as before.
    pub fn drop_ons_after(&mut self, t: Micros) {
        self.ons_until = t.0;
    }

    /// The source range read per layer.
    pub fn refs(&self) -> Vec<SnowRef> {
        self.ranges
            .iter()
            .enumerate()
            .map(|(li, &(s0, s1))| SnowRef {
                path: self.label.clone(),
                layer: li as u32,
                offset_us: self.aug.layers[li].offset_us,
                t0: s0.0,
                t1: s1.0,
            })
            .collect()
    }

    /// Events of the ranges read so far that fall outside the target frame.
    pub fn outside(&self) -> u64 {
        self.outside
    }

    pub fn augment(&self) -> &SnowAugment {
        &self.aug
    }

    /// The next placed events, time-sorted after those returned before: about those
    /// before output time `until` (a few at or just past it may come, and some before it
    /// may wait for the next call while another layer could still precede them); with
    /// `None`, all that are left.
    pub fn next(&mut self, until: Option<Micros>) -> Result<Events, PipelineError> {
        let (a, b) = self.span;
        let s = self.aug.speed;
        let mut bound = i64::MAX;
        for li in 0..self.ranges.len() {
            let (_, s1) = self.ranges[li];
            let o = self.aug.layers[li].offset_us;
            let p0 = self.pos[li];
            let p1 = match until {
                None => s1.0,
                Some(u) => (o + ((u.0 - self.t_seq) as f64 * s).floor() as i64).clamp(p0, s1.0),
            };
            if p1 > p0 {
                let ev = self.reader.read(li, Micros(p0), Micros(p1))?;
                // The source events whose mapped time falls in [a, b] (the map is monotone).
                let tm = |t: i64| augment::time_map(t, o, s, self.t_seq);
                let i0 = ev.t.partition_point(|&t| tm(t) < a.0);
                let i1 = ev.t.partition_point(|&t| tm(t) <= b.0).max(i0);
                // From `ik` on, the ONs are dropped (`drop_ons_after`).
                let ik =
                    ev.t.partition_point(|&t| tm(t) <= self.ons_until)
                        .clamp(i0, i1);
                let mut inside = 0;
                for (r, keep) in [(i0..ik, Keep::All), (ik..i1, Keep::Off)] {
                    if !r.is_empty() {
                        inside += augment::place_into(
                            &ev,
                            r,
                            self.src,
                            self.dst,
                            &self.aug,
                            li,
                            self.t_seq,
                            keep,
                            &mut self.pending[li],
                        );
                    }
                }
                self.outside += (i1 - i0 - inside) as u64;
                self.pos[li] = p1;
            }
            // Events still to come from this layer map to `tm(p1)` or later.
            if p1 < s1.0 {
                bound = bound.min(augment::time_map(p1, o, s, self.t_seq));
            }
        }
        let heads: Vec<Events> = self
            .pending
            .iter_mut()
            .map(|p| take_before(p, bound))
            .collect();
        Ok(match heads.len() {
            1 => heads.into_iter().next().unwrap_or_default(),
            _ => {
                let refs: Vec<&Events> = heads.iter().collect();
                crate::events::kmerge(&refs)
            }
        })
    }
}

/// Remove and return the events of `ev` (time-sorted) before `t`.
fn take_before(ev: &mut Events, t: i64) -> Events {
    let k = ev.t.partition_point(|&v| v < t);
    if k == ev.len() {
        return std::mem::take(ev);
    }
    if k == 0 {
        return Events::new();
    }
    // The events past `t` are few (those mapped to the piece's last µs): they move, the
    // head is handed over without a copy.
    let rest = ev.split_off(k);
    std::mem::replace(ev, rest)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::recipe::{Background, BackgroundKind, ClipKind, SnowClip};

    pub(crate) fn seq(speed: f64, flip: bool, jitter: Vec<[f64; 4]>) -> SequencePlan {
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
