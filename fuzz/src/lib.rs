//! Code shared by the fuzz targets: the event sink with its invariants (the container
//! readers read the input from memory, no scratch file), the fixed definitions of the decoder targets, and the decode
//! loop that checks `take_batch` against what `decode` accepted.

use arrow::array::Array;
use lfdpipe_ingest::Decoder;
use lfdpipe_formats::{Channel, Encoding, Event, ReadOptions, ReadReport, Sink};
use lfdpipe_formats::ReadError;
use std::collections::HashSet;
use std::path::Path;

// --- container readers ------------------------------------------------------------------

/// A recording reader over bytes in memory: `lfdpipe_formats::{read_ros1_bag_bytes, read_mcap_bytes}`
/// (the same reader as over a file: the readers' tests compare the two on damaged fixtures).
pub type ReadFn = fn(&[u8], &Path, ReadOptions, &mut Sink<'_>) -> Result<ReadReport, ReadError>;

/// What one read did, as far as the checks below compare it.
#[derive(Debug, PartialEq)]
struct Outcome {
    ok: bool,
    channels: u64,
    messages: u64,
    message_bytes: u64,
    skipped: usize,
}

/// Read `data` with `read`, without and with `recover`.
///
/// Besides "never panic", checks the contract of the event stream:
/// * a channel is announced once, and before any message on it;
/// * on success `ReadReport::messages` is the number of `Message` events;
/// * a read that succeeds without `recover` met no damage, so with `recover` it sees exactly
///   the same events and skips nothing.
pub fn read_container(target: &str, data: &[u8], read: ReadFn) {
    let path = Path::new(target);
    let mut outcomes = Vec::with_capacity(2);
    for recover in [false, true] {
        let mut seen = HashSet::new();
        let (mut channels, mut messages, mut message_bytes) = (0u64, 0u64, 0u64);
        let mut sink = |ev: Event<'_>| -> Result<(), ReadError> {
            match ev {
                Event::Channel(ch) => {
                    assert!(seen.insert(ch.id), "channel {} announced twice", ch.id);
                    channels += 1;
                }
                Event::Message(m) => {
                    assert!(
                        seen.contains(&m.channel),
                        "message at byte {} on channel {}, which was never announced",
                        m.offset,
                        m.channel
                    );
                    messages += 1;
                    message_bytes += m.data.len() as u64;
                }
            }
            Ok(())
        };
        let result = read(data, path, ReadOptions { recover }, &mut sink);
        let skipped = match &result {
            Ok(report) => {
                assert_eq!(
                    report.messages, messages,
                    "ReadReport::messages vs Message events (recover = {recover})"
                );
                report.skipped.len()
            }
            Err(_) => 0,
        };
        outcomes.push(Outcome {
            ok: result.is_ok(),
            channels,
            messages,
            message_bytes,
            skipped,
        });
    }
    if outcomes[0].ok {
        assert_eq!(
            outcomes[0], outcomes[1],
            "a read that succeeds without recover must read the same with recover"
        );
    }
}

// --- decoders ---------------------------------------------------------------------------

/// The fixed definitions of `ros1_decode` / `cdr_decode`, picked by the input's first byte
/// (generated from the fixtures by make_seeds.py, whose DEFS list has the same order).
pub const ROS1_DEFS: [(&str, &str); 8] = [
    ("lfdpipe_test/AllTypes", include_str!("../defs/ros1/all_types.msg")),
    ("tf2_msgs/TFMessage", include_str!("../defs/ros1/tf_message.msg")),
    ("sensor_msgs/LaserScan", include_str!("../defs/ros1/laser_scan.msg")),
    ("sensor_msgs/PointCloud2", include_str!("../defs/ros1/point_cloud2.msg")),
    ("sensor_msgs/Image", include_str!("../defs/ros1/image.msg")),
    ("nav_msgs/Odometry", include_str!("../defs/ros1/odometry.msg")),
    ("std_msgs/String", include_str!("../defs/ros1/string.msg")),
    ("fuzz_msgs/Edge", include_str!("../defs/ros1/edge.msg")),
];

pub const ROS2_DEFS: [(&str, &str); 8] = [
    ("lfdpipe_test/msg/AllTypes", include_str!("../defs/ros2/all_types.msg")),
    ("tf2_msgs/msg/TFMessage", include_str!("../defs/ros2/tf_message.msg")),
    ("sensor_msgs/msg/LaserScan", include_str!("../defs/ros2/laser_scan.msg")),
    (
        "sensor_msgs/msg/PointCloud2",
        include_str!("../defs/ros2/point_cloud2.msg"),
    ),
    ("sensor_msgs/msg/Image", include_str!("../defs/ros2/image.msg")),
    ("nav_msgs/msg/Odometry", include_str!("../defs/ros2/odometry.msg")),
    ("std_msgs/msg/String", include_str!("../defs/ros2/string.msg")),
    ("fuzz_msgs/msg/Edge", include_str!("../defs/ros2/edge.msg")),
];

/// A channel carrying `text` as its definition, as a recording would declare it.
pub fn channel(encoding: Encoding, type_name: &str, text: &str) -> Channel {
    let schema_encoding = match encoding {
        Encoding::Ros1 => "ros1msg",
        _ => "ros2msg",
    };
    Channel {
        id: 1,
        topic: "/fuzz".into(),
        type_name: type_name.into(),
        encoding,
        schema_encoding: schema_encoding.into(),
        schema: text.as_bytes().to_vec(),
        md5sum: None,
    }
}

/// The decoder of one of the fixed definitions (they are known to compile).
pub fn fixed_decoder(encoding: Encoding, (type_name, text): (&str, &str)) -> Decoder {
    Decoder::for_channel(&channel(encoding, type_name, text))
        .unwrap_or_else(|e| panic!("the fixed definition of `{type_name}` does not compile: {e}"))
}

/// Decode `messages` in turn, then take the batch; twice, so that the builders are also
/// checked after `take_batch` emptied them. Checks:
/// * `decode` returns Ok or Err (a panic is the bug);
/// * `rows()` counts exactly the messages that decoded Ok (a failed one is rolled back);
/// * `take_batch()` succeeds and holds exactly that many rows, and every column passes
///   Arrow's full validation (offsets, UTF-8, child lengths, nulls);
/// * the second round gives each message the same verdict as the first.
pub fn decode_all(d: &mut Decoder, messages: &[&[u8]]) {
    let mut first: Vec<bool> = Vec::with_capacity(messages.len());
    for round in 0..2 {
        let mut ok = 0usize;
        for (i, m) in messages.iter().enumerate() {
            let good = d.decode(i as i64, i as i64 + 1, m).is_ok();
            if round == 0 {
                first.push(good);
            } else {
                assert_eq!(good, first[i], "message {i} decoded differently after take_batch");
            }
            ok += good as usize;
            assert_eq!(d.rows(), ok, "rows() after message {i} (ok = {good})");
        }
        let batch = d
            .take_batch()
            .unwrap_or_else(|e| panic!("take_batch failed after {ok} good message(s): {e}"));
        assert_eq!(batch.num_rows(), ok, "take_batch rows vs decode Ok count");
        for (field, col) in batch.schema().fields().iter().zip(batch.columns()) {
            if let Err(e) = col.to_data().validate_full() {
                panic!("column `{}` of the batch is invalid: {e}", field.name());
            }
        }
        assert_eq!(d.rows(), 0, "rows() after take_batch");
    }
}

/// At most this many messages per input.
pub const MAX_MESSAGES: usize = 64;

/// `ros1_decode` framing: after the selector byte, messages as `[u16 LE length][bytes]`
/// (a short last frame takes what is left).
pub fn frames_ros1(mut rest: &[u8]) -> Vec<&[u8]> {
    let mut out = Vec::new();
    while !rest.is_empty() && out.len() < MAX_MESSAGES {
        if rest.len() < 2 {
            out.push(rest);
            break;
        }
        let n = (u16::from_le_bytes([rest[0], rest[1]]) as usize).min(rest.len() - 2);
        out.push(&rest[2..2 + n]);
        rest = &rest[2 + n..];
    }
    out
}

/// `cdr_decode` framing: after the selector byte, messages as `[flags][u16 LE length][bytes]`.
/// flags bit 0 set: the bytes are the whole message, encapsulation header included (fuzzer's
/// choice); clear: a valid header is put in front, little endian (`00 01 00 00`) if bit 1 is
/// set, big endian (`00 00 00 00`) if not.
pub fn frames_cdr(mut rest: &[u8]) -> Vec<Vec<u8>> {
    let mut out = Vec::new();
    while !rest.is_empty() && out.len() < MAX_MESSAGES {
        if rest.len() < 3 {
            out.push(rest.to_vec());
            break;
        }
        let flags = rest[0];
        let n = (u16::from_le_bytes([rest[1], rest[2]]) as usize).min(rest.len() - 3);
        let body = &rest[3..3 + n];
        rest = &rest[3 + n..];
        if flags & 1 == 1 {
            out.push(body.to_vec());
        } else {
            let mut m = vec![0, (flags >> 1) & 1, 0, 0];
            m.extend_from_slice(body);
            out.push(m);
        }
    }
    out
}
