//! The human reports: Markdown (images beside it) and a self-contained HTML page (images
//! embedded as `data:image/png;base64` URIs, inline CSS, no external references).

use super::compute::DatasetStats;
use super::output::{quantities, scopes, Plot};
use base64::Engine;

fn f(v: Option<f64>) -> String {
    match v {
        None => "–".into(),
        Some(x) if x != 0.0 && (x.abs() >= 1e5 || x.abs() < 1e-3) => format!("{x:.3e}"),
        Some(x) => format!("{x:.4}"),
    }
}

/// Escape text for HTML.
pub fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn table_rows(stats: &DatasetStats) -> Vec<Vec<String>> {
    let mut rows = Vec::new();
    for (scope, s) in scopes(stats) {
        rows.push(vec![
            scope.clone(),
            "samples".into(),
            s.samples.to_string(),
            String::new(),
            String::new(),
            String::new(),
            String::new(),
        ]);
        rows.push(vec![
            scope.clone(),
            "sequences".into(),
            s.sequences.to_string(),
            String::new(),
            String::new(),
            String::new(),
            String::new(),
        ]);
        for (q, d) in quantities(s) {
            rows.push(vec![
                scope.clone(),
                q.into(),
                d.count.to_string(),
                f(d.mean),
                f(d.min),
                f(d.median),
                f(d.max),
            ]);
        }
        let l: Vec<String> = s
            .lighting
            .iter()
            .map(|(k, n)| format!("{k}: {n}"))
            .collect();
        rows.push(vec![
            scope.clone(),
            "lighting".into(),
            l.join(", "),
            String::new(),
            String::new(),
            String::new(),
            String::new(),
        ]);
    }
    rows
}

const HEAD: [&str; 7] = ["scope", "quantity", "count", "mean", "min", "median", "max"];

fn intro(stats: &DatasetStats) -> String {
    format!(
        "Dataset `{}` ({} layout), {} samples in {} sequences, splits: {}. Read by snowkey {} from the dataset's files. PSNR / SSIM of the snowy image against the ground truth use the {} conventions; infinite PSNR is left out of means ({} samples).",
        stats.dataset.display(),
        stats.layout,
        stats.overall.samples,
        stats.overall.sequences,
        stats.splits.keys().cloned().collect::<Vec<_>>().join(", "),
        stats.snowkey_version,
        stats.conventions,
        stats.overall.psnr_missing
    )
}

/// The Markdown report (plots linked from `plots/`).
pub fn markdown(stats: &DatasetStats, plots: &[Plot], contact_sheet: bool) -> String {
    let mut md = format!("# Dataset statistics\n\n{}\n\n## Summary\n\n", intro(stats));
    md.push_str(&format!(
        "| {} |\n|{}\n",
        HEAD.join(" | "),
        "---|".repeat(HEAD.len())
    ));
    for r in table_rows(stats) {
        md.push_str(&format!("| {} |\n", r.join(" | ")));
    }
    md.push_str("\n## Occluded pixels against reference bands\n\n");
    for b in &stats.occluded_bands {
        md.push_str(&format!("- {}\n", super::bands::describe(b)));
    }
    md.push('\n');
    md.push_str(&super::lighting::markdown(&stats.lighting));
    md.push_str("## Plots\n\n");
    for p in plots {
        md.push_str(&format!(
            "### {}\n\n![{}](plots/{})\n\n",
            p.title, p.title, p.file
        ));
    }
    if contact_sheet {
        md.push_str("## Contact sheet\n\nsnowy | events (ON red, OFF blue) | ground truth | mask\n\n![contact sheet](contact_sheet.png)\n");
    }
    md
}

fn data_uri(png: &[u8]) -> String {
    format!(
        "data:image/png;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(png)
    )
}

/// The self-contained HTML report.
pub fn html(stats: &DatasetStats, plots: &[Plot], contact_sheet: Option<&[u8]>) -> String {
    let mut h = String::from(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>snowkey dataset statistics</title>\n<style>body{font-family:sans-serif;margin:2em;max-width:1300px}table{border-collapse:collapse}td,th{border:1px solid #bbb;padding:2px 8px;text-align:right}td:nth-child(-n+2){text-align:left}img{max-width:100%;border:1px solid #ddd}</style></head><body>\n<h1>Dataset statistics</h1>\n",
    );
    h.push_str(&format!(
        "<p>{}</p>\n<h2>Summary</h2>\n<table><tr>",
        esc(&intro(stats))
    ));
    for c in HEAD {
        h.push_str(&format!("<th>{c}</th>"));
    }
    h.push_str("</tr>\n");
    for r in table_rows(stats) {
        h.push_str("<tr>");
        for c in r {
            h.push_str(&format!("<td>{}</td>", esc(&c)));
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</table>\n<h2>Occluded pixels against reference bands</h2>\n<ul>\n");
    for b in &stats.occluded_bands {
        h.push_str(&format!("<li>{}</li>\n", esc(&super::bands::describe(b))));
    }
    h.push_str("</ul>\n");
    h.push_str(&super::lighting::html(&stats.lighting));
    h.push_str("<h2>Plots</h2>\n");
    for p in plots {
        h.push_str(&format!(
            "<h3>{}</h3>\n<img alt=\"{}\" src=\"{}\">\n",
            esc(&p.title),
            esc(&p.title),
            data_uri(&p.png)
        ));
    }
    if let Some(png) = contact_sheet {
        h.push_str(&format!(
            "<h2>Contact sheet</h2>\n<p>snowy | events (ON red, OFF blue) | ground truth | mask</p>\n<img alt=\"contact sheet\" src=\"{}\">\n",
            data_uri(png)
        ));
    }
    h.push_str("</body></html>\n");
    h
}
