//! evt3 decoder: no panics; events inside the sensor; decoding in two blocks (split at any
//! word boundary) equals decoding in one, so state carries correctly across blocks.
#![no_main]

use libfuzzer_sys::fuzz_target;
use snowkey::io::prophesee::Evt3Decoder;
use snowkey::Events;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    if data.len() < 3 {
        return;
    }
    let size = common::size_from(data[0], data[1]);
    let split = data[2] as usize * 2;
    let body = &data[3..];
    let body = &body[..body.len() - body.len() % 2];
    let mut one = Events::new();
    Evt3Decoder::new(size).decode(body, &mut one);
    let mut two = Events::new();
    let mut d = Evt3Decoder::new(size);
    let (a, b) = body.split_at(split.min(body.len()));
    d.decode(a, &mut two);
    d.decode(b, &mut two);
    assert!(one == two, "block split changes the result");
    assert!(one.validate_inside(size).is_ok());
    assert!(one.p.iter().all(|&p| p <= 1));
});
