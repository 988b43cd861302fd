//! Renderings: event frames over an image, x-y-t views of a time window, sample sheets and
//! the contact sheet of a report.

use super::compute::sample_events;
use super::layout::SampleFiles;
use super::meta::SampleMeta;
use super::{read_image, read_rgb, StatsError};
use crate::events::{Events, Micros, SensorSize};
use image::{Rgb, RgbImage};
use plotters::prelude::*;

/// Colour of ON (brighter) events.
pub const ON: [u8; 3] = [220, 40, 40];
/// Colour of OFF (darker) events.
pub const OFF: [u8; 3] = [40, 90, 230];
/// Largest rendering accepted (pixels per side), checked before allocating.
pub const MAX_SIDE: u32 = 16_384;

fn check_size(w: u32, h: u32) -> Result<(), StatsError> {
    if w == 0 || h == 0 || w > MAX_SIDE || h > MAX_SIDE {
        return Err(StatsError::Input {
            what: "rendering size".into(),
            message: format!("{w} x {h} is outside 1..={MAX_SIDE} per side"),
        });
    }
    Ok(())
}

/// Net polarity per pixel (ON +1, OFF -1) of events inside `size`.
fn net_polarity(ev: &Events, size: SensorSize) -> Vec<i32> {
    let mut acc = vec![0i32; size.pixels()];
    for i in 0..ev.len() {
        if ev.x[i] < size.width && ev.y[i] < size.height {
            acc[size.index(ev.x[i], ev.y[i])] += if ev.p[i] == 1 { 1 } else { -1 };
        }
    }
    acc
}

/// An event frame: pixels with more ON than OFF events in [`ON`], the reverse in [`OFF`],
/// over `base` (dimmed to half) or over black.
pub fn event_frame(
    ev: &Events,
    size: SensorSize,
    base: Option<&RgbImage>,
) -> Result<RgbImage, StatsError> {
    check_size(size.width as u32, size.height as u32)?;
    let mut img = match base {
        Some(b) if b.dimensions() == (size.width as u32, size.height as u32) => {
            let mut d = b.clone();
            d.pixels_mut()
                .for_each(|p| p.0.iter_mut().for_each(|v| *v /= 2));
            d
        }
        Some(b) => {
            return Err(StatsError::Input {
                what: "background image".into(),
                message: format!("is {} x {}, the events are {size}", b.width(), b.height()),
            })
        }
        None => RgbImage::new(size.width as u32, size.height as u32),
    };
    let acc = net_polarity(ev, size);
    for (i, &a) in acc.iter().enumerate() {
        if a != 0 {
            let (x, y) = (
                (i % size.width as usize) as u32,
                (i / size.width as usize) as u32,
            );
            img.put_pixel(x, y, Rgb(if a > 0 { ON } else { OFF }));
        }
    }
    Ok(img)
}

/// Kinds of x-y-t view.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum XytView {
    /// Oblique projection: time runs up and to the right; late events are brighter.
    Oblique,
    /// An x-t slice (time downwards) beside a y-t slice (time rightwards).
    Slices,
}

fn tnorm(t: i64, t0: Micros, t1: Micros) -> f64 {
    let span = (t1.0 - t0.0).max(1) as f64;
    ((t - t0.0) as f64 / span).clamp(0.0, 1.0)
}

fn shade(p: u8, f: f64) -> Rgb<u8> {
    let c = if p == 1 { ON } else { OFF };
    let k = 0.35 + 0.65 * f;
    Rgb([
        (c[0] as f64 * k) as u8,
        (c[1] as f64 * k) as u8,
        (c[2] as f64 * k) as u8,
    ])
}

/// An x-y-t view of the events of `[t0, t1)`: the space-time streaks of falling snow.
pub fn xyt(
    ev: &Events,
    size: SensorSize,
    t0: Micros,
    t1: Micros,
    view: XytView,
) -> Result<RgbImage, StatsError> {
    let (w, h) = (size.width as u32, size.height as u32);
    let r = ev.window_range(t0, t1);
    match view {
        XytView::Oblique => {
            let (dx, dy) = (w / 2, h / 2);
            check_size(w + dx, h + dy)?;
            let mut img = RgbImage::from_pixel(w + dx, h + dy, Rgb([16, 16, 16]));
            frame_box(&mut img, 0, dy, w, h, [90, 90, 90]);
            frame_box(&mut img, dx, 0, w, h, [60, 60, 60]);
            for i in r {
                if ev.x[i] >= size.width || ev.y[i] >= size.height {
                    continue;
                }
                let f = tnorm(ev.t[i], t0, t1);
                let u = ev.x[i] as f64 + f * dx as f64;
                let v = ev.y[i] as f64 + (1.0 - f) * dy as f64;
                img.put_pixel(
                    (u as u32).min(w + dx - 1),
                    (v as u32).min(h + dy - 1),
                    shade(ev.p[i], f),
                );
            }
            Ok(img)
        }
        XytView::Slices => {
            let tb = 256u32;
            check_size(w + 8 + tb, h.max(tb))?;
            let mut img = RgbImage::from_pixel(w + 8 + tb, h.max(tb), Rgb([16, 16, 16]));
            for i in r {
                if ev.x[i] >= size.width || ev.y[i] >= size.height {
                    continue;
                }
                let f = tnorm(ev.t[i], t0, t1);
                let tr = ((f * tb as f64) as u32).min(tb - 1);
                let c = shade(ev.p[i], 1.0);
                img.put_pixel(ev.x[i] as u32, tr, c);
                img.put_pixel(w + 8 + tr, ev.y[i] as u32, c);
            }
            Ok(img)
        }
    }
}

fn frame_box(img: &mut RgbImage, x0: u32, y0: u32, w: u32, h: u32, c: [u8; 3]) {
    let (iw, ih) = img.dimensions();
    for x in x0..(x0 + w).min(iw) {
        for y in [y0, (y0 + h).saturating_sub(1)] {
            if y < ih {
                img.put_pixel(x, y, Rgb(c));
            }
        }
    }
    for y in y0..(y0 + h).min(ih) {
        for x in [x0, (x0 + w).saturating_sub(1)] {
            if x < iw {
                img.put_pixel(x, y, Rgb(c));
            }
        }
    }
}

/// Draw `text` at the top-left of `(x, y)` in white (DejaVu via plotters).
pub fn label(img: &mut RgbImage, x: i32, y: i32, text: &str, px: u32) -> Result<(), StatsError> {
    super::plots::ensure_font()?;
    let (w, h) = img.dimensions();
    let buf: &mut [u8] = img;
    let root = BitMapBackend::with_buffer(buf, (w, h)).into_drawing_area();
    let err = |e: String| StatsError::Plot {
        path: "label".into(),
        message: e,
    };
    root.draw_text(
        text,
        &("sans-serif", px as f64).into_font().color(&WHITE),
        (x, y),
    )
    .map_err(|e| err(format!("{e:?}")))?;
    root.present().map_err(|e| err(format!("{e:?}")))?;
    Ok(())
}

/// One sample side by side: snowy | events | ground truth | mask, with a caption band.
pub fn sample_sheet(s: &SampleFiles) -> Result<RgbImage, StatsError> {
    let snowy = read_rgb(&s.snowy)?;
    let gt = read_rgb(&s.gt)?;
    let (w, h) = gt.dimensions();
    if snowy.dimensions() != (w, h) {
        return Err(StatsError::format(
            &s.snowy,
            format!(
                "is {} x {}, the ground truth is {w} x {h}",
                snowy.width(),
                snowy.height()
            ),
        ));
    }
    let meta = match &s.meta {
        Some(p) => SampleMeta::read(p)?,
        None => SampleMeta::default(),
    };
    let size = SensorSize::new(w.min(u16::MAX as u32) as u16, h.min(u16::MAX as u32) as u16);
    let events = match sample_events(s, &meta)? {
        Some((le, _)) => event_frame(&le.events, size, None)?,
        None => RgbImage::from_pixel(w, h, Rgb([40, 40, 40])),
    };
    let mask = match &s.mask {
        Some(p) => read_image(p)?.into_luma8(),
        None => image::GrayImage::from_pixel(w, h, image::Luma([40])),
    };
    let band = 28;
    check_size(4 * w, h + band)?;
    let mut out = RgbImage::new(4 * w, h + band);
    let mask_rgb = RgbImage::from_fn(w, h, |x, y| {
        let v = mask.get_pixel_checked(x, y).map(|p| p.0[0]).unwrap_or(0);
        Rgb([v, v, v])
    });
    for (k, (panel, title)) in [
        (&snowy, "snowy"),
        (&events, "events"),
        (&gt, "ground truth"),
        (&mask_rgb, "mask"),
    ]
    .into_iter()
    .enumerate()
    {
        image::imageops::replace(&mut out, panel, (k as u32 * w) as i64, band as i64);
        label(
            &mut out,
            (k as u32 * w + 4) as i32,
            4,
            title,
            (w / 7).clamp(8, 18),
        )?;
    }
    Ok(out)
}

/// Up to `n` sample sheets stacked, each scaled to `width`, spread evenly over the samples.
pub fn contact_sheet(
    samples: &[SampleFiles],
    n: usize,
    width: u32,
) -> Result<RgbImage, StatsError> {
    let sheets: Vec<(usize, RgbImage)> = pick_evenly(samples.len(), n)
        .into_iter()
        .map(|i| sample_sheet(&samples[i]).map(|s| (i, s)))
        .collect::<Result<_, _>>()?;
    // Never upscale: the sheet is as wide as the narrowest sample sheet, at most `width`.
    let width = sheets
        .iter()
        .map(|(_, s)| s.width())
        .min()
        .unwrap_or(width)
        .min(width)
        .max(1);
    let mut rows = Vec::new();
    for (i, sheet) in sheets {
        let h = (sheet.height() as u64 * width as u64 / sheet.width().max(1) as u64).max(1) as u32;
        let r = image::imageops::resize(&sheet, width, h, image::imageops::FilterType::Triangle);
        let mut cap = RgbImage::new(width, 24);
        label(&mut cap, 6, 3, &samples[i].id(), 16)?;
        let mut row = RgbImage::new(width, h + 24);
        image::imageops::replace(&mut row, &cap, 0, 0);
        image::imageops::replace(&mut row, &r, 0, 24);
        rows.push(row);
    }
    let total: u32 = rows.iter().map(|r| r.height()).sum::<u32>().max(1);
    check_size(width, total)?;
    let mut out = RgbImage::new(width, total);
    let mut y = 0;
    for r in rows {
        image::imageops::replace(&mut out, &r, 0, y as i64);
        y += r.height();
    }
    Ok(out)
}

/// `n` indices spread evenly over `0..len` (all of them if `len <= n`).
pub fn pick_evenly(len: usize, n: usize) -> Vec<usize> {
    if len <= n {
        return (0..len).collect();
    }
    (0..n).map(|k| k * (len - 1) / (n - 1).max(1)).collect()
}
