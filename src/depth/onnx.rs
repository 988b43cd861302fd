//! Monocular depth through ONNX Runtime (`ort`, load-dynamic).
//!
//! The frame is resized (bilinear, half-pixel centres) to the preset's input size,
//! normalised per channel as `(v - mean) / std`, fed as float32 `[1, 3, H, W]` to the
//! model's first input, and the first output (`[1, H', W']` or `[1, 1, H', W']`) is resized
//! back to the frame (bilinear).

use super::ortlib::environment;
use super::{resize_bilinear, DepthError, DepthMap, DepthSource, Preset};
use crate::io::images::Rgb;
use crate::render::DEFAULT_Z_FAR_M;
use ort::session::builder::GraphOptimizationLevel;
use ort::session::Session;
use ort::value::{TensorElementType, TensorRef, ValueType};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// How to run a model.
#[derive(Debug, Clone)]
pub struct OnnxOptions {
    /// Intra-op threads (default 1: the pipeline parallelises across samples).
    pub threads: usize,
    /// Explicit `libonnxruntime` path (else `ORT_DYLIB_PATH`, else Python's onnxruntime).
    pub ort_lib: Option<PathBuf>,
    /// `z_far` for models with metric output.
    pub z_far_m: f64,
}

impl Default for OnnxOptions {
    fn default() -> Self {
        Self {
            threads: 1,
            ort_lib: None,
            z_far_m: DEFAULT_Z_FAR_M,
        }
    }
}

/// A depth network loaded into an ONNX Runtime session.
pub struct OnnxDepth {
    path: PathBuf,
    preset: Preset,
    options: OnnxOptions,
    session: Mutex<Session>,
    input_name: String,
    /// Declared input `[N, C, H, W]` (-1 = dynamic).
    input_shape: Vec<i64>,
    model_sha256: String,
}

fn model_err(path: &Path, message: impl Into<String>) -> DepthError {
    DepthError::Model {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

fn tensor_shape(path: &Path, what: &str, t: &ValueType) -> Result<Vec<i64>, DepthError> {
    match t {
        ValueType::Tensor { ty, shape, .. } if *ty == TensorElementType::Float32 => {
            Ok(shape.to_vec())
        }
        other => Err(model_err(
            path,
            format!("{what} must be a float32 tensor, the model declares {other:?}"),
        )),
    }
}

fn fits(declared: i64, want: usize) -> bool {
    declared < 0 || declared as usize == want
}

impl OnnxDepth {
    /// Load `path` with a preset; checks the model's input/output signature against it.
    pub fn load(path: &Path, preset: Preset, options: OnnxOptions) -> Result<Self, DepthError> {
        preset.validate()?;
        let bytes = std::fs::read(path).map_err(|e| crate::io::IoError::os(path, e))?;
        let model_sha256 = hex::encode(Sha256::digest(&bytes));
        let env = environment(options.ort_lib.as_deref())?;
        let ort_err = |e: ort::Error| model_err(path, format!("not a loadable ONNX model: {e}"));
        let session = Session::builder(env)
            .map_err(ort_err)?
            .with_optimization_level(GraphOptimizationLevel::Level3)
            .map_err(|e| ort_err(e.into()))?
            .with_intra_threads(options.threads.max(1))
            .map_err(|e| ort_err(e.into()))?
            .with_inter_threads(1)
            .map_err(|e| ort_err(e.into()))?
            .commit_from_memory(&bytes)
            .map_err(ort_err)?;
        let input = session
            .inputs()
            .first()
            .ok_or_else(|| model_err(path, "model has no input"))?;
        let input_name = input.name().to_string();
        let input_shape = tensor_shape(path, "input", input.dtype())?;
        let output = session
            .outputs()
            .first()
            .ok_or_else(|| model_err(path, "model has no output"))?;
        let output_shape = tensor_shape(path, "output", output.dtype())?;
        let me = Self {
            path: path.to_path_buf(),
            preset,
            options,
            session: Mutex::new(session),
            input_name,
            input_shape,
            model_sha256,
        };
        me.check_output_rank(&output_shape)?;
        if !me.preset.keep_aspect {
            me.check_input(me.preset.input)?;
            me.check_output_dims(&output_shape, me.preset.input)?;
        }
        Ok(me)
    }

    pub fn preset(&self) -> &Preset {
        &self.preset
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// sha256 of the model file.
    pub fn model_sha256(&self) -> &str {
        &self.model_sha256
    }

    fn check_input(&self, (w, h): (usize, usize)) -> Result<(), DepthError> {
        let s = &self.input_shape;
        let ok = s.len() == 4 && fits(s[0], 1) && fits(s[1], 3) && fits(s[2], h) && fits(s[3], w);
        if !ok {
            return Err(model_err(
                &self.path,
                format!(
                    "input `{}` has shape {s:?} but preset {:?} feeds [1, 3, {h}, {w}] (pick the preset the model was exported for, or a custom preset with its input size)",
                    self.input_name, self.preset.name
                ),
            ));
        }
        Ok(())
    }

    fn check_output_rank(&self, s: &[i64]) -> Result<(), DepthError> {
        let ok = match s.len() {
            3 => fits(s[0], 1),
            4 => fits(s[0], 1) && fits(s[1], 1),
            _ => false,
        };
        if !ok {
            return Err(model_err(
                &self.path,
                format!("output has shape {s:?}; a depth model outputs [1, H, W] or [1, 1, H, W]"),
            ));
        }
        Ok(())
    }

    fn check_output_dims(&self, s: &[i64], (w, h): (usize, usize)) -> Result<(), DepthError> {
        let n = s.len();
        if n >= 2 && !(fits(s[n - 2], h) && fits(s[n - 1], w)) {
            return Err(model_err(
                &self.path,
                format!(
                    "output has shape {s:?} but preset {:?} expects a {h} x {w} depth map",
                    self.preset.name
                ),
            ));
        }
        Ok(())
    }

    /// The normalised network input for a frame: `[3 * h * w]` in CHW order.
    pub fn preprocess(&self, image: &Rgb) -> (Vec<f32>, (usize, usize)) {
        let (w, h) = self.preset.input_size(image.dims());
        let mut x = Vec::with_capacity(3 * w * h);
        for c in 0..3 {
            let plane: Vec<f32> = image.planes[c].iter().map(|&v| v as f32).collect();
            let r = resize_bilinear(&plane, image.dims(), (w, h));
            let (m, s) = (self.preset.mean[c], self.preset.std[c]);
            x.extend(r.into_iter().map(|v| (v - m) / s));
        }
        (x, (w, h))
    }

    /// Run the model on an already preprocessed input; returns the raw output map and its
    /// `(width, height)`.
    pub fn infer(
        &self,
        x: Vec<f32>,
        (w, h): (usize, usize),
    ) -> Result<(Vec<f32>, (usize, usize)), DepthError> {
        self.check_input((w, h))?;
        let inf = |m: String| DepthError::Inference {
            path: self.path.clone(),
            message: m,
        };
        let arr =
            ndarray::Array4::from_shape_vec((1, 3, h, w), x).map_err(|e| inf(e.to_string()))?;
        let tensor = TensorRef::from_array_view(&arr).map_err(|e| inf(e.to_string()))?;
        let mut session = self
            .session
            .lock()
            .map_err(|_| inf("session lock poisoned".into()))?;
        let outputs = session
            .run(ort::inputs![self.input_name.as_str() => tensor])
            .map_err(|e| inf(e.to_string()))?;
        let (shape, data) = outputs[0]
            .try_extract_tensor::<f32>()
            .map_err(|e| inf(format!("output is not float32: {e}")))?;
        let dims: Vec<i64> = shape.to_vec();
        self.check_output_rank(&dims)?;
        let n = dims.len();
        let (oh, ow) = (dims[n - 2] as usize, dims[n - 1] as usize);
        if oh == 0 || ow == 0 || data.len() != oh * ow {
            return Err(inf(format!(
                "output shape {dims:?} holds {} values",
                data.len()
            )));
        }
        Ok((data.to_vec(), (ow, oh)))
    }
}

impl DepthSource for OnnxDepth {
    fn depth(&self, image: &Rgb) -> Result<DepthMap, DepthError> {
        let (x, size) = self.preprocess(image);
        let (out, osize) = self.infer(x, size)?;
        if let Some(i) = out.iter().position(|v| !v.is_finite()) {
            return Err(DepthError::Inference {
                path: self.path.clone(),
                message: format!("output value {} at index {i} is not finite", out[i]),
            });
        }
        let data = resize_bilinear(&out, osize, image.dims());
        Ok(DepthMap {
            width: image.width,
            height: image.height,
            data,
            kind: self.preset.output.depth_kind(self.options.z_far_m),
        })
    }

    fn cache_identity(&self) -> Option<String> {
        let preset = serde_json::to_string(&self.preset).ok()?;
        Some(format!(
            "onnx:{}:{preset}:{}",
            self.model_sha256, self.options.z_far_m
        ))
    }

    fn kind(&self) -> crate::render::DepthKind {
        self.preset.output.depth_kind(self.options.z_far_m)
    }

    fn describe(&self) -> String {
        format!("onnx {} ({:?})", self.path.display(), self.preset.name)
    }
}
