//! The snow of a sample: the per-sequence augmentation of spec/compositing.md §3 applied
//! to the clip events of the sample's range — time map (speed, layer offset), flip,
//! density layers merged in (time, layer, source index) order, placement homography
//! `H_i = S_i · B` into the target frame.
//!
//! This is the pipeline's glue until `augment` lands on main; it follows §3 to the letter.

use super::plan::SequencePlan;
use super::sources::ClipEvents;
use super::PipelineError;
use crate::dataset::meta::SnowRef;
use crate::events::{Events, Micros, SensorSize};
use crate::recipe::seed;
use nalgebra::Matrix3;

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

/// `B`: uniform scale `max(Wt/Ws, Ht/Hs)` about both centres.
fn base(src: SensorSize, dst: SensorSize) -> Matrix3<f64> {
    let (ws, hs) = (src.width as f64, src.height as f64);
    let (wt, ht) = (dst.width as f64, dst.height as f64);
    let k = (wt / ws).max(ht / hs);
    Matrix3::new(
        k,
        0.0,
        (wt - 1.0) / 2.0 - k * (ws - 1.0) / 2.0,
        0.0,
        k,
        (ht - 1.0) / 2.0 - k * (hs - 1.0) / 2.0,
        0.0,
        0.0,
        1.0,
    )
}

/// `S_i`: rotation (degrees), scale and translation about the target centre.
fn jitter(dst: SensorSize, [rot, scale, tx, ty]: [f64; 4]) -> Matrix3<f64> {
    let (cx, cy) = (
        (dst.width as f64 - 1.0) / 2.0,
        (dst.height as f64 - 1.0) / 2.0,
    );
    let (sn, cs) = rot.to_radians().sin_cos();
    let (a, b) = (scale * cs, scale * sn);
    Matrix3::new(
        a,
        -b,
        cx + tx - (a * cx - b * cy),
        b,
        a,
        cy + ty - (b * cx + a * cy),
        0.0,
        0.0,
        1.0,
    )
}

/// Placed snow of `[a, b]` (output µs), the layers' source references, and the number of
/// events dropped outside the frame.
pub fn place(
    recipe_seed: u64,
    seq: &SequencePlan,
    clip: &ClipEvents,
    dst: SensorSize,
    (a, b): (Micros, Micros),
) -> Result<(Events, Vec<SnowRef>, u64), PipelineError> {
    let offsets = layer_offsets(recipe_seed, seq, clip)?;
    let s = seq.draw.speed;
    let src = clip.size;
    let bm = base(src, dst);
    // (t, layer, index, x, y, p)
    let mut all: Vec<(i64, u32, usize, u16, u16, u8)> = Vec::new();
    let mut refs = Vec::new();
    let mut outside = 0u64;
    for (li, &o) in offsets.iter().enumerate() {
        let h = jitter(
            dst,
            seq.draw
                .jitter
                .get(li)
                .copied()
                .unwrap_or([0.0, 1.0, 0.0, 0.0]),
        ) * bm;
        let s0 = o + ((a - seq.t_seq).0 as f64 * s).floor() as i64 - 1;
        let s1 = o + ((b - seq.t_seq).0 as f64 * s).ceil() as i64 + 2;
        refs.push(SnowRef {
            path: clip.label.clone(),
            layer: li as u32,
            offset_us: o,
            t0: s0,
            t1: s1,
        });
        let src_ev = clip
            .read_ranges(&[(Micros(s0), Micros(s1))])?
            .pop()
            .unwrap_or_default();
        for i in 0..src_ev.len() {
            let t = seq.t_seq.0 + (((src_ev.t[i] - o) as f64) / s + 0.5).floor() as i64;
            if t < a.0 || t > b.0 {
                continue;
            }
            let mut x = src_ev.x[i] as f64;
            if seq.draw.flip {
                x = src.width as f64 - 1.0 - x;
            }
            let v = h * nalgebra::Vector3::new(x, src_ev.y[i] as f64, 1.0);
            if v.z <= 0.0 {
                outside += 1;
                continue;
            }
            let (u, w) = ((v.x / v.z + 0.5).floor(), (v.y / v.z + 0.5).floor());
            if u < 0.0 || w < 0.0 || u >= dst.width as f64 || w >= dst.height as f64 {
                outside += 1;
                continue;
            }
            all.push((t, li as u32, i, u as u16, w as u16, src_ev.p[i]));
        }
    }
    all.sort_unstable_by_key(|e| (e.0, e.1, e.2));
    let mut ev = Events::with_capacity(all.len());
    for (t, _, _, x, y, p) in all {
        ev.push(x, y, t, p);
    }
    Ok((ev, refs, outside))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base_maps_centres_and_fills_the_target() {
        let b = base(SensorSize::new(1280, 720), SensorSize::new(640, 480));
        let c = b * nalgebra::Vector3::new(639.5, 359.5, 1.0);
        assert!((c.x - 319.5).abs() < 1e-9 && (c.y - 239.5).abs() < 1e-9);
        // k = max(0.5, 0.667): the height fills, the width is cropped.
        assert!((b[(0, 0)] - 480.0 / 720.0).abs() < 1e-12);
        let j = jitter(SensorSize::new(640, 480), [90.0, 1.0, 0.0, 0.0]);
        let c = j * nalgebra::Vector3::new(319.5, 239.5, 1.0);
        assert!((c.x - 319.5).abs() < 1e-9 && (c.y - 239.5).abs() < 1e-9);
    }
}
