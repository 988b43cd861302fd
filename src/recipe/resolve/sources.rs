//! The recipe's inputs resolved: `[background]` (DSEC sequences or synthetic scenes) and
//! `[snow]` (recorded or simulated clips), with their per-split lists and the split
//! leakage checks.

use super::*;

impl Cx<'_> {
    pub(super) fn background(
        &self,
        b: &S<RawBackground>,
        splits: &[String],
    ) -> R<(BackgroundSource, BTreeMap<String, Vec<Background>>)> {
        let r = b.get_ref();
        let mut out: BTreeMap<String, Vec<Background>> = BTreeMap::new();
        match r.source.get_ref().as_str() {
            "dsec" => {
                let root = r.root.as_ref().ok_or_else(|| {
                    self.err(
                        b.span(),
                        "background.root",
                        "missing: the DSEC folder (relative to the recipe)",
                    )
                })?;
                let rootp = self.rel(root.get_ref());
                let seqs = r.sequences.as_ref().ok_or_else(|| {
                    self.err(
                        b.span(),
                        "background.sequences",
                        "missing: per split, the DSEC sequence folders",
                    )
                })?;
                let mut seen: BTreeMap<String, String> = BTreeMap::new();
                for (split, list) in seqs.get_ref() {
                    self.known_split(split, seqs.span(), "background.sequences", splits)?;
                    for entry in list {
                        let key = format!("background.sequences.{split}");
                        let dir = rootp.join(entry.get_ref());
                        let name = dir
                            .file_name()
                            .map(|s| s.to_string_lossy().into_owned())
                            .unwrap_or_default();
                        check_plain(&name).map_err(|m| self.err(entry.span(), &key, m))?;
                        if let Some(other) = seen.insert(name.clone(), split.clone()) {
                            return Err(self.err(
                                entry.span(),
                                &key,
                                leak_msg("background sequence", &name, &other, split),
                            ));
                        }
                        out.entry(split.clone()).or_default().push(Background {
                            name,
                            kind: BackgroundKind::Dsec { dir },
                        });
                    }
                }
                if r.synthetic.is_some() {
                    return Err(self.err(
                        b.span(),
                        "background.synthetic",
                        "only for source = \"synthetic\"",
                    ));
                }
                Ok((BackgroundSource::Dsec { root: rootp }, out))
            }
            "synthetic" => {
                let syn = r.synthetic.as_ref().ok_or_else(|| {
                    self.err(
                        b.span(),
                        "background.synthetic",
                        "missing: [background.synthetic] with `scenes = { train = N, ... }`",
                    )
                })?;
                if r.root.is_some() || r.sequences.is_some() {
                    return Err(self.err(
                        b.span(),
                        "background.root",
                        "`root` and `sequences` are only for source = \"dsec\"",
                    ));
                }
                let cfg = self.synthetic(syn, splits, &mut out)?;
                Ok((BackgroundSource::Synthetic(cfg), out))
            }
            other => Err(self.err(
                r.source.span(),
                "background.source",
                format!("unknown source `{other}` (use \"dsec\" or \"synthetic\")"),
            )),
        }
    }

    pub(super) fn synthetic(
        &self,
        syn: &S<RawSynthetic>,
        splits: &[String],
        out: &mut BTreeMap<String, Vec<Background>>,
    ) -> R<SyntheticCfg> {
        let s = syn.get_ref();
        for (split, n) in s.scenes.get_ref() {
            self.known_split(split, n.span(), "background.synthetic.scenes", splits)?;
            let n = self.count(n, &format!("background.synthetic.scenes.{split}"), 1)?;
            for i in 0..n {
                out.entry(split.clone()).or_default().push(Background {
                    name: format!("synth_{split}_{i:02}"),
                    kind: BackgroundKind::Synthetic { index: i },
                });
            }
        }
        let lighting = s
            .lighting
            .as_ref()
            .map(|l| l.get_ref().clone())
            .unwrap_or_else(|| "lighting".into());
        if !["day", "night", "lighting"].contains(&lighting.as_str()) {
            let sp = s.lighting.as_ref().map(|l| l.span()).unwrap_or(syn.span());
            return Err(self.err(
                sp,
                "background.synthetic.lighting",
                "use \"day\", \"night\" or \"lighting\"",
            ));
        }
        Ok(SyntheticCfg {
            frames: match &s.frames {
                Some(f) => self.count(f, "background.synthetic.frames", 1)?,
                None => 12,
            },
            fps: self.positive(&s.fps, "background.synthetic.fps", 20.0)?,
            exposure_us: match &s.exposure_us {
                Some(e) => self.count(e, "background.synthetic.exposure_us", 1)? as i64,
                None => 5000,
            },
            speed_mps: self.positive(&s.speed_mps, "background.synthetic.speed_mps", 10.0)?,
            lighting,
            cache: s.cache.as_ref().map(|c| self.rel(c.get_ref())),
        })
    }

    pub(super) fn snow(
        &self,
        s: &S<RawSnow>,
        splits: &[String],
    ) -> R<(SnowSource, BTreeMap<String, Vec<SnowClip>>)> {
        let r = s.get_ref();
        let mut out: BTreeMap<String, Vec<SnowClip>> = BTreeMap::new();
        match r.source.get_ref().as_str() {
            "recordings" => {
                let recs = r.recordings.as_ref().ok_or_else(|| {
                    self.err(
                        s.span(),
                        "snow.recordings",
                        "missing: per split, clips `{ path = \"...\" }`",
                    )
                })?;
                let mut seen: Vec<(PathBuf, i64, i64, String)> = Vec::new();
                for (split, list) in recs.get_ref() {
                    self.known_split(split, recs.span(), "snow.recordings", splits)?;
                    for (i, c) in list.iter().enumerate() {
                        let clip = self.clip(c, split, i, &mut seen)?;
                        out.entry(split.clone()).or_default().push(clip);
                    }
                }
                Ok((SnowSource::Recordings, out))
            }
            "simulated" => {
                let sim = r.simulator.as_ref().ok_or_else(|| {
                    self.err(
                        s.span(),
                        "snow.simulator",
                        "missing: [snow.simulator] with `clips = { train = N, ... }`",
                    )
                })?;
                let cfg = self.snow_sim(sim, splits, &mut out)?;
                Ok((SnowSource::Simulated(Box::new(cfg)), out))
            }
            other => Err(self.err(
                r.source.span(),
                "snow.source",
                format!("unknown source `{other}` (use \"recordings\" or \"simulated\")"),
            )),
        }
    }

    pub(super) fn clip(
        &self,
        c: &S<RawClip>,
        split: &str,
        i: usize,
        seen: &mut Vec<(PathBuf, i64, i64, String)>,
    ) -> R<SnowClip> {
        let key = format!("snow.recordings.{split}");
        let r = c.get_ref();
        let path = self.rel(r.path.get_ref());
        let start = r.start_ms.as_ref().map(|v| *v.get_ref());
        let end = r.end_ms.as_ref().map(|v| *v.get_ref());
        if let (Some(a), Some(b)) = (&r.start_ms, &r.end_ms) {
            if a.get_ref() >= b.get_ref() {
                return Err(self.err(
                    b.span(),
                    &format!("{key}.end_ms"),
                    format!(
                        "empty range: start_ms {} >= end_ms {}",
                        a.get_ref(),
                        b.get_ref()
                    ),
                ));
            }
        }
        if let Some(a) = r.start_ms.as_ref().filter(|a| *a.get_ref() < 0) {
            return Err(self.err(a.span(), &format!("{key}.start_ms"), "must be >= 0"));
        }
        // Leakage: the same file with overlapping time ranges in two splits.
        let canon = std::fs::canonicalize(&path).unwrap_or_else(|_| path.clone());
        let (lo, hi) = (start.unwrap_or(i64::MIN), end.unwrap_or(i64::MAX));
        for (p, a, b, other) in seen.iter() {
            if *p == canon && other != split && lo < *b && *a < hi {
                return Err(self.err(
                    c.span(),
                    &key,
                    leak_msg("snow clip", &path.display().to_string(), other, split),
                ));
            }
        }
        seen.push((canon, lo, hi, split.to_string()));
        let size = match (&r.width, &r.height) {
            (Some(w), Some(h)) => Some(SensorSize::new(
                self.count(w, &format!("{key}.width"), 1)?
                    .min(u16::MAX as u32) as u16,
                self.count(h, &format!("{key}.height"), 1)?
                    .min(u16::MAX as u32) as u16,
            )),
            (None, None) => None,
            _ => {
                return Err(self.err(c.span(), &key, "give both `width` and `height`, or neither"))
            }
        };
        let stem = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        Ok(SnowClip {
            name: format!("{split}_{i:02}_{stem}"),
            kind: ClipKind::Recording {
                path,
                start: start.map(Micros::from_ms),
                end: end.map(Micros::from_ms),
                size,
            },
        })
    }
}
