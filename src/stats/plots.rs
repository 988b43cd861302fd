//! Plots drawn with plotters into an RGB buffer (pure-Rust text via the embedded DejaVu
//! font), returned as images so callers can save or embed them.

use super::StatsError;
use image::RgbImage;
use plotters::prelude::*;
use std::path::Path;

/// Plot size in pixels.
pub const PLOT_W: u32 = 800;
pub const PLOT_H: u32 = 450;

const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// Register the embedded DejaVu font as `sans-serif` (once).
pub fn ensure_font() -> Result<(), StatsError> {
    register_font().map_err(|e| perr("font", e))
}

fn register_font() -> Result<(), String> {
    static ONCE: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    ONCE.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular())
            .map_err(|_| "cannot register the DejaVu font".to_string())
    })
    .clone()
}

fn perr(name: &str, e: impl std::fmt::Display) -> StatsError {
    StatsError::Plot {
        path: Path::new(name).to_path_buf(),
        message: e.to_string(),
    }
}

fn draw(
    name: &str,
    f: impl FnOnce(DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>) -> Result<(), String>,
) -> Result<RgbImage, StatsError> {
    register_font().map_err(|e| perr(name, e))?;
    let mut buf = vec![255u8; (PLOT_W * PLOT_H * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (PLOT_W, PLOT_H)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| perr(name, e))?;
        f(root.clone()).map_err(|e| perr(name, e))?;
        root.present().map_err(|e| perr(name, e))?;
    }
    RgbImage::from_raw(PLOT_W, PLOT_H, buf).ok_or_else(|| perr(name, "buffer size"))
}

fn s<E: std::fmt::Debug>(e: E) -> String {
    format!("{e:?}")
}

/// Grouped bars: one group per category, one bar per series.
pub fn bars(
    name: &str,
    title: &str,
    y_label: &str,
    categories: &[String],
    series: &[(String, Vec<f64>)],
) -> Result<RgbImage, StatsError> {
    let ymax = series
        .iter()
        .flat_map(|(_, v)| v.iter().copied())
        .filter(|v| v.is_finite())
        .fold(0.0f64, f64::max);
    let ymax = if ymax > 0.0 { ymax * 1.1 } else { 1.0 };
    let n = categories.len().max(1);
    let k = series.len().max(1);
    draw(name, |root| {
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(0f64..n as f64, 0f64..ymax)
            .map_err(s)?;
        let cats = categories.to_vec();
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(n.min(25) * 2 + 1)
            .x_label_formatter(&move |x| {
                let f = x.fract();
                let i = x.floor() as usize;
                if (f - 0.5).abs() < 1e-6 {
                    cats.get(i).cloned().unwrap_or_default()
                } else {
                    String::new()
                }
            })
            .y_desc(y_label)
            .draw()
            .map_err(s)?;
        let width = 0.8 / k as f64;
        for (j, (label, vals)) in series.iter().enumerate() {
            let c = COLORS[j % COLORS.len()];
            chart
                .draw_series(vals.iter().enumerate().filter(|(_, v)| v.is_finite()).map(
                    |(i, &v)| {
                        let x0 = i as f64 + 0.1 + j as f64 * width;
                        Rectangle::new([(x0, 0.0), (x0 + width * 0.95, v)], c.filled())
                    },
                ))
                .map_err(s)?
                .label(label.clone())
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 10, y + 5)], c.filled()));
        }
        if series.len() > 1 || series.first().is_some_and(|(l, _)| !l.is_empty()) {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(s)?;
        }
        Ok(())
    })
}

/// Histogram from precomputed counts over `edges` (one series per split), with reference
/// bands `(label, lo, hi)` shaded behind the bars.
pub fn histogram(
    name: &str,
    title: &str,
    x_label: &str,
    edges: &[f64],
    series: &[(String, Vec<u64>)],
    bands: &[(String, f64, f64)],
) -> Result<RgbImage, StatsError> {
    let (lo, hi) = (
        edges.first().copied().unwrap_or(0.0),
        edges.last().copied().unwrap_or(1.0),
    );
    let ymax = series
        .iter()
        .flat_map(|(_, v)| v.iter().copied())
        .max()
        .unwrap_or(0)
        .max(1) as f64
        * 1.1;
    let k = series.len().max(1);
    draw(name, |root| {
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(lo..hi, 0f64..ymax)
            .map_err(s)?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc("samples")
            .draw()
            .map_err(s)?;
        const BAND: [RGBColor; 3] = [
            RGBColor(120, 200, 120),
            RGBColor(230, 180, 90),
            RGBColor(160, 160, 230),
        ];
        for (j, (label, b0, b1)) in bands.iter().enumerate() {
            let c = BAND[j % BAND.len()];
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(b0.max(lo), 0.0), (b1.min(hi), ymax)],
                    c.mix(0.25).filled(),
                )))
                .map_err(s)?
                .label(label.clone())
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 10, y + 5)], c.mix(0.4).filled())
                });
        }
        for (j, (label, counts)) in series.iter().enumerate() {
            let c = COLORS[j % COLORS.len()];
            chart
                .draw_series(
                    counts
                        .iter()
                        .enumerate()
                        .filter(|(_, &v)| v > 0)
                        .map(|(i, &v)| {
                            let w = (edges[i + 1] - edges[i]) / k as f64;
                            let x0 = edges[i] + j as f64 * w;
                            Rectangle::new([(x0, 0.0), (x0 + w, v as f64)], c.filled())
                        }),
                )
                .map_err(s)?
                .label(label.clone())
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 10, y + 5)], c.filled()));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(s)?;
        Ok(())
    })
}

/// Counts of `values` in `bins` equal bins over their range (for continuous quantities).
pub fn bin_values(values: &[f64], bins: usize, lo: f64, hi: f64) -> Vec<u64> {
    let mut out = vec![0u64; bins.max(1)];
    let span = if hi > lo { hi - lo } else { 1.0 };
    for &v in values.iter().filter(|v| v.is_finite()) {
        let b = (((v - lo) / span) * bins as f64)
            .floor()
            .clamp(0.0, bins as f64 - 1.0) as usize;
        out[b] += 1;
    }
    out
}

fn range(v: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = v
        .filter(|x| x.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = if hi > lo {
        (hi - lo) * 0.05
    } else {
        lo.abs().max(1.0) * 0.1
    };
    (lo - pad, hi + pad)
}

/// Scatter plot, one series per split.
pub fn scatter(
    name: &str,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[(String, Vec<(f64, f64)>)],
) -> Result<RgbImage, StatsError> {
    let xr = range(series.iter().flat_map(|(_, v)| v.iter().map(|p| p.0)));
    let yr = range(series.iter().flat_map(|(_, v)| v.iter().map(|p| p.1)));
    draw(name, |root| {
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
            .map_err(s)?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .draw()
            .map_err(s)?;
        for (j, (label, pts)) in series.iter().enumerate() {
            let c = COLORS[j % COLORS.len()];
            chart
                .draw_series(
                    pts.iter()
                        .filter(|p| p.0.is_finite() && p.1.is_finite())
                        .map(|&p| Circle::new(p, 4, c.filled())),
                )
                .map_err(s)?
                .label(label.clone())
                .legend(move |(x, y)| Circle::new((x + 5, y), 4, c.filled()));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(s)?;
        Ok(())
    })
}
