//! One sample, end to end: background events of the window (+ margin) rectified, the frame
//! warped into camRect0, depth -> haze, snow placed, matte + snowy image, composite ->
//! merged events + voxel, then every file staged and committed atomically.

use super::plan::{SamplePlan, SequencePlan};
use super::sources::{BackgroundData, Sources as InputSources};
use super::PipelineError;
use crate::composite::{self, CompositeParams, Frame, ThinningKey, LABEL_BACKGROUND};
use crate::dataset::meta::*;
use crate::dataset::{evsnow_voxel, npy, SampleNames, SampleStage};
use crate::events::{Events, Micros, SensorSize};
use crate::io::images::{self, Rgb};
use crate::recipe::{DepthCfg, Recipe};
use std::collections::BTreeMap;
use std::path::Path;

/// What a finished sample leaves: the hashes of its files (meta included).
pub type SampleHashes = BTreeMap<String, String>;

/// Images and events of a sample before they are written.
struct Rendered {
    gt: Rgb,
    hazy: Rgb,
    snowy: Rgb,
    mask: Vec<u8>,
    depth: Vec<f32>,
    events: Events,
    labels: Vec<u8>,
    counts: CountsMeta,
    occluded_fraction: f64,
    snow_refs: Vec<SnowRef>,
    snow_augment: crate::augment::SnowAugment,
}

impl Rendered {
    fn size(&self) -> SensorSize {
        SensorSize::new(self.gt.width as u16, self.gt.height as u16)
    }
}

pub struct SampleJob<'a> {
    pub sources: &'a InputSources<'a>,
    pub seq: &'a SequencePlan,
    pub sample: &'a SamplePlan,
    /// Seed of the sample's draws (snow offsets, thinning stream): the recipe seed for
    /// what `generate` writes, [`super::plan::epoch_seed`] for another epoch.
    pub draw_seed: u64,
}

/// One sample computed in memory: the arrays `generate` writes for it (images as the
/// 8-bit PNGs hold them, interleaved `H x W x 3`), and its meta.
#[derive(Debug, Clone)]
pub struct SampleArrays {
    pub size: SensorSize,
    /// `masked_images/<name>.png`: the snowy image.
    pub snowy: Vec<u8>,
    /// `gt_images/<name>.png`.
    pub gt: Vec<u8>,
    /// `haze_images/<name>.png`.
    pub haze: Vec<u8>,
    /// `mask/<name>.png`, `H x W`.
    pub mask: Vec<u8>,
    /// `depth/<name>.exr`: the normalised depth `d`, `H x W`.
    pub depth: Vec<f32>,
    /// `events/events_<name>.h5` with its labels.
    pub events: Events,
    pub labels: Vec<u8>,
    /// `voxel/events_<name>.npy` (EVSnow layout only), `H x W x BINS`.
    pub voxel: Option<Vec<f32>>,
    /// `meta/<name>.json`; its `hashes` are empty unless asked for.
    pub meta: SampleMeta,
}

impl SampleJob<'_> {
    fn recipe(&self) -> &Recipe {
        self.sources.recipe
    }

    /// Range of output time processed for this sample: `[min(W0,t0) - L, max(W1,t1) + L]`.
    fn range(&self) -> (Micros, Micros) {
        let l = self.recipe().composite.margin();
        let s = self.sample;
        (
            s.window.0.min(s.exposure.0) - l,
            s.window.1.max(s.exposure.1) + l,
        )
    }

    fn frame(&self, bg: &BackgroundData, size: SensorSize) -> Result<Rgb, PipelineError> {
        let path = bg.seq.frames.get(self.sample.frame_index).ok_or_else(|| {
            PipelineError::Stage(format!(
                "{}: frame {} is missing",
                bg.seq.root.display(),
                self.sample.frame_index
            ))
        })?;
        // The frame's samples as stored (a 1440 x 1080 DSEC frame: 4.7 MB as u8, 37 MB as
        // f64 planes); the warp normalises the pixels it reads, bit for bit as read_rgb.
        let img = images::read_rgb_samples(path)?;
        let h = crate::calib::event_view_homography(&bg.calib)?;
        Ok(crate::calib::warp_to_event_view(
            &img,
            &h,
            (size.width as usize, size.height as usize),
        ))
    }

    /// The normalised depth `d` in the target frame, from the recipe's depth source.
    fn depth(&self, bg: &BackgroundData, gt: &Rgb) -> Result<Vec<f32>, PipelineError> {
        use crate::depth::DepthSource;
        let z_far = self.recipe().params.z_far_m;
        let map = match &self.recipe().depth {
            DepthCfg::Known => {
                crate::depth::KnownDepth::open(&bg.seq.root, self.sample.frame_index, z_far)?
                    .depth(gt)?
            }
            DepthCfg::Onnx { .. } => self.sources.onnx()?.depth(gt)?,
            DepthCfg::DsecDisparity => {
                let path = disparity_for(bg, self.sample.frame_t)?;
                let fill = crate::depth::FillParams::default();
                crate::depth::DsecDisparityDepth::from_png(&path, &bg.calib, fill, z_far)?
                    .depth(gt)?
            }
        };
        Ok(map.normalised()?)
    }

    fn render(&self) -> Result<Rendered, PipelineError> {
        let recipe = self.recipe();
        let d = &self.seq.draw;
        let bg = self.sources.background(&self.seq.background)?;
        let size = bg.rectify.size;
        let (a, b) = self.range();
        // Frame side.
        let gt = self.frame(&bg, size)?;
        let depth = self.depth(&bg, &gt)?;
        let hazy = crate::render::haze(&gt, &depth, d.haze_a, d.haze_beta)?;
        let l_haze = hazy.luminance();
        let light = crate::render::SnowLight {
            a_amb: d.a_amb,
            a_loc: d.a_loc,
            light_sigma_px: recipe.params.light_sigma_px,
        };
        let bright = crate::render::brightness(&l_haze, d.haze_a, &light)?;
        // Events: the background of the range (rectified into camRect0) and the placed
        // snow, composited in pieces of output time (memory follows the piece).
        let clip = self.sources.clip(&self.seq.snow)?;
        let mut snow =
            super::snow::SnowStream::open(self.draw_seed, self.seq, &clip, size, (a, b))?;
        let params = self.composite_params();
        let (t0, t1) = self.sample.exposure;
        // The range holds max(w, m) before and after the exposure: the matte the
        // compositor measures from it is exact.
        let spans = super::streamed::Spans {
            range: (a, b),
            window: self.sample.window,
            exposure: (t0, t1),
        };
        let frame = Frame {
            size,
            luminance: l_haze.data,
            brightness: bright.data.clone(),
            keep_probability: recipe
                .composite
                .haze_thinning
                .then(|| keep_probability(&gt, &depth, d.haze_a, d.haze_beta)),
        };
        let mut read_bg = |t0, t1| -> Result<(Events, u64), PipelineError> {
            let raw = bg.events.read_window(t0, t1)?;
            Ok(crate::io::dsec::rectify(&raw, &bg.rectify))
        };
        let st = super::streamed::composite_pieces(
            &mut read_bg,
            &mut snow,
            &frame,
            &params,
            spans,
            super::streamed::PIECE_US,
        )?;
        drop(frame);
        let matte = st.matte;
        let cov = matte.coverage();
        let blend = recipe.params.blend.parse().map_err(PipelineError::Stage)?;
        let snowy = crate::render::snowy(&hazy, &cov, &bright, d.alpha, blend)?;
        let mask = matte.mask(recipe.composite.mask_threshold);
        let (events, labels) = (st.events, st.labels);
        let bg_kept = labels.iter().filter(|&&l| l == LABEL_BACKGROUND).count() as u64;
        let snow_kept = labels.len() as u64 - bg_kept;
        let counts = CountsMeta {
            background_kept: bg_kept,
            background_dropped: st.background_in_window.saturating_sub(bg_kept),
            snow_kept,
            snow_dropped: st.snow_in_window.saturating_sub(snow_kept),
            background_outside: st.background_outside,
            snow_outside: snow.outside(),
        };
        let (snow_refs, snow_augment) = (snow.refs(), snow.augment().clone());
        Ok(Rendered {
            occluded_fraction: matte.occluded_fraction(recipe.composite.mask_threshold),
            gt,
            hazy,
            snowy,
            mask,
            depth,
            events,
            labels,
            counts,
            snow_refs,
            snow_augment,
        })
    }

    fn composite_params(&self) -> CompositeParams {
        let c = &self.recipe().composite;
        CompositeParams {
            contrast: c.contrast,
            overlap_window_us: c.overlap_window.0,
            max_occlusion_us: c.max_occlusion.0,
            alpha: self.seq.draw.alpha,
            blend: if self.recipe().params.blend == "additive" {
                composite::Blend::Additive
            } else {
                composite::Blend::Over
            },
            polarity: if c.polarity == "physical" {
                composite::Polarity::Physical
            } else {
                composite::Polarity::Recorded
            },
            refractory_us: c.refractory.0,
            thinning: c
                .haze_thinning
                .then(|| ThinningKey::new(self.draw_seed, &self.seq.name, &self.sample.name)),
        }
    }

    /// Render, stage every file, commit (meta last). Returns the hashes (meta included).
    pub fn run(
        &self,
        work: &Path,
        seq_dir: &Path,
        crash_after: Option<usize>,
    ) -> Result<SampleHashes, PipelineError> {
        let r = self.render()?;
        let n = SampleNames::new(self.recipe().layout, &self.sample.name);
        let vox = n.voxel.as_ref().map(|_| evsnow_voxel(&r.events, r.size()));
        let mut st = SampleStage::new(work)?;
        self.stage(&r, &n, vox.as_deref(), &mut st)?;
        let hashes = st.hashes()?;
        let meta = self.meta(&r, hashes.clone(), true)?;
        let bytes =
            serde_json::to_vec_pretty(&meta).map_err(|e| PipelineError::Stage(e.to_string()))?;
        let meta_rel = n.meta;
        st.commit(seq_dir, &meta_rel, &bytes, crash_after)?;
        let mut all = hashes;
        all.insert(meta_rel, crate::dataset::sample::sha256_bytes(&bytes));
        Ok(all)
    }

    /// The sample in memory, exactly as [`SampleJob::run`] would write it. With
    /// `hashes`, every file is also written into a temporary folder under `work` (then
    /// removed) so that the meta's `hashes` are those of the files `run` writes. Without
    /// `metrics` the meta's PSNR and SSIM are left out (`null`; they cost ~15 % of a sample).
    pub fn compute(
        &self,
        work: &Path,
        hashes: bool,
        metrics: bool,
    ) -> Result<SampleArrays, PipelineError> {
        let r = self.render()?;
        let n = SampleNames::new(self.recipe().layout, &self.sample.name);
        let vox = n.voxel.as_ref().map(|_| evsnow_voxel(&r.events, r.size()));
        let h = if hashes {
            let mut st = SampleStage::new(work)?;
            self.stage(&r, &n, vox.as_deref(), &mut st)?;
            st.hashes()?
        } else {
            BTreeMap::new()
        };
        let meta = self.meta(&r, h, metrics)?;
        Ok(SampleArrays {
            size: r.size(),
            snowy: images::interleave_u8(&r.snowy),
            gt: images::interleave_u8(&r.gt),
            haze: images::interleave_u8(&r.hazy),
            mask: r.mask,
            depth: r.depth,
            events: r.events,
            labels: r.labels,
            voxel: vox,
            meta,
        })
    }

    /// Write every file of the sample but the meta into the stage.
    fn stage(
        &self,
        r: &Rendered,
        n: &SampleNames,
        vox: Option<&[f32]>,
        st: &mut SampleStage,
    ) -> Result<(), PipelineError> {
        images::write_rgb8(&st.path(&n.snowy)?, &r.snowy)?;
        images::write_rgb8(&st.path(&n.gt)?, &r.gt)?;
        images::write_grey8_raw(&st.path(&n.mask)?, r.gt.width, r.gt.height, &r.mask)?;
        images::write_rgb8(&st.path(&n.haze)?, &r.hazy)?;
        images::write_exr_z(&st.path(&n.depth)?, r.gt.width, r.gt.height, &r.depth)?;
        let comp = self.recipe().compression;
        let comp = comp.unwrap_or(crate::io::evsnow_h5::EVSNOW_COMPRESSION);
        crate::io::evsnow_h5::write_evsnow_h5_with(
            &st.path(&n.events)?,
            &r.events,
            Some(&r.labels),
            comp,
        )?;
        if let (Some(v), Some(vox)) = (&n.voxel, vox) {
            let size = r.size();
            let vp = st.path(v)?;
            let shape = [
                size.height as usize,
                size.width as usize,
                crate::dataset::voxel::BINS,
            ];
            std::fs::write(&vp, npy::npy_f32_bytes(&shape, vox))
                .map_err(|e| PipelineError::Dataset(crate::dataset::DatasetError::io(&vp, e)))?;
        }
        Ok(())
    }

    /// The sample's meta; without `metrics`, PSNR and SSIM are not computed (`null`).
    fn meta(
        &self,
        r: &Rendered,
        hashes: BTreeMap<String, String>,
        metrics: bool,
    ) -> Result<SampleMeta, PipelineError> {
        let recipe = self.recipe();
        let d = &self.seq.draw;
        let s = self.sample;
        let c = &recipe.composite;
        let (a, b) = self.range();
        let bgdir = self.sources.background_dir(&self.seq.background);
        let metrics = if metrics {
            let snowy = to_rgb_image(&r.snowy);
            let gt = to_rgb_image(&r.gt);
            let conv = crate::eval::Conventions::Evsnow;
            let psnr = crate::eval::psnr::psnr(&snowy, &gt, conv)
                .map_err(|e| PipelineError::Stage(e.to_string()))?;
            let ssim = crate::eval::ssim::ssim(&snowy, &gt, conv)
                .map_err(|e| PipelineError::Stage(e.to_string()))?;
            Metrics {
                psnr,
                ssim: Some(ssim),
            }
        } else {
            Metrics {
                psnr: None,
                ssim: None,
            }
        };
        let j0 = d.jitter.first().copied().unwrap_or([0.0, 1.0, 0.0, 0.0]);
        Ok(SampleMeta {
            snowkey_version: crate::VERSION.to_string(),
            recipe_hash: recipe.hash.clone(),
            split: self.seq.split.clone(),
            sequence: self.seq.name.clone(),
            name: s.name.clone(),
            seed_path: SeedPath {
                recipe_seed: recipe.seed,
                sequence: self.seq.name.clone(),
                sample: s.name.clone(),
            },
            sources: Sources {
                background: BackgroundRef {
                    path: self
                        .sources
                        .display_path(&bgdir.join("events/left/events.h5")),
                    t0: a.0,
                    t1: b.0,
                },
                snow: r.snow_refs.clone(),
            },
            window: Span {
                t0: s.window.0 .0,
                t1: s.window.1 .0,
            },
            exposure: Span {
                t0: s.exposure.0 .0,
                t1: s.exposure.1 .0,
            },
            frame: FrameRef {
                index: s.frame_index,
                t: s.frame_t.0,
                path: self.sources.display_path(
                    &bgdir.join(format!("images/left/rectified/{:06}.png", s.frame_index)),
                ),
            },
            haze: HazeMeta {
                a: d.haze_a,
                beta: d.haze_beta,
                z_far_m: recipe.params.z_far_m,
                depth_source: recipe.depth.name().to_string(),
            },
            snow: SnowMeta {
                speed: d.speed,
                density: d.density,
                flip: d.flip,
                alpha: d.alpha,
                blend: recipe.params.blend.clone(),
                a_amb: d.a_amb,
                a_loc: d.a_loc,
                light_sigma_px: recipe.params.light_sigma_px,
                rotation_deg: j0[0],
                scale: j0[1],
                translate_px: [j0[2], j0[3]],
                clip: self.seq.snow.name.clone(),
                snowfall_mm_h: self
                    .sources
                    .clip_physics(&self.seq.snow)
                    .map(|p| p.rate_mm_h),
                augment: Some(r.snow_augment.clone()),
            },
            lighting: d.lighting.clone(),
            lighting_basis: Some(lighting_basis(&self.seq.lighting)),
            composite: CompositeMeta {
                contrast: c.contrast,
                overlap_window_us: c.overlap_window.0,
                max_occlusion_us: c.max_occlusion.0,
                polarity: c.polarity.clone(),
                haze_thinning: c.haze_thinning,
                refractory_us: c.refractory.0,
                mask_threshold: c.mask_threshold,
            },
            counts: r.counts,
            occluded_fraction: r.occluded_fraction,
            metrics,
            hashes,
        })
    }
}

fn lighting_basis(bl: &super::lighting::BackgroundLighting) -> LightingBasis {
    LightingBasis {
        background: bl.background.clone(),
        source: bl.source.name().to_string(),
        auto: bl.auto.as_ref().map(|a| AutoLightingMeta {
            lighting: a.lighting.to_string(),
            value: a.value,
            threshold: a.threshold,
        }),
    }
}

fn keep_probability(j: &Rgb, d: &[f32], a: f64, beta: f64) -> Vec<f64> {
    let l = j.luminance();
    l.data
        .iter()
        .zip(d)
        .map(|(&jv, &dv)| {
            composite::rules::thinning_keep_probability(
                jv,
                crate::render::transmission(dv as f64, beta),
                a,
            )
        })
        .collect()
}

pub fn to_rgb_image(img: &Rgb) -> image::RgbImage {
    let (w, h) = img.dims();
    let mut out = image::RgbImage::new(w as u32, h as u32);
    for (i, px) in out.pixels_mut().enumerate() {
        *px = image::Rgb([0, 1, 2].map(|c| images::to_u8(img.planes[c][i])));
    }
    out
}

/// The disparity map of a frame: the one with the nearest timestamp (DSEC: 10 Hz, every
/// other frame), preferring the camRect0 maps of `disparity/event`.
fn disparity_for(bg: &BackgroundData, t: Micros) -> Result<std::path::PathBuf, PipelineError> {
    let seq = &bg.seq;
    let list = if seq.disparity_event.is_empty() {
        &seq.disparity_image
    } else {
        &seq.disparity_event
    };
    let best = seq
        .disparity_timestamps
        .iter()
        .enumerate()
        .min_by_key(|(_, ts)| (ts.0 - t.0).abs())
        .map(|(i, _)| i);
    best.and_then(|i| list.get(i)).cloned().ok_or_else(|| PipelineError::Missing {
        stage: "depth",
        what: format!("{}: no disparity maps (disparity/ exists for DSEC train sequences only; use depth source \"onnx\")", seq.root.display()),
    })
}
