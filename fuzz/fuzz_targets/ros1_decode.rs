//! ROS 1 wire-format decoding: byte 0 picks one of eight fixed definitions (ROS1_DEFS), the
//! rest is a sequence of `[u16 LE length][message]` frames. Every decode must return Ok or
//! Err, and `take_batch` must then hold exactly the rows that decoded Ok (see `decode_all`).
#![no_main]

use lfdpipe_formats::Encoding;
use lfdpipe_fuzz::{decode_all, fixed_decoder, frames_ros1, ROS1_DEFS};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&sel, rest)) = data.split_first() else { return };
    let mut d = fixed_decoder(Encoding::Ros1, ROS1_DEFS[sel as usize % ROS1_DEFS.len()]);
    decode_all(&mut d, &frames_ros1(rest));
});
