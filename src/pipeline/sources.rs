//! Inputs of the execution: background folders (DSEC or generated synthetic scenes), their
//! rectify maps and calibration (cached per background), and snow clips (recordings or
//! simulated snowfall, cached per clip; simulated clips are written to a scratch folder
//! that is removed with the [`Sources`]). Caches are filled once, whoever asks first;
//! their content does not depend on the order of requests.

use super::plan::BackgroundTiming;
use super::PipelineError;
use crate::calib::CamToCam;
use crate::io::dsec::{DsecSequence, RectifyMap};
use crate::recipe::{seed, Background, BackgroundKind, ClipKind, Recipe, SnowClip, SnowSource};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

pub use super::clip::ClipEvents;

/// What a sample needs of its background, loaded once per background.
pub struct BackgroundData {
    pub seq: DsecSequence,
    pub rectify: RectifyMap,
    pub calib: CamToCam,
}

type Slot<T> = Arc<OnceLock<Result<Arc<T>, String>>>;

/// Shared, lazily filled caches of one run.
pub struct Sources<'a> {
    pub recipe: &'a Recipe,
    pub out: PathBuf,
    clips: Mutex<HashMap<String, Slot<ClipEvents>>>,
    backgrounds: Mutex<HashMap<String, Slot<BackgroundData>>>,
    /// One ONNX session per worker thread (a session runs one inference at a time).
    onnx: Vec<OnceLock<Result<Arc<OnnxSource>, String>>>,
    /// Where the scratch folder of simulated clips is created (`<out>/.snowkey/tmp`).
    scratch_root: PathBuf,
    /// The scratch folder, created with the first simulated clip, removed on drop.
    scratch: OnceLock<Result<tempfile::TempDir, String>>,
    /// A persistent folder for simulated clips (the on-demand dataset): kept across runs
    /// and processes instead of the scratch folder.
    clip_cache: Option<PathBuf>,
}

/// The recipe's ONNX depth network behind the on-disk cache (`<out>/.snowkey/depth-cache`).
pub type OnnxSource = crate::depth::CachedDepth<crate::depth::OnnxDepth>;

fn slot<T>(m: &Mutex<HashMap<String, Slot<T>>>, key: &str) -> Slot<T> {
    let mut g = m.lock().unwrap_or_else(|e| e.into_inner());
    g.entry(key.to_string()).or_default().clone()
}

impl<'a> Sources<'a> {
    pub fn new(recipe: &'a Recipe, out: &Path) -> Self {
        Self {
            recipe,
            out: out.to_path_buf(),
            clips: Mutex::default(),
            backgrounds: Mutex::default(),
            onnx: vec![OnceLock::new()],
            scratch_root: out.join(".snowkey/tmp"),
            scratch: OnceLock::new(),
            clip_cache: None,
        }
    }

    /// Keep simulated clips in `dir` (named by the clip, the recipe hash and the snowkey
    /// version), reused by later runs and other processes, instead of the scratch folder.
    /// A clip file is written atomically (temporary file, then rename), so concurrent
    /// writers of the same clip leave one complete file with the same content.
    pub fn with_clip_cache(mut self, dir: &Path) -> Self {
        self.clip_cache = Some(dir.to_path_buf());
        self
    }

    /// Create the scratch folder of simulated clips under `dir` (the run's work folder,
    /// which the next run clears should this one be killed).
    pub fn with_scratch_root(mut self, dir: &Path) -> Self {
        self.scratch_root = dir.to_path_buf();
        self
    }

    /// Forget the snow clips and remove the scratch folder (once every sample has run).
    pub fn release_clips(&mut self) {
        self.clips
            .get_mut()
            .unwrap_or_else(|e| e.into_inner())
            .clear();
        if let Some(Ok(dir)) = self.scratch.take() {
            let _ = dir.close();
        }
    }

    fn scratch_dir(&self) -> Result<&Path, PipelineError> {
        let r = self.scratch.get_or_init(|| {
            std::fs::create_dir_all(&self.scratch_root)
                .and_then(|_| {
                    tempfile::Builder::new()
                        .prefix("clips.")
                        .tempdir_in(&self.scratch_root)
                })
                .map_err(|e| format!("{}: {e}", self.scratch_root.display()))
        });
        match r {
            Ok(d) => Ok(d.path()),
            Err(e) => Err(PipelineError::Stage(format!(
                "scratch folder of snow clips: {e}"
            ))),
        }
    }

    /// Use `jobs` worker threads: the ONNX depth network then gets one session per worker
    /// (sessions are loaded lazily; memory grows by one model per worker that runs one).
    pub fn with_workers(mut self, jobs: usize) -> Self {
        self.onnx = (0..jobs.max(1)).map(|_| OnceLock::new()).collect();
        self
    }

    /// Folder of a background in DSEC layout (synthetic scenes: in the scene cache, named
    /// by the scene and a hash of its configuration).
    pub fn background_dir(&self, bg: &Background) -> PathBuf {
        match &bg.kind {
            BackgroundKind::Dsec { dir } => dir.clone(),
            BackgroundKind::Synthetic { .. } => match self.scene_config(bg) {
                Some(c) => {
                    let json = serde_json::to_vec(&c).unwrap_or_default();
                    let h = crate::dataset::sample::sha256_bytes(&json);
                    self.scene_cache().join(format!("{}-{}", bg.name, &h[..12]))
                }
                None => self.scene_cache().join(&bg.name),
            },
        }
    }

    pub fn scene_cache(&self) -> PathBuf {
        match &self.recipe.background {
            crate::recipe::BackgroundSource::Synthetic(s) => s
                .cache
                .clone()
                .unwrap_or_else(|| self.out.join(".snowkey/scenes")),
            _ => self.out.join(".snowkey/scenes"),
        }
    }

    /// Whether a synthetic scene is a night scene: fixed by the recipe, or drawn once per
    /// scene from `[lighting].mode` (`lighting = "lighting"`).
    pub fn scene_night(&self, bg: &Background) -> Option<bool> {
        let crate::recipe::BackgroundSource::Synthetic(cfg) = &self.recipe.background else {
            return None;
        };
        if !matches!(bg.kind, BackgroundKind::Synthetic { .. }) {
            return None;
        }
        Some(match cfg.lighting.as_str() {
            "day" => false,
            "night" => true,
            _ => {
                let mut rng = seed::rng(
                    self.recipe.seed,
                    &bg.name,
                    seed::SEQUENCE_LEVEL,
                    "scene-lighting",
                );
                self.recipe.params.lighting.sample(&mut rng) == "night"
            }
        })
    }

    /// The scene generator's settings for a synthetic background.
    pub fn scene_config(&self, bg: &Background) -> Option<crate::simulate::scene::SceneConfig> {
        let crate::recipe::BackgroundSource::Synthetic(cfg) = &self.recipe.background else {
            return None;
        };
        Some(crate::simulate::scene::SceneConfig {
            frames: cfg.frames,
            fps: cfg.fps,
            night: self.scene_night(bg)?,
            seed: seed::derive(self.recipe.seed, &bg.name, seed::SEQUENCE_LEVEL, "scene"),
            speed_mps: cfg.speed_mps,
            exposure_us: cfg.exposure_us,
            ..Default::default()
        })
    }

    /// Make sure a synthetic scene exists, generating it if needed; no-op for DSEC.
    pub fn prepare(&self, bg: &Background) -> Result<(), PipelineError> {
        let Some(cfg) = self.scene_config(bg) else {
            return Ok(());
        };
        let dir = self.background_dir(bg);
        if dir.join("events/left/events.h5").is_file() {
            return Ok(());
        }
        std::fs::create_dir_all(self.scene_cache())
            .map_err(|e| PipelineError::io(&self.scene_cache(), e))?;
        crate::simulate::scene::generate_sequence(&cfg, &dir, false, &mut |_| {})
            .map_err(|e| PipelineError::Stage(format!("synthetic scene `{}`: {e}", bg.name)))?;
        Ok(())
    }

    /// Frame timing of a background: from the files (DSEC) or the scene's clock.
    pub fn timing(&self, bg: &Background) -> Result<BackgroundTiming, PipelineError> {
        if let Some(cfg) = self.scene_config(bg) {
            cfg.validate()
                .map_err(|e| PipelineError::Plan(format!("[background.synthetic]: {e}")))?;
            let tl = cfg.timeline();
            return Ok(BackgroundTiming {
                frame_t: tl.mid,
                exposures: tl.exposures,
            });
        }
        let seq = DsecSequence::open(self.background_dir(bg))?;
        Ok(BackgroundTiming {
            frame_t: seq.frame_timestamps.clone(),
            exposures: seq.exposures.iter().map(|e| (e.start, e.end)).collect(),
        })
    }

    pub fn background(&self, bg: &Background) -> Result<Arc<BackgroundData>, PipelineError> {
        let s = slot(&self.backgrounds, &bg.name);
        let r = s.get_or_init(|| {
            self.load_background(bg)
                .map(Arc::new)
                .map_err(|e| e.to_string())
        });
        r.clone().map_err(PipelineError::Stage)
    }

    fn load_background(&self, bg: &Background) -> Result<BackgroundData, PipelineError> {
        let seq = DsecSequence::open(self.background_dir(bg))?;
        let rectify = seq.read_rectify_map()?;
        let cal = seq
            .calibration_path
            .clone()
            .ok_or_else(|| PipelineError::Missing {
                stage: "background",
                what: format!("{}: calibration/cam_to_cam.yaml", seq.root.display()),
            })?;
        let calib = CamToCam::from_file(&cal)?;
        Ok(BackgroundData {
            seq,
            rectify,
            calib,
        })
    }

    /// The ONNX depth source of the calling worker thread, loaded once per worker. Every
    /// session computes the same maps (CPU inference is deterministic), so which worker
    /// runs a sample does not change its output.
    pub fn onnx(&self) -> Result<Arc<OnnxSource>, PipelineError> {
        let k = rayon::current_thread_index().unwrap_or(0) % self.onnx.len();
        let r =
            self.onnx[k].get_or_init(|| self.load_onnx().map(Arc::new).map_err(|e| e.to_string()));
        r.clone().map_err(PipelineError::Stage)
    }

    fn load_onnx(&self) -> Result<OnnxSource, PipelineError> {
        let crate::recipe::DepthCfg::Onnx {
            model,
            preset,
            threads,
        } = &self.recipe.depth
        else {
            return Err(PipelineError::Plan(
                "the recipe's depth source is not onnx".into(),
            ));
        };
        let name: crate::depth::PresetName = preset.parse().map_err(PipelineError::Plan)?;
        let preset = crate::depth::Preset::named(name)?;
        let opts = crate::depth::OnnxOptions {
            threads: *threads as usize,
            z_far_m: self.recipe.params.z_far_m,
            ..Default::default()
        };
        let net = crate::depth::OnnxDepth::load(model, preset, opts)?;
        Ok(crate::depth::CachedDepth::new(
            net,
            &self.out.join(".snowkey/depth-cache"),
        )?)
    }

    pub fn clip(&self, clip: &SnowClip) -> Result<Arc<ClipEvents>, PipelineError> {
        let s = slot(&self.clips, &clip.name);
        let r = s.get_or_init(|| {
            self.load_clip(clip)
                .map(Arc::new)
                .map_err(|e| e.to_string())
        });
        r.clone().map_err(PipelineError::Stage)
    }

    /// The snowfall of a simulated clip by physics: the set-up with the rate and wind
    /// drawn once per clip from the clip's own stream; none for other clips.
    pub fn clip_physics(&self, clip: &SnowClip) -> Option<crate::simulate::snow::Physics> {
        let (ClipKind::Simulated { .. }, SnowSource::Simulated(cfg)) =
            (&clip.kind, &self.recipe.snow)
        else {
            return None;
        };
        let ph = cfg.physics.as_ref()?;
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(seed::derive(
            self.recipe.seed,
            &clip.name,
            seed::SEQUENCE_LEVEL,
            "snowfall_rate",
        ));
        let rate_mm_h = ph.rate_mm_h.sample(&mut rng);
        let wind_m_s = ph.wind_m_s.sample(&mut rng);
        Some(crate::simulate::snow::Physics {
            rate_mm_h,
            wind_m_s,
            gust_m_s: 0.5 * wind_m_s.abs(),
            ..ph.base
        })
    }

    fn load_clip(&self, clip: &SnowClip) -> Result<ClipEvents, PipelineError> {
        match (&clip.kind, &self.recipe.snow) {
            (ClipKind::Simulated { .. }, SnowSource::Simulated(cfg)) => {
                let mut p = crate::simulate::SnowParams {
                    size: cfg.size,
                    duration: cfg.duration,
                    seed: seed::derive(
                        self.recipe.seed,
                        &clip.name,
                        seed::SEQUENCE_LEVEL,
                        "snowfall",
                    ),
                    density: cfg.flakes,
                    speed: cfg.fall_speed_px_s,
                    black_level: cfg.black_level,
                    physics: self.clip_physics(clip),
                    ..Default::default()
                };
                p.camera.contrast_on = cfg.contrast as f32;
                p.camera.contrast_off = cfg.contrast as f32;
                let label = format!("sim:{}", clip.name);
                if let Some(dir) = &self.clip_cache {
                    let key = format!("{}\n{}\n{}", crate::VERSION, self.recipe.hash, clip.name);
                    let h = crate::dataset::sample::sha256_bytes(key.as_bytes());
                    let file = dir.join(format!("{}-{}.h5", clip.name, &h[..16]));
                    if file.is_file() {
                        return Ok(ClipEvents::simulated_file(&p, &file, label));
                    }
                    std::fs::create_dir_all(dir).map_err(|e| PipelineError::io(dir, e))?;
                    return ClipEvents::simulated(&p, &file, label);
                }
                let h = crate::dataset::sample::sha256_bytes(clip.name.as_bytes());
                let file = self.scratch_dir()?.join(format!("{}.h5", &h[..16]));
                ClipEvents::simulated(&p, &file, label)
            }
            (
                ClipKind::Recording {
                    path,
                    start,
                    end,
                    size,
                },
                _,
            ) => ClipEvents::recording(path, *size, *start, *end),
            (ClipKind::Simulated { .. }, _) => Err(PipelineError::Plan(format!(
                "clip `{}` is simulated but the recipe's snow source is recordings",
                clip.name
            ))),
        }
    }
}

impl Sources<'_> {
    /// A path as written into meta and manifests: `$OUT/...` under the output folder,
    /// relative to the recipe's folder under it, else as it is. Never depends on where the
    /// output folder is.
    pub fn display_path(&self, p: &Path) -> String {
        if let Ok(r) = p.strip_prefix(&self.out) {
            return format!("$OUT/{}", r.display());
        }
        if let Some(d) = self.recipe.path.parent() {
            if let Ok(r) = p.strip_prefix(d) {
                return r.display().to_string();
            }
        }
        p.display().to_string()
    }
}
