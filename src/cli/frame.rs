//! `snowkey frame`: the frame side (haze, brightness, matte, snowy image) for one image.

use anyhow::{bail, Context, Result};
use serde_json::json;
use snowkey::calib::{self, CamToCam};
use snowkey::composite::presence::PresenceParams;
use snowkey::depth::{
    CachedDepth, DepthMap, DepthSource, OnnxDepth, OnnxOptions, Preset, PresetName,
};
use snowkey::events::{Events, Micros, SensorSize};
use snowkey::io::images::{self, Rgb};
use snowkey::render::{
    self, Blend, DepthKind, FrameParams, Lighting, Matte, SnowLight, DEFAULT_Z_FAR_M,
};
use std::path::{Path, PathBuf};

/// What `--depth` holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum DepthKindArg {
    /// The normalised depth `d` in [0, 1], used directly.
    Depth,
    /// Relative inverse depth: `d = 1 - n`, `n` min-max normalised.
    Inverse,
    /// Metric depth in metres: `d = min(1, Z / z_far)`, inf/0 -> 1.
    Metric,
}

/// The arguments, boxed (they are many) to keep the subcommand enum small.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub opts: Box<FrameArgs>,
}

#[derive(Debug, clap::Args)]
#[command(group(clap::ArgGroup::new("depth_source").required(true).args(["depth", "model"])))]
pub struct FrameArgs {
    /// Clean image J (8/16-bit PNG), already in the target frame (or camRect1 with --calib).
    #[arg(long)]
    pub image: PathBuf,
    /// Depth map (EXR, channel Z), the size of the image.
    #[arg(long)]
    pub depth: Option<PathBuf>,
    /// What --depth holds.
    #[arg(long, value_enum, default_value = "depth", requires = "depth")]
    pub depth_kind: DepthKindArg,
    /// Far plane of metric depth, metres.
    #[arg(long, default_value_t = DEFAULT_Z_FAR_M)]
    pub z_far: f64,
    /// Monocular depth network (ONNX) run on the image.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Network preset: dpt, midas-small, depth-anything-v2, custom (needs --preset-file).
    #[arg(long, default_value = "dpt", requires = "model")]
    pub preset: PresetName,
    /// TOML file with a custom preset (input, stride, keep_aspect, mean, std, output).
    #[arg(long, requires = "model")]
    pub preset_file: Option<PathBuf>,
    /// ONNX Runtime intra-op threads.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// libonnxruntime to load (default: ORT_DYLIB_PATH, then Python's onnxruntime).
    #[arg(long)]
    pub ort_lib: Option<PathBuf>,
    /// Cache network depth maps in this folder (keyed by image, model and preset).
    #[arg(long, requires = "model")]
    pub depth_cache: Option<PathBuf>,
    /// cam_to_cam.yaml: warp a camRect1-sized image into the camRect0 event view first.
    #[arg(long)]
    pub calib: Option<PathBuf>,
    /// Atmospheric light A in [0, 1].
    #[arg(long = "A", visible_alias = "a")]
    pub a: f64,
    /// Scattering coefficient beta >= 0.
    #[arg(long)]
    pub beta: f64,
    /// Placed snow events in the target frame (any event format snowkey reads).
    #[arg(long, requires = "exposure")]
    pub snow: Option<PathBuf>,
    /// Exposure T0:T1 in absolute µs.
    #[arg(long, requires = "snow")]
    pub exposure: Option<String>,
    /// Snow opacity in [0, 1].
    #[arg(long, default_value_t = 0.9)]
    pub alpha: f64,
    /// over or additive.
    #[arg(long, default_value = "over")]
    pub blend: Blend,
    /// Ambient weight of the snow brightness (default from --lighting).
    #[arg(long)]
    pub a_amb: Option<f64>,
    /// Local-light weight of the snow brightness (default from --lighting).
    #[arg(long)]
    pub a_loc: Option<f64>,
    /// Sigma of the local-light blur, pixels.
    #[arg(long)]
    pub light_sigma: Option<f64>,
    /// day or night (sets the a_amb / a_loc defaults).
    #[arg(long, default_value = "day")]
    pub lighting: Lighting,
    /// Presence window w, µs.
    #[arg(long, default_value_t = 500)]
    pub overlap_window_us: i64,
    /// Longest ON..OFF occlusion m, µs.
    #[arg(long, default_value_t = 10_000)]
    pub max_occlusion_us: i64,
    /// Occlusion mask threshold on the coverage.
    #[arg(long, default_value_t = 0.0)]
    pub mask_threshold: f64,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
}

fn parse_exposure(s: &str) -> Result<(Micros, Micros)> {
    let (a, b) = s
        .split_once(':')
        .with_context(|| format!("--exposure `{s}`: expected T0:T1 in µs"))?;
    let t0: i64 = a
        .trim()
        .parse()
        .with_context(|| format!("--exposure: bad T0 `{a}`"))?;
    let t1: i64 = b
        .trim()
        .parse()
        .with_context(|| format!("--exposure: bad T1 `{b}`"))?;
    if t1 <= t0 {
        bail!("--exposure {t0}:{t1}: the exposure needs T1 > T0");
    }
    Ok((Micros(t0), Micros(t1)))
}

/// The clean image in the target frame, and the calibration warp applied (if any).
fn load_image(a: &FrameArgs) -> Result<(Rgb, serde_json::Value)> {
    let img = images::read_rgb(&a.image)?;
    let Some(cpath) = &a.calib else {
        return Ok((img, serde_json::Value::Null));
    };
    let cam = CamToCam::from_file(cpath)?;
    let r1 = cam.cam_rect1.resolution;
    let r0 = cam.cam_rect0.resolution;
    let (w0, h0) = (r0.0 as usize, r0.1 as usize);
    if img.dims() == (w0, h0) {
        return Ok((img, json!({"path": cpath, "warped": false})));
    }
    let (w1, h1) = (r1.0 as usize, r1.1 as usize);
    if img.dims() != (w1, h1) {
        // The message starts with the file, as every error does (docs/cli.md).
        bail!(
            "{}: image is {} x {}; with --calib it must be camRect1 (frame, {w1} x {h1}) or \
             camRect0 (event, {w0} x {h0}) sized",
            a.image.display(),
            img.dims().0,
            img.dims().1
        );
    }
    let h = calib::event_view_homography(&cam)?;
    let (warped, outside) = calib::warp_bilinear(&img, &h, (w0, h0));
    let hm: Vec<f64> = h.transpose().iter().copied().collect();
    let info = json!({"path": cpath, "warped": true, "homography_row_major": hm,
                      "pixels_outside_frame": outside});
    Ok((warped, info))
}

fn preset(a: &FrameArgs) -> Result<Preset> {
    match (&a.preset_file, a.preset) {
        (Some(p), _) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("{}", p.display()))?;
            let mut preset: Preset =
                toml::from_str(&text).with_context(|| format!("{}: bad preset", p.display()))?;
            preset.name = PresetName::Custom;
            preset
                .validate()
                .with_context(|| format!("{}", p.display()))?;
            Ok(preset)
        }
        (None, PresetName::Custom) => bail!("--preset custom needs --preset-file FILE.toml"),
        (None, name) => Ok(Preset::named(name)?),
    }
}

/// The raw depth map for the image and a description of its source.
fn load_depth(a: &FrameArgs, img: &Rgb) -> Result<(DepthMap, serde_json::Value)> {
    if let Some(p) = &a.depth {
        let m = images::read_exr_z(p)?;
        if (m.width, m.height) != img.dims() {
            bail!(
                "{}: depth map is {} x {} but the image is {} x {} (the depth map must be the \
                 size of the image)",
                p.display(),
                m.width,
                m.height,
                img.dims().0,
                img.dims().1
            );
        }
        let kind = match a.depth_kind {
            DepthKindArg::Depth => DepthKind::Depth,
            DepthKindArg::Inverse => DepthKind::Inverse,
            DepthKindArg::Metric => DepthKind::Metric { z_far_m: a.z_far },
        };
        let map = DepthMap {
            width: m.width,
            height: m.height,
            data: m.data,
            kind,
        };
        return Ok((map, json!({"file": p, "kind": kind})));
    }
    let model = a.model.as_ref().context("--depth or --model is required")?;
    let preset = preset(a)?;
    let opts = OnnxOptions {
        threads: a.threads,
        ort_lib: a.ort_lib.clone(),
        z_far_m: a.z_far,
    };
    let net = OnnxDepth::load(model, preset.clone(), opts)?;
    let sha = net.model_sha256().to_string();
    let map = match &a.depth_cache {
        Some(dir) => CachedDepth::new(net, dir)?.depth(img)?,
        None => net.depth(img)?,
    };
    let info = json!({"model": model, "model_sha256": sha, "preset": preset,
                      "kind": map.kind, "threads": a.threads, "cache": a.depth_cache});
    Ok((map, info))
}

/// Snow events from any event file the toolkit reads (format detected from content).
fn read_snow(path: &Path) -> Result<Events> {
    let (events, _) = snowkey::io::read_all(path, &snowkey::io::OpenOptions::default())?;
    Ok(events)
}

fn load_matte(a: &FrameArgs, size: (usize, usize)) -> Result<Option<(Matte, serde_json::Value)>> {
    let (Some(path), Some(exp)) = (&a.snow, &a.exposure) else {
        return Ok(None);
    };
    let (t0, t1) = parse_exposure(exp)?;
    let events = read_snow(path)?;
    let sensor = SensorSize::new(size.0 as u16, size.1 as u16);
    events.validate(sensor).with_context(|| {
        format!(
            "{}: snow events must be sorted and inside the {sensor} image",
            path.display()
        )
    })?;
    let params = PresenceParams {
        overlap_window: Micros(a.overlap_window_us),
        max_occlusion: Micros(a.max_occlusion_us),
    };
    if a.overlap_window_us < 0 || a.max_occlusion_us < 0 {
        bail!("--overlap-window-us and --max-occlusion-us must be >= 0");
    }
    let matte = render::coverage_matte(&events, sensor, t0, t1, params)?;
    let info = json!({"path": path, "events": events.len(),
        "exposure": {"t0": t0.0, "t1": t1.0},
        "overlap_window_us": a.overlap_window_us, "max_occlusion_us": a.max_occlusion_us,
        "mask_threshold": a.mask_threshold,
        "occluded_fraction": matte.occluded_fraction(a.mask_threshold)});
    Ok(Some((matte, info)))
}

fn light(a: &FrameArgs) -> SnowLight {
    let base = SnowLight::for_lighting(a.lighting);
    SnowLight {
        a_amb: a.a_amb.unwrap_or(base.a_amb),
        a_loc: a.a_loc.unwrap_or(base.a_loc),
        light_sigma_px: a.light_sigma.unwrap_or(base.light_sigma_px),
    }
}

pub fn run(args: Args) -> Result<()> {
    let a = *args.opts;
    if a.threads == 0 {
        bail!("--threads must be at least 1");
    }
    let (img, calib_info) = load_image(&a)?;
    let (raw, depth_info) = load_depth(&a, &img)?;
    let d = raw.normalised().map_err(|e| {
        let src = a
            .depth
            .as_ref()
            .or(a.model.as_ref())
            .cloned()
            .unwrap_or_default();
        anyhow::anyhow!("{}: {e}", src.display())
    })?;
    let params = FrameParams {
        a: a.a,
        beta: a.beta,
        light: light(&a),
        alpha: a.alpha,
        blend: a.blend,
    };
    let matte = load_matte(&a, img.dims())?;
    let out = render::render_frame(&img, &d, &params, matte.as_ref().map(|m| &m.0))?;
    // Everything is computed: now write, each file atomically.
    std::fs::create_dir_all(&a.out).with_context(|| format!("{}", a.out.display()))?;
    let o = |n: &str| a.out.join(n);
    let (w, h) = img.dims();
    images::write_rgb8(&o("haze.png"), &out.haze)?;
    images::write_exr_z(&o("depth.exr"), w, h, &d)?;
    images::write_grey16(&o("luminance.png"), &out.luminance)?;
    images::write_grey16(&o("brightness.png"), &out.brightness)?;
    let mut files = vec!["haze.png", "depth.exr", "luminance.png", "brightness.png"];
    let mut snow_info = serde_json::Value::Null;
    if let (Some((m, info)), Some(snowy)) = (&matte, &out.snowy) {
        images::write_grey16_raw(&o("matte.png"), w, h, &m.to_u16())?;
        images::write_grey8_raw(&o("mask.png"), w, h, &m.mask(a.mask_threshold))?;
        images::write_rgb8(&o("snowy.png"), snowy)?;
        files.extend(["matte.png", "mask.png", "snowy.png"]);
        snow_info = info.clone();
    }
    files.push("frame.json");
    let meta = json!({
        "snowkey_version": snowkey::VERSION,
        "image": {"path": a.image, "width": w, "height": h},
        "calibration": calib_info,
        "depth": depth_info,
        "haze": {"A": a.a, "beta": a.beta, "z_far_m": a.z_far},
        "snow": {"alpha": a.alpha, "blend": a.blend, "a_amb": params.light.a_amb,
                 "a_loc": params.light.a_loc, "light_sigma_px": params.light.light_sigma_px},
        "lighting": a.lighting,
        "matte": snow_info,
        "outputs": files,
    });
    let text = serde_json::to_string_pretty(&meta)?;
    images::write_atomic(&o("frame.json"), |f| {
        use std::io::Write;
        f.write_all(text.as_bytes()).map_err(|e| e.to_string())
    })?;
    eprintln!("frame: wrote {} files to {}", files.len(), a.out.display());
    Ok(())
}
