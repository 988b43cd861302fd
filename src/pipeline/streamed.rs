//! The events of one sample composited in pieces of output time (issue 20): the
//! background window and the placed snow are read piece by piece and fed to the streaming
//! [`Compositor`], whose output is cut to the sample's window as it comes. Memory follows
//! one piece plus the compositor's look-ahead (`w + m`) instead of the sample's whole
//! range `[min(W0, t0) - L, max(W1, t1) + L]`; the output is the same as compositing the
//! whole range in one batch (the streaming operator does not depend on batch sizes), for
//! any piece length.

use super::snow::SnowStream;
use super::PipelineError;
use crate::composite::{CompositeParams, Composited, Compositor, Frame};
use crate::events::{Events, Micros};
use crate::render::Matte;

/// Output µs per piece: 1 ms of events (the demo's 640 x 480 snowfall: ~9e4 snow events,
/// ~1.2 MB) against a sample range of ~30 ms; what the compositor and the matte hold is
/// then little more than their look-back `w + m` and `m` (~10 ms each).
pub const PIECE_US: i64 = 1_000;

/// The time spans of one sample, output µs.
#[derive(Debug, Clone, Copy)]
pub struct Spans {
    /// `[a, b]`, both ends included: the range composited.
    pub range: (Micros, Micros),
    /// `[W0, W1)`: the output kept.
    pub window: (Micros, Micros),
    /// `[t0, t1]`: the exposure of the coverage matte.
    pub exposure: (Micros, Micros),
}

/// What the pieces leave.
#[derive(Debug)]
pub struct Streamed {
    /// Composited events of the window, and their labels.
    pub events: Events,
    pub labels: Vec<u8>,
    /// The coverage matte, from the placed snow of the matte span.
    pub matte: Matte,
    /// Background events (rectified) and placed snow events in the window, before
    /// compositing.
    pub background_in_window: u64,
    pub snow_in_window: u64,
    /// Background events of the range that rectification dropped.
    pub background_outside: u64,
}

/// Composite `spans.range` in pieces of `piece_us`: `background(t0, t1)` gives the
/// rectified background events of `[t0, t1)` and how many rectification dropped; `snow`
/// the placed snow, whose events of `spans.matte` also give the coverage matte of
/// `spans.exposure`.
pub fn composite_pieces(
    background: &mut dyn FnMut(Micros, Micros) -> Result<(Events, u64), PipelineError>,
    snow: &mut SnowStream,
    frame: &Frame,
    params: &CompositeParams,
    spans: Spans,
    piece_us: i64,
) -> Result<Streamed, PipelineError> {
    let (a, b) = spans.range;
    let (w0, w1) = spans.window;
    let end = Micros(b.0.saturating_add(1));
    let piece = piece_us.max(1);
    let first_end = Micros(a.0.saturating_add(piece)).min(end);
    // No ON after `max(W1, t1) + w` matters: its interval starts after both the window and
    // the exposure, and the pairing looks back from an OFF, never forward (the OFFs up to
    // `b` still close and extend the earlier ONs). A sixth of a sample's snow, whose
    // holding and pairing cost ~4 % of a sample (docs/performance.md).
    let (e0, e1) = spans.exposure;
    snow.drop_ons_after(Micros(
        w1.0.max(e1.0).saturating_add(params.overlap_window_us),
    ));
    let mut sn = snow.next((first_end < end).then_some(first_end))?;
    // What the compositor and the matte hold, estimated from the first piece's rate, is
    // reserved once (no regrowth, which would copy the buffers and leave holes behind).
    let per_piece = sn.len() as f64 / (first_end.0 - a.0).max(1) as f64 * piece as f64;
    let held = |span: i64| (per_piece * (span as f64 / piece as f64 + 3.0)) as usize;
    let look_ahead = params
        .overlap_window_us
        .saturating_add(params.max_occlusion_us);
    if e1 <= e0 {
        return Err(crate::render::RenderError::Exposure { t0: e0.0, t1: e1.0 }.into());
    }
    let need = held(look_ahead);
    let mut c = Compositor::new(
        frame,
        params,
        need + need / crate::composite::stream::HELD_SLACK,
    )?;
    // Only the window is kept: the events outside it are not decided.
    c.set_output_window(w0, w1);
    // The matte from the compositor's own presence pairing (one pass for both).
    c.measure_coverage(e0, e1);
    let mut out = Composited::default();
    let mut r = Kept::default();
    let kept = held(w1.0.saturating_sub(w0.0));
    r.events = Events::with_capacity(kept);
    r.labels.reserve(kept);
    let mut t0 = a;
    loop {
        let t1 = Micros(t0.0.saturating_add(piece)).min(end);
        let last = t1 >= end;
        if t0 > a {
            sn = snow.next((!last).then_some(t1))?;
        }
        r.snow_in_window += sn.window_range(w0, w1).len() as u64;
        c.push_snow(&sn)?;
        if last {
            c.finish_snow();
        }
        let (bg, dropped) = if t1 > t0 {
            background(t0, t1)?
        } else {
            (Events::new(), 0)
        };
        r.background_outside += dropped;
        r.background_in_window += bg.window_range(w0, w1).len() as u64;
        c.push_background(&bg)?;
        drop(bg);
        if last {
            c.finish(&mut out);
        } else {
            c.process(&mut out);
        }
        keep_window(&mut out, (w0, w1), &mut r);
        if last {
            return Ok(Streamed {
                events: r.events,
                labels: r.labels,
                matte: Matte::from_covered(
                    frame.size,
                    c.take_coverage().unwrap_or_default(),
                    e0,
                    e1,
                )?,
                background_in_window: r.background_in_window,
                snow_in_window: r.snow_in_window,
                background_outside: r.background_outside,
            });
        }
        t0 = t1;
    }
}

/// What [`Streamed`] gathers piece by piece.
#[derive(Default)]
struct Kept {
    events: Events,
    labels: Vec<u8>,
    background_in_window: u64,
    snow_in_window: u64,
    background_outside: u64,
}

/// Move the window's part of the compositor's output so far into `r`; forget the rest.
fn keep_window(out: &mut Composited, (w0, w1): (Micros, Micros), r: &mut Kept) {
    let k = out.events.window_range(w0, w1);
    r.labels.extend_from_slice(&out.labels[k.clone()]);
    r.events.extend_from_range(&out.events, k);
    out.clear_events();
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::composite::{self, LABEL_BACKGROUND};
    use crate::events::SensorSize;
    use crate::pipeline::snow::{place, tests::seq};
    use crate::pipeline::sources::ClipEvents;

    /// Background events with edges and noise over `[0, 200 ms)`, in 32 x 24.
    fn background() -> Events {
        let mut ev = Events::new();
        for i in 0..40_000i64 {
            ev.push(
                ((i * 7) % 32) as u16,
                ((i * 13 / 5) % 24) as u16,
                1_000_000 + i * 5,
                (i % 3 == 0) as u8,
            );
        }
        ev
    }

    #[test]
    fn pieces_give_the_whole_range_composite_for_any_piece_length() {
        let src = SensorSize::new(64, 48);
        let mut ev = Events::new();
        for i in 0..60_000i64 {
            ev.push(
                ((i * 5) % 64) as u16,
                ((i / 64) % 48) as u16,
                i * 3,
                ((i / 7) % 2) as u8,
            );
        }
        let clip = ClipEvents::memory(ev, src, Micros(0), Micros(180_000), "m".into());
        // Two layers, so the pieces also exercise the merge of layers.
        let sq = seq(
            1.3,
            true,
            vec![[4.0, 1.05, 3.0, -2.0], [-2.0, 0.95, 0.0, 5.0]],
        );
        let size = SensorSize::new(32, 24);
        let lum: Vec<f64> = (0..size.pixels())
            .map(|i| 0.05 + 0.9 * (i % 17) as f64 / 17.0)
            .collect();
        let mut frame = Frame::uniform_brightness(size, lum, 0.8);
        frame.keep_probability = Some((0..size.pixels()).map(|i| (i % 5) as f64 / 4.0).collect());
        // The output window skips work outside it; the rules with state (refractory filter)
        // or per-event draws (haze thinning) must give the same window either way.
        let variants = [
            CompositeParams::default(),
            CompositeParams {
                refractory_us: 40,
                ..CompositeParams::default()
            },
            CompositeParams {
                thinning: Some(crate::composite::ThinningKey::new(7, "s", "000001")),
                ..CompositeParams::default()
            },
        ];
        for params in &variants {
            check_pieces(&clip, &sq, size, &frame, params);
        }
    }

    fn check_pieces(
        clip: &ClipEvents,
        sq: &crate::pipeline::plan::SequencePlan,
        size: SensorSize,
        frame: &Frame,
        params: &CompositeParams,
    ) {
        let (a, b) = (Micros(1_010_000), Micros(1_040_000));
        let spans = Spans {
            range: (a, b),
            window: (Micros(1_020_000), Micros(1_030_000)),
            exposure: (Micros(1_020_000), Micros(1_025_000)),
        };
        let (t0, t1) = spans.exposure;
        let bg_all = background();
        // The whole range in one batch, as before issue 20.
        let placed = place(7, sq, clip, size, (a, b)).unwrap();
        let bg = bg_all.window(a, Micros(b.0 + 1));
        let whole = composite::composite(&bg, &placed.events, frame, params).unwrap();
        let k = whole.events.window_range(spans.window.0, spans.window.1);
        assert!(k.len() > 1000, "{}", k.len());
        assert!(whole.labels[k.clone()].contains(&LABEL_BACKGROUND));
        for piece in [1, 700, 4_000, 1_000_000] {
            let mut stream = SnowStream::open(7, sq, clip, size, (a, b)).unwrap();
            let mut read_bg = |t0, t1| Ok((bg_all.window(t0, t1), 3));
            let r =
                composite_pieces(&mut read_bg, &mut stream, frame, params, spans, piece).unwrap();
            assert_eq!(r.events, whole.events.slice(k.clone()), "piece {piece}");
            assert_eq!(r.labels, whole.labels[k.clone()], "piece {piece}");
            let matte =
                crate::render::coverage_matte(&placed.events, size, t0, t1, params.presence())
                    .unwrap();
            assert_eq!(r.matte.covered_us, matte.covered_us, "piece {piece}");
            assert!(matte.covered_us.iter().any(|&c| c > 0));
            let w = spans.window;
            assert_eq!(
                r.snow_in_window,
                placed.events.window_range(w.0, w.1).len() as u64
            );
            assert_eq!(
                r.background_in_window,
                bg.window_range(w.0, w.1).len() as u64
            );
            assert_eq!(stream.outside(), placed.outside, "piece {piece}");
            let pieces = ((b.0 + 1 - a.0 + piece - 1) / piece) as u64;
            assert_eq!(r.background_outside, 3 * pieces);
        }
    }
}
