//! Day and night in a dataset: the share of night samples per split, and per background
//! sequence how its lighting was decided (meta `lighting_basis`: `auto` with the value it
//! was based on, the recipe's table, a forced draw or a synthetic scene's own lighting).

use super::compute::SampleStats;
use super::report::esc;
use super::StatsError;
use serde::Serialize;
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::Path;

/// Meta `lighting_basis`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LightingBasis {
    pub background: String,
    /// `auto`, `table`, `drawn` or `scene`.
    pub source: String,
    pub auto: Option<AutoBasis>,
}

/// Meta `lighting_basis.auto`: what `auto` saw in the background.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AutoBasis {
    pub lighting: String,
    /// Upper-half median luma, median over the frames read.
    pub value: f64,
    pub threshold: f64,
}

fn string(v: &Value, key: &str, path: &Path) -> Result<String, StatsError> {
    match v.get(key) {
        Some(Value::String(s)) => Ok(s.clone()),
        other => Err(StatsError::meta(
            path,
            &format!("lighting_basis.{key}"),
            format!("expected a string, found {}", other.unwrap_or(&Value::Null)),
        )),
    }
}

fn number(v: &Value, key: &str, path: &Path) -> Result<f64, StatsError> {
    v.get(key).and_then(Value::as_f64).ok_or_else(|| {
        StatsError::meta(
            path,
            &format!("lighting_basis.auto.{key}"),
            format!(
                "expected a number, found {}",
                v.get(key).unwrap_or(&Value::Null)
            ),
        )
    })
}

impl LightingBasis {
    /// Parse meta `lighting_basis`; `None` when absent (datasets of other tools).
    pub fn from_meta(meta: &Value, path: &Path) -> Result<Option<Self>, StatsError> {
        let v = match meta.get("lighting_basis") {
            None | Some(Value::Null) => return Ok(None),
            Some(v @ Value::Object(_)) => v,
            Some(o) => {
                return Err(StatsError::meta(
                    path,
                    "lighting_basis",
                    format!("expected an object, found {o}"),
                ))
            }
        };
        let auto = match v.get("auto") {
            None | Some(Value::Null) => None,
            Some(a) => Some(AutoBasis {
                lighting: string(a, "lighting", path).map_err(|_| {
                    StatsError::meta(path, "lighting_basis.auto.lighting", "expected a string")
                })?,
                value: number(a, "value", path)?,
                threshold: number(a, "threshold", path)?,
            }),
        };
        Ok(Some(LightingBasis {
            background: string(v, "background", path)?,
            source: string(v, "source", path)?,
            auto,
        }))
    }
}

/// Day / night samples of a split (or of the whole dataset).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct NightShare {
    pub samples: u64,
    pub day: u64,
    pub night: u64,
    /// Night / (day + night); `None` without samples of known lighting.
    pub night_share: Option<f64>,
}

impl NightShare {
    fn add(&mut self, lighting: Option<&str>) {
        self.samples += 1;
        match lighting {
            Some("day") => self.day += 1,
            Some("night") => self.night += 1,
            _ => {}
        }
        let known = self.day + self.night;
        self.night_share = (known > 0).then(|| self.night as f64 / known as f64);
    }
}

/// One background sequence of a split.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BackgroundRow {
    pub split: String,
    pub background: String,
    /// How its lighting was decided (`auto`, `table`, `drawn`, `scene`).
    pub source: String,
    /// Its samples by lighting.
    pub samples: NightShare,
    /// `auto`'s classification, when it was made.
    pub auto: Option<AutoBasis>,
}

/// The lighting part of the statistics.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct LightingReport {
    pub overall: NightShare,
    pub splits: BTreeMap<String, NightShare>,
    /// Per (split, background sequence), sorted; empty when the meta has no
    /// `lighting_basis`.
    pub backgrounds: Vec<BackgroundRow>,
}

/// The lighting report of a dataset's samples.
pub fn report(samples: &[SampleStats]) -> LightingReport {
    let mut r = LightingReport::default();
    let mut rows: BTreeMap<(String, String), BackgroundRow> = BTreeMap::new();
    for s in samples {
        let l = s.lighting.as_deref();
        r.overall.add(l);
        r.splits.entry(s.split.clone()).or_default().add(l);
        if let Some(b) = &s.lighting_basis {
            let row = rows
                .entry((s.split.clone(), b.background.clone()))
                .or_insert_with(|| BackgroundRow {
                    split: s.split.clone(),
                    background: b.background.clone(),
                    source: b.source.clone(),
                    samples: NightShare::default(),
                    auto: None,
                });
            row.samples.add(l);
            if row.auto.is_none() {
                row.auto = b.auto.clone();
            }
        }
    }
    r.backgrounds = rows.into_values().collect();
    r
}

fn pct(v: Option<f64>) -> String {
    v.map_or("–".into(), |x| format!("{:.1} %", 100.0 * x))
}

fn auto_cells(a: &Option<AutoBasis>) -> [String; 3] {
    match a {
        Some(a) => [
            a.lighting.clone(),
            format!("{:.3}", a.value),
            format!("{:.3}", a.threshold),
        ],
        None => ["–".into(), "–".into(), "–".into()],
    }
}

/// Table rows: (header, rows) of the per-split shares and of the backgrounds.
fn tables(r: &LightingReport) -> [(Vec<&'static str>, Vec<Vec<String>>); 2] {
    let mut shares = vec![vec![
        "overall".to_string(),
        r.overall.samples.to_string(),
        r.overall.day.to_string(),
        r.overall.night.to_string(),
        pct(r.overall.night_share),
    ]];
    for (k, s) in &r.splits {
        shares.push(vec![
            k.clone(),
            s.samples.to_string(),
            s.day.to_string(),
            s.night.to_string(),
            pct(s.night_share),
        ]);
    }
    let bgs = r
        .backgrounds
        .iter()
        .map(|b| {
            let [al, av, at] = auto_cells(&b.auto);
            vec![
                b.split.clone(),
                b.background.clone(),
                b.source.clone(),
                b.samples.day.to_string(),
                b.samples.night.to_string(),
                al,
                av,
                at,
            ]
        })
        .collect();
    [
        (
            vec!["scope", "samples", "day", "night", "night share"],
            shares,
        ),
        (
            vec![
                "split",
                "background",
                "decided by",
                "day samples",
                "night samples",
                "auto sees",
                "auto value",
                "threshold",
            ],
            bgs,
        ),
    ]
}

const NOTE: &str = "`auto` classifies a background sequence from its own frames: the median luma of the upper half of a frame, median over 5 frames spread over the sequence; below the threshold it is night.";

/// The Markdown section `## Lighting`.
pub fn markdown(r: &LightingReport) -> String {
    let mut md = String::from("## Lighting\n\n");
    let [shares, bgs] = tables(r);
    for (i, (head, rows)) in [shares, bgs].into_iter().enumerate() {
        if i == 1 {
            if rows.is_empty() {
                break;
            }
            md.push_str(&format!("Background sequences. {NOTE}\n\n"));
        }
        md.push_str(&format!(
            "| {} |\n|{}\n",
            head.join(" | "),
            "---|".repeat(head.len())
        ));
        for row in rows {
            md.push_str(&format!("| {} |\n", row.join(" | ")));
        }
        md.push('\n');
    }
    md
}

/// The HTML section `<h2>Lighting</h2>`.
pub fn html(r: &LightingReport) -> String {
    let mut h = String::from("<h2>Lighting</h2>\n");
    let [shares, bgs] = tables(r);
    for (i, (head, rows)) in [shares, bgs].into_iter().enumerate() {
        if i == 1 {
            if rows.is_empty() {
                break;
            }
            h.push_str(&format!(
                "<p>Background sequences. {}</p>\n",
                esc(&NOTE.replace('`', ""))
            ));
        }
        h.push_str("<table><tr>");
        for c in head {
            h.push_str(&format!("<th>{c}</th>"));
        }
        h.push_str("</tr>\n");
        for row in rows {
            h.push_str("<tr>");
            for c in row {
                h.push_str(&format!("<td>{}</td>", esc(&c)));
            }
            h.push_str("</tr>\n");
        }
        h.push_str("</table>\n");
    }
    h
}

/// `lighting.csv`: one row per background sequence.
pub fn csv(r: &LightingReport) -> String {
    use super::output::csv_field;
    let mut out = String::from(
        "split,background,source,samples,day,night,night_share,auto_lighting,auto_value,auto_threshold\n",
    );
    for b in &r.backgrounds {
        let (al, av, at) = match &b.auto {
            Some(a) => (
                a.lighting.clone(),
                a.value.to_string(),
                a.threshold.to_string(),
            ),
            None => Default::default(),
        };
        out.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{}\n",
            csv_field(&b.split),
            csv_field(&b.background),
            csv_field(&b.source),
            b.samples.samples,
            b.samples.day,
            b.samples.night,
            b.samples
                .night_share
                .map(|x| x.to_string())
                .unwrap_or_default(),
            csv_field(&al),
            av,
            at
        ));
    }
    out
}
