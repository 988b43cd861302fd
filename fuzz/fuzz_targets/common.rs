// Shared by the fuzz targets (included with `#[path]`).
#![allow(dead_code)] // each target uses part of it
use snowkey::io::EventSource;
use snowkey::{Events, SensorSize};

/// Sensor size from two input bytes (1..=2048 each side, like the RAW formats allow).
pub fn size_from(a: u8, b: u8) -> SensorSize {
    SensorSize::new(1 + (a as u16) * 8, 1 + (b as u16) * 8)
}

/// Drain a source with a small batch size, checking the EventSource contract.
pub fn drain(mut src: Box<dyn EventSource>) -> Events {
    let declared = src.sensor_size();
    let mut all = Events::new();
    let mut batch = 1 + all.len() % 7;
    while let Ok(Some(b)) = src.next_batch(batch) {
        assert!(!b.is_empty(), "empty batch instead of None");
        assert!(b.len() <= batch, "batch larger than asked");
        assert_eq!(b.x.len(), b.t.len());
        assert_eq!(b.y.len(), b.t.len());
        assert_eq!(b.p.len(), b.t.len());
        all.extend_from(&b);
        batch = batch * 3 % 1000 + 1;
        assert!(all.len() < 50_000_000, "unbounded output");
    }
    // A size may be inferred from the data as they are read (DSEC files carry none), so
    // it can only grow, and at the end it covers every event.
    let last = src.sensor_size();
    if let (Some(a), Some(b)) = (declared, last) {
        assert!(b.width >= a.width && b.height >= a.height, "sensor size shrank");
    }
    if let Some(s) = last {
        assert!(all.validate_inside(s).is_ok(), "event outside the sensor size");
    }
    assert!(all.p.iter().all(|&p| p <= 1));
    all
}

/// The body of the word-decoder targets (`evt3`, `evt2`, `dat`): 2 bytes of sensor size and
/// 1 byte of split position, then words of `$word` bytes. No panics; events inside the
/// sensor; decoding in two blocks split at any word boundary equals decoding in one, so
/// the decoder's state carries correctly across blocks.
#[macro_export]
macro_rules! split_decoder_target {
    ($decoder:ty, $word:expr) => {
        libfuzzer_sys::fuzz_target!(|data: &[u8]| {
            if data.len() < 3 {
                return;
            }
            let size = common::size_from(data[0], data[1]);
            let split = data[2] as usize * $word;
            let body = &data[3..];
            let body = &body[..body.len() - body.len() % $word];
            let mut one = snowkey::Events::new();
            <$decoder>::new(size).decode(body, &mut one);
            let mut two = snowkey::Events::new();
            let mut d = <$decoder>::new(size);
            let (a, b) = body.split_at(split.min(body.len()));
            d.decode(a, &mut two);
            d.decode(b, &mut two);
            assert!(one == two, "block split changes the result");
            assert!(one.validate_inside(size).is_ok());
            assert!(one.p.iter().all(|&p| p <= 1));
        });
    };
}
