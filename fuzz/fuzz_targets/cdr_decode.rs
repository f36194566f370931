//! CDR (XCDR1) decoding: byte 0 picks one of eight fixed ROS 2 definitions (ROS2_DEFS), the
//! rest is a sequence of `[flags][u16 LE length][message]` frames, each with a valid
//! encapsulation header put in front or its own (see `frames_cdr`). Every decode must return
//! Ok or Err, and `take_batch` must then hold exactly the rows that decoded Ok.
#![no_main]

use lfdpipe_formats::Encoding;
use lfdpipe_fuzz::{decode_all, fixed_decoder, frames_cdr, ROS2_DEFS};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&sel, rest)) = data.split_first() else { return };
    let mut d = fixed_decoder(Encoding::Cdr, ROS2_DEFS[sel as usize % ROS2_DEFS.len()]);
    let frames = frames_cdr(rest);
    let msgs: Vec<&[u8]> = frames.iter().map(Vec::as_slice).collect();
    decode_all(&mut d, &msgs);
});
