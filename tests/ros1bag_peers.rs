//! Python `rosbags`, an independent implementation of ROS 1 bag format 2.0, reads the bags our
//! writer makes, and our reader reads the bags rosbags makes, with the same topics, types,
//! md5sums, definitions, timestamps and bytes. `.ci/run` installs rosbags from
//! tests/peers/requirements.txt; tests/peers/ros1bag_check.py is the Python side.
//!
//! Messages are raw bytes made up here, not real serializations: what is checked is the
//! container, and the decoders are tested on their own.

use lfdpipe_formats::{read_ros1_bag, BagWriter, Compression};
use lfdpipe_formats::{Event, ReadOptions};
use serde_json::{json, Value};
use std::collections::HashMap;
use std::path::Path;
use std::process::Command;

fn python_with_rosbags() -> bool {
    let ok = Command::new("python3")
        .args(["-c", "import rosbags.rosbag1"])
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    if !ok && std::env::var_os("LFDPIPE_SKIP_PEERS").is_none() {
        panic!("python3 with rosbags is needed: pip install -r tests/peers/requirements.txt (or set LFDPIPE_SKIP_PEERS=1 to skip, knowing that nothing is then checked)");
    }
    ok
}

fn check_script(args: &[&str]) -> String {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/peers/ros1bag_check.py");
    let out = Command::new("python3").arg(script).args(args).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "ros1bag_check.py {args:?} failed:\n{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

/// FNV-1a, 64 bits, as ros1bag_check.py computes it.
fn fnv1a64(data: &[u8]) -> String {
    let mut h: u64 = 0xcbf29ce484222325;
    for &b in data {
        h = (h ^ u64::from(b)).wrapping_mul(0x100000001b3);
    }
    format!("{h:016x}")
}

/// A bag's content as ros1bag_check.py summarizes it: connections, and per message
/// [topic, time, length, digest], both sorted (rosbags yields messages by time, we in file
/// order, so only sorted lists compare).
fn summary<'a>(
    connections: impl IntoIterator<Item = [&'a str; 4]>,
    messages: impl IntoIterator<Item = (&'a str, i64, &'a [u8])>,
) -> Value {
    let mut connections: Vec<Value> = connections.into_iter().map(|c| json!(c)).collect();
    let mut messages: Vec<(String, i64, usize, String)> = messages
        .into_iter()
        .map(|(topic, time, data)| (topic.to_string(), time, data.len(), fnv1a64(data)))
        .collect();
    connections.sort_by_key(|c| c.to_string());
    messages.sort();
    json!({ "connections": connections, "messages": messages })
}

/// Reads a bag with our reader and summarizes it; the read must find nothing to skip.
fn our_summary(path: &Path) -> Value {
    let mut connections: HashMap<u32, [String; 4]> = HashMap::new();
    let mut messages: Vec<(u32, i64, Vec<u8>)> = Vec::new();
    let report = read_ros1_bag(path, ReadOptions::default(), &mut |ev: Event<'_>| {
        match ev {
            Event::Channel(c) => {
                let fields = [
                    c.topic.clone(),
                    c.type_name.clone(),
                    c.md5sum.clone().unwrap_or_default(),
                    String::from_utf8_lossy(&c.schema).into_owned(),
                ];
                assert!(connections.insert(c.id, fields).is_none(), "channel twice");
            }
            Event::Message(m) => {
                assert!(connections.contains_key(&m.channel), "message before channel");
                messages.push((m.channel, m.log_time, m.data.to_vec()));
            }
        }
        Ok(())
    })
    .unwrap_or_else(|e| panic!("{e}"));
    assert!(report.skipped.is_empty(), "{:?}", report.skipped);
    assert_eq!(report.messages as usize, messages.len());
    let topic = |id: &u32| connections[id][0].as_str();
    summary(
        connections.values().map(|c| c.each_ref().map(|s| s.as_str())),
        messages.iter().map(|(c, t, d)| (topic(c), *t, d.as_slice())),
    )
}

const TOPICS: [[&str; 4]; 5] = [
    [
        "/joint_states",
        "sensor_msgs/JointState",
        "3066dcd76a6cfaef579bd0f34173e9fd",
        "Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n",
    ],
    [
        "/cmd_vel",
        "geometry_msgs/Twist",
        "9f195f881246fdfa2798d1d3eebca84a",
        "Vector3 linear\nVector3 angular\n\n================\nMSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n",
    ],
    [
        "/gripper/closed",
        "std_msgs/Bool",
        "8b94c1b53db61fb6aed406028ad6332a",
        "bool data\n",
    ],
    [
        "/tick",
        "std_msgs/Empty",
        "d41d8cd98f00b204e9800998ecf8427e",
        "",
    ],
    // Declared and never written to: rosbags finds it in the index section only.
    [
        "/silent",
        "std_msgs/String",
        "992ce8a1687cec8c8bd883ec73ca41d1",
        "string data\n",
    ],
];

/// 10,000 messages over the first four topics (empty ones on `/tick`), some sharing a time,
/// two at the edges of ROS time.
fn sample() -> Vec<(usize, i64, Vec<u8>)> {
    let mut out: Vec<(usize, i64, Vec<u8>)> = (0..9998)
        .map(|i: usize| {
            let topic = i % 4;
            let time = 1_700_000_000_000_000_000 + (i as i64 / 3) * 3_333_331;
            let len = match topic {
                0 => 40 + i % 97,
                1 => 48,
                2 => 1,
                _ => 0,
            };
            let data = (0..len).map(|k| (i * 131 + k * 7) as u8).collect();
            (topic, time, data)
        })
        .collect();
    out.push((1, 0, b"at the epoch".to_vec()));
    let end = i64::from(u32::MAX) * 1_000_000_000 + 999_999_999;
    out.push((0, end, b"at the end of ROS time".to_vec()));
    out
}

#[test]
fn rosbags_reads_the_bags_we_write() {
    if !python_with_rosbags() {
        eprintln!("SKIPPED: rosbags not installed and LFDPIPE_SKIP_PEERS is set");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let msgs = sample();
    let expected = summary(
        TOPICS,
        msgs.iter().map(|(t, time, d)| (TOPICS[*t][0], *time, d.as_slice())),
    );
    let mut paths = Vec::new();
    for compression in [Compression::None, Compression::Bz2, Compression::Lz4] {
        let path = dir.path().join(format!("{}.bag", compression.name()));
        let mut w = BagWriter::create(&path, compression, 32 * 1024).unwrap();
        let ids: Vec<u32> = TOPICS
            .iter()
            .map(|[topic, ty, md5, def]| w.add_connection(topic, ty, md5, def))
            .collect();
        for (topic, time, data) in &msgs {
            w.write(ids[*topic], *time, data).unwrap();
        }
        w.finish().unwrap();
        assert_eq!(our_summary(&path), expected, "{compression:?}: our own reader");
        paths.push(path.to_string_lossy().into_owned());
    }

    let args: Vec<&str> = ["read"].into_iter().chain(paths.iter().map(|p| p.as_str())).collect();
    let theirs: Value = serde_json::from_str(&check_script(&args)).unwrap();
    let min = msgs.iter().map(|m| m.1).min().unwrap();
    let max = msgs.iter().map(|m| m.1).max().unwrap();
    for path in &paths {
        let got = &theirs[path.as_str()];
        assert_eq!(got["connections"], expected["connections"], "{path}");
        assert_eq!(got["messages"], expected["messages"], "{path}");
        // These come from our chunk info records.
        assert_eq!(got["message_count"], json!(msgs.len()), "{path}");
        let count = |t: usize| msgs.iter().filter(|m| m.0 == t).count();
        let counts: serde_json::Map<String, Value> = TOPICS
            .iter()
            .enumerate()
            .map(|(i, t)| (t[0].to_string(), json!(count(i))))
            .collect();
        assert_eq!(got["topic_counts"], Value::Object(counts), "{path}");
        assert_eq!(got["start_time"], json!(min), "{path}");
        assert_eq!(got["end_time"], json!(max + 1), "{path}");
    }
}

#[test]
fn we_read_the_bags_rosbags_writes() {
    if !python_with_rosbags() {
        eprintln!("SKIPPED: rosbags not installed and LFDPIPE_SKIP_PEERS is set");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_string_lossy().into_owned();
    let said = check_script(&["write", &out]);
    assert!(said.contains("wrote 3 bags"), "{said}");
    let expected: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("expected.json")).unwrap()).unwrap();
    assert!(expected["messages"].as_array().unwrap().len() > 3000);
    for name in ["none", "bz2", "lz4"] {
        let path = dir.path().join(format!("{name}.bag"));
        assert_eq!(our_summary(&path), expected, "{name}.bag");

        // And with its index gone, as a recorder killed mid-run leaves a bag.
        let mut bytes = std::fs::read(&path).unwrap();
        let key = b"index_pos=";
        let at = bytes.windows(key.len()).position(|w| w == key).unwrap() + key.len();
        bytes[at..at + 8].fill(0);
        let unindexed = dir.path().join(format!("{name}-unindexed.bag"));
        std::fs::write(&unindexed, &bytes).unwrap();
        assert_eq!(our_summary(&unindexed), expected, "{name}.bag without index");
    }
}
