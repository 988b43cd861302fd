//! The parallel RAW readers (`io::prophesee::ParallelReader`: blocks resynchronised and
//! decoded on the rayon pool) equal the sequential decoder (`BlockReader`) event for event,
//! in their reports and in `summarize_rest` (what `snowkey inspect` uses), for every block
//! size and number of blocks per wave: on the openeb fixtures and on random streams with
//! rollovers, glitches, junk, triggers, out-of-sensor events and truncated last words.

use proptest::prelude::*;
use snowkey::events::EventSummary;
use snowkey::io::prophesee::{
    BlockReader, Evt2Decoder, Evt3Decoder, ParallelReader, RawHeader, ResyncDecoder,
};
use snowkey::io::{DecodeReport, EventSource};
use snowkey::{Events, SensorSize};
use std::io::Cursor;
use std::path::{Path, PathBuf};

const SIZE: SensorSize = SensorSize::new(1280, 720);

fn label() -> &'static Path {
    Path::new("stream.raw")
}

/// Every event and the report, read in batches of `max`.
fn drain(src: &mut dyn EventSource, max: usize) -> (Events, DecodeReport) {
    let mut all = Events::new();
    let mut b = Events::new();
    while src.next_batch_into(max, &mut b).unwrap() {
        assert!(!b.is_empty() && b.len() <= max);
        all.extend_from(&b);
    }
    (all, src.report())
}

fn sequential<D: ResyncDecoder + 'static>(bytes: &[u8], d: D) -> (Events, DecodeReport) {
    let mut r = BlockReader::new(label(), Box::new(Cursor::new(bytes.to_vec())), d, SIZE, 0);
    drain(&mut r, 1 << 20)
}

fn parallel<D: ResyncDecoder + 'static>(
    bytes: &[u8],
    d: D,
    block: usize,
    ways: usize,
) -> ParallelReader<D> {
    let reader = Box::new(Cursor::new(bytes.to_vec()));
    ParallelReader::with_blocks(label(), reader, d, SIZE, 0, block, ways)
}

fn summary(e: &Events) -> EventSummary {
    let mut s = EventSummary::default();
    s.add(e);
    s
}

/// The parallel reader's events, report and summary equal the sequential decoder's.
fn check<D: ResyncDecoder + 'static>(bytes: &[u8], d: D, block: usize, ways: usize, max: usize) {
    let (want, want_report) = sequential(bytes, d.clone());
    let (got, got_report) = drain(&mut parallel(bytes, d.clone(), block, ways), max);
    assert_eq!(got.len(), want.len(), "block {block}, ways {ways}");
    assert_eq!(got, want, "block {block}, ways {ways}");
    assert_eq!(got_report, want_report, "block {block}, ways {ways}");
    let mut p = parallel(bytes, d.clone(), block, ways);
    assert_eq!(
        p.summarize_rest().unwrap(),
        summary(&want),
        "block {block}, ways {ways}"
    );
    assert_eq!(
        p.report(),
        want_report,
        "summary: block {block}, ways {ways}"
    );
    // Some batches handed out first, the rest summarised.
    let mut p = parallel(bytes, d, block, ways);
    let mut head = Events::new();
    p.next_batch_into(7, &mut head).unwrap();
    let mut s = summary(&head);
    s.append(&p.summarize_rest().unwrap());
    assert_eq!(s, summary(&want), "head + rest: block {block}, ways {ways}");
    assert_eq!(p.report().backwards, want_report.backwards);
}

/// A random EVT 3.0 stream: every word type, TIME_HIGHs that mostly advance (wrapping
/// round the 12-bit range: rollovers) and sometimes step back a little (glitches), rows
/// and columns beyond the sensor, junk before the first TIME_HIGH.
fn evt3_stream(seed: u64, words: usize) -> Vec<u8> {
    let mut rng = Lcg(seed);
    let mut th = rng.below(4096) as u16;
    let mut out = Vec::with_capacity(2 * words + 1);
    for _ in 0..words {
        let w: u16 = match rng.below(100) {
            0..=24 => rng.below(760) as u16, // Y_ADDR (some outside)
            25..=49 => 0x2000 | rng.below(0x1000) as u16 & 0xFFF, // ADDR_X (some outside)
            50..=59 => 0x3000 | rng.below(0x1000) as u16, // VECT_BASE_X
            60..=69 => 0x4000 | rng.below(0x1000) as u16, // VECT_12
            70..=74 => 0x5000 | rng.below(0x100) as u16, // VECT_8
            75..=86 => 0x6000 | rng.below(0x1000) as u16, // TIME_LOW
            87..=93 => {
                th = match rng.below(10) {
                    0 => th.wrapping_sub(rng.below(100) as u16) & 0xFFF, // glitch
                    _ => (th + rng.below(900) as u16) & 0xFFF,           // advance, wraps
                };
                0x8000 | th
            }
            94..=95 => 0xA000 | rng.below(0x1000) as u16, // EXT_TRIGGER
            _ => (rng.below(16) as u16) << 12 | rng.below(0x1000) as u16, // anything
        };
        out.extend_from_slice(&w.to_le_bytes());
    }
    out
}

/// A random EVT 2.0 stream: CD events (some outside), TIME_HIGHs with rollovers and
/// glitches, triggers, other types.
fn evt2_stream(seed: u64, words: usize) -> Vec<u8> {
    let mut rng = Lcg(seed);
    let mut th: u32 = rng.below(1 << 28) as u32;
    let mut out = Vec::with_capacity(4 * words + 3);
    for _ in 0..words {
        let w: u32 = match rng.below(100) {
            0..=69 => {
                let ty = rng.below(2) as u32;
                let (x, y, dt) = (rng.below(1400), rng.below(800), rng.below(64));
                ty << 28 | (dt as u32) << 22 | (x as u32) << 11 | y as u32
            }
            70..=89 => {
                th = match rng.below(10) {
                    0 => th.wrapping_sub(rng.below(1000) as u32) & 0x0FFF_FFFF,
                    _ => (th + rng.below(1 << 26) as u32) & 0x0FFF_FFFF,
                };
                0x8000_0000 | th
            }
            90..=94 => 0xA000_0000 | rng.below(1 << 20) as u32,
            _ => (rng.below(16) as u32) << 28 | rng.below(1 << 28) as u32,
        };
        out.extend_from_slice(&w.to_le_bytes());
    }
    out
}

/// A small deterministic generator (the streams only need to be varied).
struct Lcg(u64);

impl Lcg {
    fn below(&mut self, n: u64) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 33) % n
    }
}

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join(std::env::var("SNOWKEY_FIXTURES").unwrap_or_else(|_| "../shared/fixtures".into()))
        .join("prophesee")
        .join(name)
}

/// The payload of a fixture (after its `%` header).
fn payload(name: &str) -> Vec<u8> {
    let b = std::fs::read(fixture(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
    let h = RawHeader::parse(&b).expect("a RAW header");
    b[h.data_offset..].to_vec()
}

#[test]
fn evt3_fixture_equals_sequential_for_block_sizes() {
    let bytes = payload("evk3_gen41_evt3.raw");
    let d = Evt3Decoder::new(SensorSize::new(1280, 720));
    for (block, ways) in [
        (64, 3),
        (1000, 2),
        (4096, 4),
        (65536, 3),
        (100_000, 2),
        (1 << 20, 2),
    ] {
        check(&bytes, d.clone(), block, ways, 10_000);
    }
}

#[test]
fn evt2_fixture_equals_sequential_for_block_sizes() {
    let bytes = payload("fx3_gen3_evt2.raw");
    let d = Evt2Decoder::new(SensorSize::new(640, 480));
    for (block, ways) in [(64, 5), (1000, 2), (40_000, 4), (500_000, 3), (1 << 20, 2)] {
        check(&bytes, d.clone(), block, ways, 10_000);
    }
}

#[test]
fn evt3_blocks_cut_in_every_position() {
    // Two blocks of `b` words per wave: the first seam is at every word position in turn.
    let mut bytes = evt3_stream(7, 600);
    bytes.push(0x42); // a truncated last word
    let d = Evt3Decoder::new(SIZE);
    for b in 1..=300 {
        check(&bytes, d.clone(), 2 * b, 2, 97);
    }
}

#[test]
fn evt2_blocks_cut_in_every_position() {
    let bytes = evt2_stream(11, 300);
    let d = Evt2Decoder::new(SIZE);
    for b in 1..=150 {
        check(&bytes, d.clone(), 4 * b, 2, 53);
    }
}

#[test]
fn summary_of_a_long_recording_with_rollovers() {
    // A stream whose time high wraps many times: the blocks' rollover counts add up.
    let bytes = evt3_stream(3, 200_000);
    let d = Evt3Decoder::new(SIZE);
    let (want, _) = sequential(&bytes, d.clone());
    assert!(
        *want.t.last().unwrap() > 20 * (1 << 24),
        "the stream rolls over often"
    );
    check(&bytes, d, 1000, 4, 1 << 16);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn evt3_random_streams(seed in any::<u64>(), words in 0usize..3000, odd in any::<bool>(),
                           block in 1usize..400, ways in 1usize..6, max in 1usize..5000) {
        let mut bytes = evt3_stream(seed, words);
        if odd {
            bytes.push(0x80);
        }
        check(&bytes, Evt3Decoder::new(SIZE), 2 * block, ways, max);
    }

    #[test]
    fn evt2_random_streams(seed in any::<u64>(), words in 0usize..2000, tail in 0usize..4,
                           block in 1usize..300, ways in 1usize..6, max in 1usize..5000) {
        let mut bytes = evt2_stream(seed, words);
        bytes.extend(std::iter::repeat_n(0x80u8, tail));
        check(&bytes, Evt2Decoder::new(SIZE), 4 * block, ways, max);
    }
}
