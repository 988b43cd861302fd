//! Inputs of the execution: background folders (DSEC or generated synthetic scenes), their
//! rectify maps and calibration (cached per background), and snow clips (recordings or
//! simulated snowfall, cached per clip). Synthetic scenes, simulated clips and ONNX depth
//! maps are entries of the shared on-disk cache ([`super::cache`], `generate --cache`).
//! Caches are filled once, whoever asks first; their content does not depend on the order
//! of requests.

use super::plan::BackgroundTiming;
use super::PipelineError;
use crate::calib::CamToCam;
use crate::io::dsec::{DsecSequence, RectifyMap};
use crate::recipe::{seed, Background, BackgroundKind, ClipKind, Recipe, SnowClip, SnowSource};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

use super::cache::{self, Cache};

pub use super::clip::ClipEvents;

/// What a sample needs of its background, loaded once per background.
pub struct BackgroundData {
    pub seq: DsecSequence,
    /// `events/left/events.h5`, opened once: every sample of the background reads its
    /// windows through the same handle (chunk locations are looked up once).
    pub events: crate::io::dsec::DsecEventFile,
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
    /// The shared cache's folder (`--cache`; default: `[background.synthetic] cache`,
    /// else `<out>/.snowkey/cache`).
    cache_root: PathBuf,
    /// The cache, opened with the first entry written (or by [`Sources::cache`]).
    cache: OnceLock<Result<Cache, String>>,
}

/// The recipe's ONNX depth network behind the shared cache's `depth/` entries.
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
            cache_root: default_cache(recipe, out),
            cache: OnceLock::new(),
        }
    }

    /// Use the cache folder `dir` instead of the default.
    pub fn with_cache_root(mut self, dir: &Path) -> Self {
        self.cache_root = dir.to_path_buf();
        self
    }

    /// The cache's folder (whether or not it is open yet).
    pub fn cache_root(&self) -> &Path {
        &self.cache_root
    }

    /// The shared cache, opened (and swept of dead processes' temporaries) on first use.
    pub fn cache(&self) -> Result<&Cache, PipelineError> {
        let r = self
            .cache
            .get_or_init(|| Cache::open(&self.cache_root).map_err(|e| e.to_string()));
        r.as_ref().map_err(|e| PipelineError::Stage(e.clone()))
    }

    /// The cache, if it has been opened.
    pub fn opened_cache(&self) -> Option<&Cache> {
        self.cache.get().and_then(|r| r.as_ref().ok())
    }

    /// `(hits, misses)` of the depth maps of the ONNX sessions loaded so far.
    pub fn depth_stats(&self) -> (u64, u64) {
        self.onnx
            .iter()
            .filter_map(|s| s.get().and_then(|r| r.as_ref().ok()))
            .map(|s| s.stats())
            .fold((0, 0), |a, b| (a.0 + b.0, a.1 + b.1))
    }

    /// Forget the snow clips (once every sample has run).
    pub fn release_clips(&mut self) {
        self.clips
            .get_mut()
            .unwrap_or_else(|e| e.into_inner())
            .clear();
    }

    /// Use `jobs` worker threads: the ONNX depth network then gets one session per worker
    /// (sessions are loaded lazily; memory grows by one model per worker that runs one).
    pub fn with_workers(mut self, jobs: usize) -> Self {
        self.onnx = (0..jobs.max(1)).map(|_| OnceLock::new()).collect();
        self
    }

    /// Folder of a background in DSEC layout (synthetic scenes: the cache entry named by
    /// the sha256 of the scene generator's configuration).
    pub fn background_dir(&self, bg: &Background) -> PathBuf {
        match &bg.kind {
            BackgroundKind::Dsec { dir } => dir.clone(),
            BackgroundKind::Synthetic { .. } => {
                let json = self
                    .scene_config(bg)
                    .and_then(|c| serde_json::to_vec(&c).ok())
                    .unwrap_or_else(|| bg.name.as_bytes().to_vec());
                self.scene_cache().join(cache::key(&[b"scene", &json]))
            }
        }
    }

    /// The folder of the prepared synthetic scenes (in the cache).
    pub fn scene_cache(&self) -> PathBuf {
        cache::entries_dir(&self.cache_root).join("scenes")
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
        let cache = self.cache()?;
        cache.entry(&dir, &cache.scenes, |tmp| {
            crate::simulate::scene::generate_sequence(&cfg, tmp, false, &mut |_| {})
                .map(|_| ())
                .map_err(|e| PipelineError::Stage(format!("synthetic scene `{}`: {e}", bg.name)))
        })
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
            events: seq.open_events()?,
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
        let cache = self.cache()?;
        Ok(crate::depth::CachedDepth::new(net, &cache.depth_dir())?
            .with_staging(cache.tmp(), &cache.locks_dir()))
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
                let json =
                    serde_json::to_vec(&p).map_err(|e| PipelineError::Stage(e.to_string()))?;
                let cache = self.cache()?;
                let file = cache.clips_dir().join(format!(
                    "{}.h5",
                    cache::key(&[b"clip", &json, super::clip::FORMAT])
                ));
                cache.entry(&file, &cache.clips, |tmp| {
                    ClipEvents::simulated(&p, tmp, label.clone()).map(drop)
                })?;
                ClipEvents::simulated_at(&p, &file, label)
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
        if let Ok(r) = p.strip_prefix(&self.cache_root) {
            return format!("$CACHE/{}", r.display());
        }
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

/// The default cache folder: the recipe's `[background.synthetic] cache`, else
/// `<out>/.snowkey/cache`.
pub fn default_cache(recipe: &Recipe, out: &Path) -> PathBuf {
    match &recipe.background {
        crate::recipe::BackgroundSource::Synthetic(s) => s.cache.clone(),
        _ => None,
    }
    .unwrap_or_else(|| out.join(".snowkey/cache"))
}
