//! evt3 decoder: no panics; events inside the sensor; decoding in two blocks (split at any
//! word boundary) equals decoding in one, so state carries correctly across blocks.
#![no_main]

#[path = "common.rs"]
mod common;

split_decoder_target!(snowkey::io::prophesee::Evt3Decoder, 2);
