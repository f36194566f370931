//! Arbitrary bytes as an MCAP file: `mcap::read` without and with `recover` must return Ok
//! or Err, never panic, and keep the event-stream contract (see `read_container`).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    lfdpipe_fuzz::read_container("mcap", data, lfdpipe_formats::read_mcap_bytes);
});
