//! The steps on arrays: `composite`, `coverage`, `voxel_grid`, `haze`, `snowy`, `augment`.

use crate::errors::{guarded, value, Result};
use crate::events::{Columns, Interleaved};
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray2, PyReadonlyArray3};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use snowkey::augment::{LayerAugment, Similarity, SnowAugment};
use snowkey::composite::{self as comp, CompositeParams, Frame, ThinningKey};
use snowkey::events::{Micros, SensorSize};
use snowkey::io::images::{Grey, Rgb};

fn plane(a: &PyReadonlyArray2<'_, f64>) -> (usize, usize, Vec<f64>) {
    let v = a.as_array();
    let (h, w) = v.dim();
    // A C-contiguous plane is one memcpy; any other layout is gathered in row-major order.
    let data = match v.as_slice() {
        Some(s) => s.to_vec(),
        None => v.iter().copied().collect(),
    };
    (w, h, data)
}

/// The snow brightness: one value for every pixel, or an (H, W) plane.
#[derive(FromPyObject)]
pub enum Brightness<'py> {
    Uniform(f64),
    Plane(PyReadonlyArray2<'py, f64>),
}

fn sensor(w: usize, h: usize, what: &str) -> Result<SensorSize> {
    match (u16::try_from(w), u16::try_from(h)) {
        (Ok(w), Ok(h)) => Ok(SensorSize::new(w, h)),
        _ => Err(value(format!(
            "{what}: {w} x {h} is larger than a sensor can be (65535 x 65535 at most)"
        ))),
    }
}

fn rgb(a: &PyReadonlyArray3<'_, f64>, what: &str) -> Result<Rgb> {
    let v = a.as_array();
    let (h, w, c) = v.dim();
    if c != 3 {
        return Err(value(format!(
            "{what}: shape ({h}, {w}, {c}); expected (H, W, 3)"
        )));
    }
    let planes = [0, 1, 2].map(|k| {
        v.index_axis(numpy::ndarray::Axis(2), k)
            .iter()
            .copied()
            .collect()
    });
    Ok(Rgb::from_planes(w, h, planes).expect("planes of the array's size"))
}

fn rgb_out<'py>(py: Python<'py>, img: &Rgb) -> PyResult<Bound<'py, PyAny>> {
    let [r, g, b] = &img.planes;
    let v: Vec<f64> = r
        .iter()
        .zip(g)
        .zip(b)
        .flat_map(|((r, g), b)| [*r, *g, *b])
        .collect();
    Ok(PyArray1::from_vec(py, v)
        .reshape([img.height, img.width, 3])?
        .into_any())
}

/// Counts as a dict.
fn counts_dict<'py>(py: Python<'py>, c: &comp::Counts) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("background_kept", c.background_kept)?;
    d.set_item("background_dropped", c.background_dropped)?;
    d.set_item("snow_kept", c.snow_kept)?;
    d.set_item("snow_dropped", c.snow_dropped)?;
    d.set_item("snow_refractory", c.snow_refractory)?;
    d.set_item("background_thinned", c.background_thinned)?;
    Ok(d)
}

/// The compositor (spec/compositing.md §4–§6) on whole streams; the same result as
/// `snowkey composite`, event for event.
#[pyfunction]
#[pyo3(signature = (background, snow, luminance, brightness, contrast, overlap_window_us,
    max_occlusion_us, alpha, blend, polarity, refractory_us, keep_probability, seed,
    sequence, sample, exposure))]
#[allow(clippy::too_many_arguments)]
pub fn composite<'py>(
    py: Python<'py>,
    background: Columns<'py>,
    snow: Columns<'py>,
    luminance: PyReadonlyArray2<'py, f64>,
    brightness: Brightness<'py>,
    contrast: f64,
    overlap_window_us: i64,
    max_occlusion_us: i64,
    alpha: f64,
    blend: &str,
    polarity: &str,
    refractory_us: i64,
    keep_probability: Option<PyReadonlyArray2<'py, f64>>,
    seed: u64,
    sequence: String,
    sample: String,
    exposure: Option<(i64, i64)>,
) -> PyResult<Bound<'py, PyAny>> {
    let (w, h, lum) = plane(&luminance);
    let size = sensor(w, h, "luminance")?;
    let bright = match &brightness {
        Brightness::Uniform(b) => vec![*b; size.pixels()],
        Brightness::Plane(a) => {
            let (bw, bh, v) = plane(a);
            if (bw, bh) != (w, h) {
                return Err(value(format!(
                    "brightness is {bw} x {bh} but the luminance is {w} x {h}"
                ))
                .into());
            }
            v
        }
    };
    let keep = match &keep_probability {
        Some(k) => {
            let (kw, kh, kv) = plane(k);
            if (kw, kh) != (w, h) {
                return Err(value(format!(
                    "keep_probability is {kw} x {kh} but the luminance is {w} x {h}"
                ))
                .into());
            }
            Some(kv)
        }
        None => None,
    };
    let params = CompositeParams {
        contrast,
        overlap_window_us,
        max_occlusion_us,
        alpha,
        blend: blend.parse().map_err(value)?,
        polarity: polarity.parse().map_err(value)?,
        refractory_us,
        thinning: keep
            .is_some()
            .then(|| ThinningKey::new(seed, sequence, sample)),
    };
    let (bgv, snv) = (background.views(), snow.views());
    if let Some((t0, t1)) = exposure {
        if t1 <= t0 {
            return Err(value(format!(
                "exposure ({t0}, {t1}): expected (t0_us, t1_us) with t1 > t0"
            ))
            .into());
        }
    }
    let (ev, counts, matte) = guarded(py, move || {
        let bg = bgv.to_events()?;
        let sn = snv.to_events()?;
        params.validate()?;
        let frame = Frame {
            size,
            luminance: lum,
            brightness: bright,
            keep_probability: keep,
        };
        // With an exposure, the matte comes from the compositor's own presence pass.
        let (out, matte) = match exposure {
            Some((t0, t1)) => {
                let (t0, t1) = (Micros(t0), Micros(t1));
                let (out, covered) =
                    comp::composite_with_coverage(&bg, &sn, &frame, &params, (t0, t1))?;
                let m = snowkey::render::Matte::from_covered(size, covered, t0, t1)?;
                (out, Some(m.to_u16()))
            }
            None => (comp::composite(&bg, &sn, &frame, &params)?, None),
        };
        Ok((
            Interleaved::new(&out.events, Some(&out.labels)),
            out.counts,
            matte,
        ))
    })?;
    let ev = ev.into_py(py);
    let c = counts_dict(py, &counts)?;
    let t = match matte {
        Some(m) => {
            let m = PyArray1::from_vec(py, m).reshape([h, w])?;
            (ev, c, m).into_pyobject(py)?.into_any()
        }
        None => (ev, c).into_pyobject(py)?.into_any(),
    };
    Ok(t)
}

/// The coverage matte of exposure `[t0, t1]`: float64 coverage in [0, 1], or the 16-bit
/// matte `snowkey composite --matte` writes.
#[pyfunction]
#[pyo3(signature = (snow, width, height, t0_us, t1_us, overlap_window_us, max_occlusion_us, as_u16))]
#[allow(clippy::too_many_arguments)]
pub fn coverage<'py>(
    py: Python<'py>,
    snow: Columns<'py>,
    width: u16,
    height: u16,
    t0_us: i64,
    t1_us: i64,
    overlap_window_us: i64,
    max_occlusion_us: i64,
    as_u16: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let size = SensorSize::new(width, height);
    let ev = snow.to_events()?;
    let p = CompositeParams {
        overlap_window_us,
        max_occlusion_us,
        ..Default::default()
    };
    let (w, h) = (width as usize, height as usize);
    let m = guarded(py, move || {
        p.validate()?;
        ev.validate(size)?;
        Ok(snowkey::render::coverage_matte(
            &ev,
            size,
            Micros(t0_us),
            Micros(t1_us),
            p.presence(),
        )?)
    })?;
    Ok(if as_u16 {
        PyArray1::from_vec(py, m.to_u16())
            .reshape([h, w])?
            .into_any()
    } else {
        PyArray1::from_vec(py, m.coverage())
            .reshape([h, w])?
            .into_any()
    })
}

/// EVSnow's voxel grid, as the dataset writes it: (H, W, 10) float32.
#[pyfunction]
pub fn voxel_grid<'py>(
    py: Python<'py>,
    events: Columns<'py>,
    height: u16,
    width: u16,
) -> PyResult<Bound<'py, PyAny>> {
    let ev = events.to_events()?;
    let size = SensorSize::new(width, height);
    let g = guarded(py, move || {
        ev.validate_sorted()?;
        Ok(snowkey::dataset::evsnow_voxel(&ev, size))
    })?;
    let b = snowkey::dataset::voxel::BINS;
    Ok(PyArray1::from_vec(py, g)
        .reshape([height as usize, width as usize, b])?
        .into_any())
}

/// Haze (Koschmieder): `I = J t + A (1 - t)`, `t = exp(-beta d)`.
#[pyfunction]
pub fn haze<'py>(
    py: Python<'py>,
    image: PyReadonlyArray3<'py, f64>,
    depth: PyReadonlyArray2<'py, f32>,
    a: f64,
    beta: f64,
) -> PyResult<Bound<'py, PyAny>> {
    let img = rgb(&image, "image")?;
    let d = depth.as_array();
    let (h, w) = d.dim();
    if (w, h) != (img.width, img.height) {
        return Err(value(format!(
            "depth is {w} x {h} but the image is {} x {}",
            img.width, img.height
        ))
        .into());
    }
    let dv: Vec<f32> = d.iter().copied().collect();
    let out = guarded(py, move || Ok(snowkey::render::haze(&img, &dv, a, beta)?))?;
    rgb_out(py, &out)
}

/// The snowy image from the hazy image, the coverage, the snow brightness, opacity, blend.
#[pyfunction]
pub fn snowy<'py>(
    py: Python<'py>,
    hazy: PyReadonlyArray3<'py, f64>,
    matte: PyReadonlyArray2<'py, f64>,
    brightness: PyReadonlyArray2<'py, f64>,
    alpha: f64,
    blend: &str,
) -> PyResult<Bound<'py, PyAny>> {
    let img = rgb(&hazy, "hazy")?;
    let (mw, mh, c) = plane(&matte);
    if (mw, mh) != (img.width, img.height) {
        return Err(value(format!(
            "matte is {mw} x {mh} but the image is {} x {}",
            img.width, img.height
        ))
        .into());
    }
    let (bw, bh, b) = plane(&brightness);
    let b = Grey {
        width: bw,
        height: bh,
        data: b,
    };
    let blend: comp::Blend = blend.parse().map_err(value)?;
    let out = guarded(py, move || {
        Ok(snowkey::render::snowy(&img, &c, &b, alpha, blend)?)
    })?;
    rgb_out(py, &out)
}

/// Snow augmentation (spec/compositing.md §3): time map, flip, placement per layer.
/// `layers`: (offset_us, rotation_deg, scale, tx, ty) per density layer.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
pub fn augment<'py>(
    py: Python<'py>,
    snow: Columns<'py>,
    src: (u16, u16),
    dst: (u16, u16),
    speed: f64,
    flip: bool,
    layers: Vec<(i64, f64, f64, f64, f64)>,
    t_seq_us: i64,
) -> PyResult<Bound<'py, PyAny>> {
    let ev = snow.to_events()?;
    let aug = SnowAugment {
        speed,
        flip,
        layers: layers
            .into_iter()
            .map(|(offset_us, rot, scale, tx, ty)| LayerAugment {
                offset_us,
                jitter: Similarity {
                    rotation_rad: rot.to_radians(),
                    scale,
                    tx,
                    ty,
                },
            })
            .collect(),
    };
    let (s, d) = (SensorSize::new(src.0, src.1), SensorSize::new(dst.0, dst.1));
    let out = guarded(py, move || {
        aug.validate()?;
        ev.validate_sorted()?;
        Ok(Interleaved::new(
            &snowkey::augment::apply(&ev, s, d, &aug, t_seq_us),
            None,
        ))
    })?;
    Ok(out.into_py(py))
}
