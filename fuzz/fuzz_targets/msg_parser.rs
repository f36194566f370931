//! `.msg` definition bundles: the input up to its first NUL byte, as text (lossy UTF-8), is
//! parsed as a ROS 1 and as a ROS 2 bundle with root `pkg/msg/Root`. Where it parses, a
//! decoder is built from it (ROS 1 wire / CDR channel), and a few fixed byte strings, plus the
//! input after the NUL, are decoded with it; `take_batch` must then hold exactly the rows that
//! decoded Ok (see `decode_all`). Nothing may panic or hang. No definition is skipped: every
//! bug found is fixed (fuzz/README.md, "Crashes found").
#![no_main]

use lfdpipe_ingest::Decoder;
use lfdpipe_formats::Encoding;
use lfdpipe_fuzz::{channel, decode_all};
use libfuzzer_sys::fuzz_target;

const ROOT: &str = "pkg/msg/Root";

/// Fixed messages: empty, zeros (with and without a CDR header), small counts, a byte ramp.
fn fixed_messages() -> Vec<Vec<u8>> {
    let mut v = vec![vec![], vec![0u8; 16], vec![1u8; 64], (0..=255u8).collect::<Vec<u8>>()];
    for header in [[0u8, 1, 0, 0], [0, 0, 0, 0]] {
        let mut zeros = header.to_vec();
        zeros.extend([0u8; 60]);
        v.push(zeros);
        let mut ones = header.to_vec();
        for _ in 0..16 {
            ones.extend(if header[1] == 1 {
                1u32.to_le_bytes()
            } else {
                1u32.to_be_bytes()
            });
        }
        v.push(ones);
    }
    // ROS 1: a length-2 string "hi" and then zeros.
    let mut s = 2u32.to_le_bytes().to_vec();
    s.extend(b"hi");
    s.extend([0u8; 30]);
    v.push(s);
    v
}

fuzz_target!(|data: &[u8]| {
    let (def, tail) = match data.iter().position(|&b| b == 0) {
        Some(i) => (&data[..i], Some(&data[i + 1..])),
        None => (data, None),
    };
    let text = String::from_utf8_lossy(def);
    let fixed = fixed_messages();
    let mut msgs: Vec<&[u8]> = fixed.iter().map(Vec::as_slice).collect();
    if let Some(t) = tail {
        msgs.push(t);
    }
    for encoding in [Encoding::Ros1, Encoding::Cdr] {
        let Ok(mut d) = Decoder::for_channel(&channel(encoding, ROOT, &text)) else {
            continue;
        };
        decode_all(&mut d, &msgs);
    }
});
