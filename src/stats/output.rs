//! `stats/` output: JSON, CSV, plots, contact sheet and reports, written atomically.

use super::compute::{DatasetStats, SampleStats};
use super::summary::{Dist, Summary};
use super::{plots, png_bytes, report, viz, StatsError};
use std::path::{Path, PathBuf};

/// Samples on the contact sheet.
pub const CONTACT_SAMPLES: usize = 6;

/// A named plot and its PNG bytes.
pub struct Plot {
    pub file: String,
    pub title: String,
    pub png: Vec<u8>,
}

/// Write `stats.json`, `samples.csv`, `summary.csv`, `histogram.csv`, `plots/*.png`,
/// `contact_sheet.png`, `report.md` and `report.html` into `out_dir`. The folder is
/// assembled under a temporary name beside it and renamed on success (an existing
/// folder of the same name is replaced).
pub fn write_report(stats: &DatasetStats, out_dir: &Path) -> Result<Vec<PathBuf>, StatsError> {
    let parent = out_dir
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).map_err(|e| StatsError::io(parent, e))?;
    let stage = tempfile::Builder::new()
        .prefix(".stats-tmp-")
        .tempdir_in(parent)
        .map_err(|e| StatsError::io(parent, e))?;
    let files = write_into(stats, stage.path())?;
    let old = if out_dir.exists() {
        let o = tempfile::Builder::new()
            .prefix(".stats-old-")
            .tempdir_in(parent)
            .map_err(|e| StatsError::io(parent, e))?;
        std::fs::rename(out_dir, o.path().join("old")).map_err(|e| StatsError::io(out_dir, e))?;
        Some(o)
    } else {
        None
    };
    let stage_path = stage.keep();
    std::fs::rename(&stage_path, out_dir).map_err(|e| StatsError::io(out_dir, e))?;
    drop(old);
    Ok(files.into_iter().map(|f| out_dir.join(f)).collect())
}

fn put(dir: &Path, name: &str, bytes: &[u8], files: &mut Vec<String>) -> Result<(), StatsError> {
    let p = dir.join(name);
    std::fs::write(&p, bytes).map_err(|e| StatsError::io(&p, e))?;
    files.push(name.to_string());
    Ok(())
}

fn write_into(stats: &DatasetStats, dir: &Path) -> Result<Vec<String>, StatsError> {
    let mut files = Vec::new();
    let json = serde_json::to_vec_pretty(stats)
        .map_err(|e| StatsError::format(&dir.join("stats.json"), e.to_string()))?;
    put(dir, "stats.json", &json, &mut files)?;
    put(
        dir,
        "samples.csv",
        samples_csv(&stats.samples).as_bytes(),
        &mut files,
    )?;
    put(
        dir,
        "summary.csv",
        summary_csv(stats).as_bytes(),
        &mut files,
    )?;
    put(
        dir,
        "histogram.csv",
        histogram_csv(stats).as_bytes(),
        &mut files,
    )?;
    put(
        dir,
        "lighting.csv",
        super::lighting::csv(&stats.lighting).as_bytes(),
        &mut files,
    )?;
    std::fs::create_dir_all(dir.join("plots"))
        .map_err(|e| StatsError::io(&dir.join("plots"), e))?;
    let plots = make_plots(stats)?;
    for p in &plots {
        put(dir, &format!("plots/{}", p.file), &p.png, &mut files)?;
    }
    let sheet = if stats.files.is_empty() {
        None
    } else {
        let img = viz::contact_sheet(&stats.files, CONTACT_SAMPLES, 1280)?;
        let png = png_bytes(&img)
            .map_err(|e| StatsError::format(&dir.join("contact_sheet.png"), e.to_string()))?;
        put(dir, "contact_sheet.png", &png, &mut files)?;
        Some(png)
    };
    put(
        dir,
        "report.md",
        report::markdown(stats, &plots, sheet.is_some()).as_bytes(),
        &mut files,
    )?;
    put(
        dir,
        "report.html",
        report::html(stats, &plots, sheet.as_deref()).as_bytes(),
        &mut files,
    )?;
    Ok(files)
}

fn opt<T: std::fmt::Display>(v: &Option<T>) -> String {
    v.as_ref().map(|x| x.to_string()).unwrap_or_default()
}

/// Quote a CSV field when it needs it.
pub fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// One row per sample; empty cells for unknown values.
pub fn samples_csv(samples: &[SampleStats]) -> String {
    let mut out = String::from("split,sequence,name,width,height,occluded_pixels,occluded_pct,occluded_bin,background_kept,background_dropped,snow_kept,snow_pruned,events_total,snow_bg_ratio,window_us,event_rate_hz,haze_a,haze_beta,snow_speed,snow_density,lighting,psnr,ssim\n");
    for s in samples {
        let cells = [
            csv_field(&s.split),
            csv_field(&s.sequence),
            csv_field(&s.name),
            s.width.to_string(),
            s.height.to_string(),
            opt(&s.occluded_pixels),
            opt(&s.occluded_pct),
            opt(&s.occluded_bin),
            opt(&s.background_kept),
            opt(&s.background_dropped),
            opt(&s.snow_kept),
            opt(&s.snow_pruned),
            opt(&s.events_total),
            opt(&s.snow_bg_ratio),
            opt(&s.window_us),
            opt(&s.event_rate_hz),
            opt(&s.haze_a),
            opt(&s.haze_beta),
            opt(&s.snow_speed),
            opt(&s.snow_density),
            csv_field(&opt(&s.lighting)),
            opt(&s.psnr),
            opt(&s.ssim),
        ];
        out.push_str(&cells.join(","));
        out.push('\n');
    }
    out
}

/// Named distributions of a summary, in report order.
pub fn quantities(s: &Summary) -> Vec<(&'static str, &Dist)> {
    vec![
        ("occluded_pct", &s.occluded_pct),
        ("events.background_kept", &s.events.background_kept),
        ("events.background_dropped", &s.events.background_dropped),
        ("events.snow_kept", &s.events.snow_kept),
        ("events.snow_pruned", &s.events.snow_pruned),
        ("events.total", &s.events.total),
        ("snow_bg_ratio", &s.snow_bg_ratio),
        ("event_rate_hz", &s.event_rate_hz),
        ("haze_a", &s.haze_a),
        ("haze_beta", &s.haze_beta),
        ("snow_speed", &s.snow_speed),
        ("snow_density", &s.snow_density),
        ("psnr", &s.psnr),
        ("ssim", &s.ssim),
    ]
}

/// Scopes in order: `overall`, then each split.
pub fn scopes(stats: &DatasetStats) -> Vec<(String, &Summary)> {
    let mut v = vec![("overall".to_string(), &stats.overall)];
    v.extend(stats.splits.iter().map(|(k, s)| (k.clone(), s)));
    v
}

fn summary_csv(stats: &DatasetStats) -> String {
    let mut out = String::from("scope,quantity,count,mean,std,min,median,max,sum\n");
    for (scope, s) in scopes(stats) {
        let scope = csv_field(&scope);
        out.push_str(&format!(
            "{scope},samples,{},,,,,,{}\n",
            s.samples, s.samples
        ));
        out.push_str(&format!(
            "{scope},sequences,{},,,,,,{}\n",
            s.sequences, s.sequences
        ));
        for (q, d) in quantities(s) {
            out.push_str(&format!(
                "{scope},{q},{},{},{},{},{},{},{}\n",
                d.count,
                opt(&d.mean),
                opt(&d.std),
                opt(&d.min),
                opt(&d.median),
                opt(&d.max),
                d.sum
            ));
        }
        for (k, n) in &s.lighting {
            out.push_str(&format!("{scope},lighting.{},{n},,,,,,{n}\n", csv_field(k)));
        }
        let l = &stats.lighting;
        let share = if scope == "overall" {
            Some(&l.overall)
        } else {
            l.splits.get(&scope)
        };
        if let Some(n) = share.and_then(|n| n.night_share.map(|v| (n.day + n.night, v))) {
            out.push_str(&format!(
                "{scope},lighting.night_share,{},{},,,,,\n",
                n.0, n.1
            ));
        }
    }
    out
}

fn histogram_csv(stats: &DatasetStats) -> String {
    let mut out = String::from("scope,bin,lo_pct,hi_pct,count\n");
    for (scope, s) in scopes(stats) {
        for (i, c) in s.occluded_histogram.iter().enumerate() {
            let e = &stats.histogram_edges_pct;
            out.push_str(&format!(
                "{},{i},{},{},{c}\n",
                csv_field(&scope),
                e[i],
                e[i + 1]
            ));
        }
    }
    out
}

fn per_split<T>(
    stats: &DatasetStats,
    f: impl Fn(&SampleStats) -> Option<T>,
) -> Vec<(String, Vec<T>)> {
    stats
        .splits
        .keys()
        .map(|k| {
            (
                k.clone(),
                stats
                    .samples
                    .iter()
                    .filter(|s| &s.split == k)
                    .filter_map(&f)
                    .collect(),
            )
        })
        .collect()
}

fn plot(file: &str, title: &str, img: image::RgbImage) -> Result<Plot, StatsError> {
    let png = png_bytes(&img).map_err(|e| StatsError::format(Path::new(file), e.to_string()))?;
    Ok(Plot {
        file: file.into(),
        title: title.into(),
        png,
    })
}

/// The report's plots.
pub fn make_plots(stats: &DatasetStats) -> Result<Vec<Plot>, StatsError> {
    let splits: Vec<String> = stats.splits.keys().cloned().collect();
    let hist: Vec<(String, Vec<u64>)> = stats
        .splits
        .iter()
        .map(|(k, s)| (k.clone(), s.occluded_histogram.clone()))
        .collect();
    let mut out = vec![plot(
        "occluded_histogram.png",
        "Occluded pixels per frame",
        plots::histogram(
            "occluded",
            "Occluded pixels per frame",
            "occluded pixels (%)",
            &stats.histogram_edges_pct,
            &hist,
            &stats
                .occluded_bands
                .iter()
                .map(|b| {
                    (
                        format!("{} {}–{} %", b.band.name, b.band.lo_pct, b.band.hi_pct),
                        b.band.lo_pct,
                        b.band.hi_pct,
                    )
                })
                .collect::<Vec<_>>(),
        )?,
    )?];
    let src = [
        "background kept",
        "background dropped",
        "snow kept",
        "snow pruned",
    ];
    let series: Vec<(String, Vec<f64>)> = src
        .iter()
        .enumerate()
        .map(|(j, n)| {
            let v = stats.splits.values().map(|s| {
                let e = &s.events;
                [
                    &e.background_kept,
                    &e.background_dropped,
                    &e.snow_kept,
                    &e.snow_pruned,
                ][j]
                    .mean
                    .unwrap_or(f64::NAN)
            });
            (n.to_string(), v.collect())
        })
        .collect();
    out.push(plot(
        "events_by_source.png",
        "Events per sample by source",
        plots::bars(
            "events",
            "Events per sample by source (mean)",
            "events",
            &splits,
            &series,
        )?,
    )?);
    let ratio = per_split(stats, |s| s.snow_bg_ratio);
    let all: Vec<f64> = ratio.iter().flat_map(|(_, v)| v.iter().copied()).collect();
    let (lo, hi) = (
        0.0,
        all.iter().copied().fold(0.0f64, f64::max).max(1e-9) * 1.0001,
    );
    let edges: Vec<f64> = (0..=20).map(|i| lo + (hi - lo) * i as f64 / 20.0).collect();
    let rh: Vec<(String, Vec<u64>)> = ratio
        .iter()
        .map(|(k, v)| (k.clone(), plots::bin_values(v, 20, lo, hi)))
        .collect();
    out.push(plot(
        "snow_bg_ratio.png",
        "Snow-to-background event ratio",
        plots::histogram(
            "ratio",
            "Snow-to-background event ratio",
            "snow / background events",
            &edges,
            &rh,
            &[],
        )?,
    )?);
    let haze = per_split(stats, |s| s.haze_a.zip(s.haze_beta));
    out.push(plot(
        "haze.png",
        "Haze parameters",
        plots::scatter(
            "haze",
            "Haze parameters",
            "A (airlight)",
            "beta (1/m)",
            &haze,
        )?,
    )?);
    let sd = per_split(stats, |s| s.snow_speed.zip(s.snow_density));
    out.push(plot(
        "speed_density.png",
        "Snow speed and density",
        plots::scatter(
            "speed",
            "Snow speed and density",
            "speed factor",
            "density (layers)",
            &sd,
        )?,
    )?);
    let mut light: Vec<String> = stats.overall.lighting.keys().cloned().collect();
    light.sort();
    let ls: Vec<(String, Vec<f64>)> = stats
        .splits
        .iter()
        .map(|(k, s)| {
            (
                k.clone(),
                light
                    .iter()
                    .map(|l| *s.lighting.get(l).unwrap_or(&0) as f64)
                    .collect(),
            )
        })
        .collect();
    out.push(plot(
        "day_night.png",
        "Day / night samples",
        plots::bars("light", "Day / night samples", "samples", &light, &ls)?,
    )?);
    let ps = per_split(stats, |s| s.psnr.zip(s.ssim));
    out.push(plot(
        "psnr_ssim.png",
        "Snowy vs ground truth (EVSnow conventions)",
        plots::scatter("psnr", "Snowy vs ground truth", "PSNR (dB)", "SSIM", &ps)?,
    )?);
    Ok(out)
}
