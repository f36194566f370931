use super::*;
use std::collections::HashSet;
use std::fs;
use std::ops::Range;

/// An event, owned.
#[derive(Debug, Clone, PartialEq)]
enum Got {
    Channel(Channel),
    Message {
        channel: u32,
        time: i64,
        data: Vec<u8>,
        offset: u64,
    },
}

type Msg = (u32, i64, Vec<u8>);

fn collect(path: &Path, recover: bool) -> (Result<ReadReport, ReadError>, Vec<Got>) {
    let mut got = Vec::new();
    let result = read(path, ReadOptions { recover }, &mut |ev: Event<'_>| {
        got.push(match ev {
            Event::Channel(c) => Got::Channel(c.clone()),
            Event::Message(m) => Got::Message {
                channel: m.channel,
                time: m.log_time,
                data: m.data.to_vec(),
                offset: m.offset,
            },
        });
        Ok(())
    });
    (result, got)
}

fn messages(got: &[Got]) -> Vec<Msg> {
    got.iter()
        .filter_map(|g| match g {
            Got::Message {
                channel, time, data, ..
            } => Some((*channel, *time, data.clone())),
            Got::Channel(_) => None,
        })
        .collect()
}

/// Every message's channel comes before it, and no channel comes twice.
fn assert_channels_first(got: &[Got]) {
    let mut seen = HashSet::new();
    for g in got {
        match g {
            Got::Channel(c) => assert!(seen.insert(c.id), "channel {} sent twice", c.id),
            Got::Message { channel, .. } => {
                assert!(seen.contains(channel), "message before its channel")
            }
        }
    }
}

const CONNECTIONS: [(&str, &str, &str, &str); 4] = [
    (
        "/joint_states",
        "sensor_msgs/JointState",
        "3066dcd76a6cfaef579bd0f34173e9fd",
        "Header header\nstring[] name\nfloat64[] position\n",
    ),
    (
        "/cmd_vel",
        "geometry_msgs/Twist",
        "9f195f881246fdfa2798d1d3eebca84a",
        "Vector3 linear\nVector3 angular\n",
    ),
    ("/tick", "std_msgs/Empty", "d41d8cd98f00b204e9800998ecf8427e", ""),
    // Declared, never written to: it exists only in the index section.
    (
        "/silent",
        "std_msgs/String",
        "992ce8a1687cec8c8bd883ec73ca41d1",
        "string data\n",
    ),
];

/// `n` messages on the first three connections; those on `/tick` are empty.
fn sample(n: usize) -> Vec<Msg> {
    (0..n)
        .map(|i| {
            let conn = (i % 3) as u32;
            // Pairs of messages share a time, as messages on different topics do.
            let time = 1_700_000_000_000_000_000 + (i as i64 / 2) * 1_000_037;
            let data = match conn {
                2 => Vec::new(),
                _ => {
                    let mut d = format!("msg-{i:05}-").into_bytes();
                    d.extend((0..i % 50).map(|k| (k * 7 + i) as u8));
                    d
                }
            };
            (conn, time, data)
        })
        .collect()
}

fn write_with(path: &Path, compression: Compression, chunk_bytes: usize, msgs: &[Msg], redeclare: bool) {
    let mut w = BagWriter::create(path, compression, chunk_bytes).unwrap();
    w.redeclare = redeclare;
    for (topic, ty, md5, def) in CONNECTIONS {
        w.add_connection(topic, ty, md5, def);
    }
    for (conn, time, data) in msgs {
        w.write(*conn, *time, data).unwrap();
    }
    w.finish().unwrap();
}

fn write_bag(path: &Path, compression: Compression, chunk_bytes: usize, n: usize) -> Vec<Msg> {
    let msgs = sample(n);
    write_with(path, compression, chunk_bytes, &msgs, true);
    msgs
}

const ALL: [Compression; 3] = [Compression::None, Compression::Bz2, Compression::Lz4];

/// A top-level record: its offset, op and data range.
struct Rec {
    at: usize,
    op: u8,
    header: Range<usize>,
    data: Range<usize>,
}

fn walk(bytes: &[u8]) -> Vec<Rec> {
    let mut at = MAGIC.len();
    let mut out = Vec::new();
    while at < bytes.len() {
        let (header, data, used) = split_record(&bytes[at..]).unwrap();
        let op = Fields::parse(header).unwrap().op().unwrap();
        let header_at = at + 4;
        let data_at = header_at + header.len() + 4;
        out.push(Rec {
            at,
            op,
            header: header_at..header_at + header.len(),
            data: data_at..data_at + data.len(),
        });
        at += used;
    }
    out
}

fn chunks(bytes: &[u8]) -> Vec<Rec> {
    walk(bytes).into_iter().filter(|r| r.op == op::CHUNK).collect()
}

/// For a bag with uncompressed chunks: the file offset where each message record ends.
fn message_ends(bytes: &[u8]) -> Vec<usize> {
    let mut ends = Vec::new();
    for chunk in chunks(bytes) {
        let mut at = 0;
        let inner = &bytes[chunk.data.clone()];
        while at < inner.len() {
            let (header, _, used) = split_record(&inner[at..]).unwrap();
            if Fields::parse(header).unwrap().op().unwrap() == op::MSG_DATA {
                ends.push(chunk.data.start + at + used);
            }
            at += used;
        }
    }
    ends
}

fn record(fields: &[(&str, &[u8])], data: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    put_record_head(&mut out, fields, data.len()).unwrap();
    out.extend_from_slice(data);
    out
}

fn raw_bag(records: &[Vec<u8>]) -> Vec<u8> {
    let mut out = MAGIC.to_vec();
    out.extend(bag_header_record(0, 0, 0).unwrap());
    for r in records {
        out.extend_from_slice(r);
    }
    out
}

fn set_index_pos(bytes: &mut [u8], value: u64) {
    let key = b"index_pos=";
    let at = bytes.windows(key.len()).position(|w| w == key).unwrap() + key.len();
    bytes[at..at + 8].copy_from_slice(&value.to_le_bytes());
}

#[test]
fn round_trip_for_each_compression() {
    let dir = tempfile::tempdir().unwrap();
    for compression in ALL {
        let path = dir.path().join(format!("{}.bag", compression.name()));
        let msgs = write_bag(&path, compression, 1024, 300);
        let (result, got) = collect(&path, false);
        let report = result.unwrap();
        assert_eq!(messages(&got), msgs, "{compression:?}");
        assert_channels_first(&got);
        assert_eq!(report.messages, 300);
        assert_eq!(report.bytes, msgs.iter().map(|m| m.2.len() as u64).sum::<u64>());
        assert!(report.skipped.is_empty() && report.lost_messages == 0);

        let channels: Vec<&Channel> = got
            .iter()
            .filter_map(|g| match g {
                Got::Channel(c) => Some(c),
                Got::Message { .. } => None,
            })
            .collect();
        assert_eq!(channels.len(), CONNECTIONS.len());
        for c in channels {
            let (topic, ty, md5, def) = CONNECTIONS[c.id as usize];
            assert_eq!(c.topic, topic);
            assert_eq!(c.type_name, ty);
            assert_eq!(c.md5sum.as_deref(), Some(md5));
            assert_eq!(c.schema, def.as_bytes());
            assert_eq!(c.encoding, Encoding::Ros1);
            assert_eq!(c.schema_encoding, "ros1msg");
        }

        // Several chunks, and each message's offset is the chunk holding it.
        let bytes = fs::read(&path).unwrap();
        let starts: HashSet<u64> = chunks(&bytes).iter().map(|c| c.at as u64).collect();
        assert!(starts.len() > 3, "{compression:?}: {} chunks", starts.len());
        for g in &got {
            if let Got::Message { offset, .. } = g {
                assert!(starts.contains(offset));
            }
        }
        // The header is 4096 bytes, says where the index is, and what it holds.
        let records = walk(&bytes);
        assert_eq!(records[0].data.end, MAGIC.len() + 8 + BAG_HEADER_SPAN);
        let head = Fields::parse(&bytes[records[0].header.clone()]).unwrap();
        let index_pos = head.u64("index_pos").unwrap() as usize;
        let first_after = records.iter().find(|r| r.at >= index_pos).unwrap();
        assert_eq!((first_after.at, first_after.op), (index_pos, op::CONNECTION));
        assert_eq!(head.u32("conn_count").unwrap(), 4);
        assert_eq!(head.u32("chunk_count").unwrap() as usize, starts.len());
    }
}

#[test]
fn times_at_the_edges_of_ros_time_survive() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("t.bag");
    let max = i64::from(u32::MAX) * 1_000_000_000 + 999_999_999;
    let msgs = vec![(0, 0, vec![1]), (1, max, vec![2]), (0, 999_999_999, vec![])];
    write_with(&path, Compression::None, 1 << 20, &msgs, true);
    let (result, got) = collect(&path, false);
    result.unwrap();
    assert_eq!(messages(&got), msgs);
}

#[test]
fn every_prefix_reads_or_says_truncated() {
    let dir = tempfile::tempdir().unwrap();
    for compression in ALL {
        let path = dir.path().join("full.bag");
        // Small, because every cut reads it twice; still three chunks and more.
        let msgs = write_bag(&path, compression, 200, 10);
        let bytes = fs::read(&path).unwrap();
        let chunk_ends: Vec<usize> = chunks(&bytes).iter().map(|c| c.data.end).collect();
        assert!(chunk_ends.len() >= 3);
        let ends = (compression == Compression::None).then(|| message_ends(&bytes));
        let (_, full) = collect(&path, false);
        let per_chunk: Vec<u64> = chunks(&bytes)
            .iter()
            .map(|c| {
                full.iter()
                    .filter(|g| matches!(g, Got::Message { offset, .. } if *offset == c.at as u64))
                    .count() as u64
            })
            .collect();
        let cut_path = dir.path().join("cut.bag");
        let mut last_recovered = 0;
        for cut in 0..=bytes.len() {
            fs::write(&cut_path, &bytes[..cut]).unwrap();
            let ctx = format!("{compression:?}, cut at {cut} of {}", bytes.len());

            let (strict, got) = collect(&cut_path, false);
            let was_cut = matches!(strict, Err(ReadError::Truncated { .. }));
            let sent = messages(&got);
            assert_eq!(sent[..], msgs[..sent.len()], "{ctx}");
            assert_channels_first(&got);
            if cut == bytes.len() {
                assert_eq!(sent, msgs);
            }

            let (result, got) = collect(&cut_path, true);
            if cut == 0 {
                assert!(matches!(strict, Err(ReadError::NotARecording { .. })));
                assert!(matches!(result, Err(ReadError::NotARecording { .. })));
                continue;
            }
            let report = result.unwrap_or_else(|e| panic!("{ctx}: {e}"));
            let got_msgs = messages(&got);
            match strict {
                Ok(report) => {
                    assert_eq!(report.messages as usize, sent.len(), "{ctx}");
                    assert_eq!(sent, got_msgs, "{ctx}");
                }
                // The error counts what recover keeps, the whole records of a cut chunk too.
                Err(ReadError::Truncated {
                    offset, len, complete, ..
                }) => {
                    assert_eq!(len as usize, cut, "{ctx}");
                    assert!(offset as usize <= cut, "{ctx}");
                    assert_eq!(complete as usize, got_msgs.len(), "{ctx}");
                    assert!(sent.len() <= got_msgs.len(), "{ctx}");
                }
                Err(e) => panic!("{ctx}: {e}"),
            }
            assert_eq!(got_msgs[..], msgs[..got_msgs.len()], "{ctx}");
            assert_channels_first(&got);
            assert!(got_msgs.len() >= last_recovered, "{ctx}");
            last_recovered = got_msgs.len();
            // At least every message of the chunks that are whole.
            let whole: u64 = chunk_ends
                .iter()
                .zip(&per_chunk)
                .filter(|(end, _)| **end <= cut)
                .map(|(_, n)| n)
                .sum();
            assert!(got_msgs.len() as u64 >= whole, "{ctx}");
            // Uncompressed: every message record that is whole, even in a cut chunk.
            if let Some(ends) = &ends {
                let complete = ends.iter().filter(|e| **e <= cut).count();
                assert_eq!(got_msgs.len(), complete, "{ctx}");
            }
            // A cut between records reads as an unindexed bag; any other is noted.
            assert_eq!(report.skipped.len(), usize::from(was_cut), "{ctx}");
        }
    }
}

#[test]
fn flipped_bytes_in_a_compressed_chunk_are_corrupt() {
    let dir = tempfile::tempdir().unwrap();
    for compression in [Compression::Bz2, Compression::Lz4] {
        let path = dir.path().join("ok.bag");
        let msgs = write_bag(&path, compression, 600, 60);
        let bytes = fs::read(&path).unwrap();
        let (_, full) = collect(&path, false);
        let victim = &chunks(&bytes)[1];
        let in_victim: Vec<Got> = full
            .iter()
            .filter(|g| matches!(g, Got::Message { offset, .. } if *offset == victim.at as u64))
            .cloned()
            .collect();
        let lost = messages(&in_victim);
        assert!(!lost.is_empty());
        let kept: Vec<Msg> = msgs.iter().filter(|m| !lost.contains(m)).cloned().collect();

        let span = victim.data.len();
        for k in 0..10 {
            let mut bad = bytes.clone();
            let at = victim.data.start + (span - 1) * k / 9;
            bad[at] ^= 0x5a;
            let bad_path = dir.path().join("bad.bag");
            fs::write(&bad_path, &bad).unwrap();
            let ctx = format!("{compression:?}, byte {at} flipped");

            let (result, _) = collect(&bad_path, false);
            match result {
                Err(ReadError::Corrupt { offset, what, .. }) => {
                    assert_eq!(offset, victim.at as u64, "{ctx}: {what}")
                }
                other => panic!("{ctx}: {other:?}"),
            }
            let (result, got) = collect(&bad_path, true);
            let report = result.unwrap();
            assert_eq!(messages(&got), kept, "{ctx}");
            assert_eq!(report.lost_messages, lost.len() as u64, "{ctx}");
            assert_eq!(report.skipped.len(), 1, "{ctx}");
            assert!(report.skipped[0].starts_with(&format!("byte {}:", victim.at)));
        }
    }
}

#[test]
fn a_chunk_whose_size_field_lies_is_corrupt() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("size.bag");
    write_bag(&path, Compression::None, 600, 30);
    let mut bytes = fs::read(&path).unwrap();
    let victim = &chunks(&bytes)[0];
    let key = b"size=";
    let at = victim.header.start
        + bytes[victim.header.clone()]
            .windows(key.len())
            .position(|w| w == key)
            .unwrap()
        + key.len();
    bytes[at] = bytes[at].wrapping_add(1);
    fs::write(&path, &bytes).unwrap();
    let (result, _) = collect(&path, false);
    assert!(
        matches!(&result, Err(ReadError::Corrupt { offset, .. }) if *offset == victim.at as u64),
        "{result:?}"
    );
    let (result, got) = collect(&path, true);
    let report = result.unwrap();
    assert!(report.lost_messages > 0);
    assert_eq!(messages(&got).len() as u64 + report.lost_messages, 30);
}

#[test]
fn unindexed_bags_read_fully() {
    let dir = tempfile::tempdir().unwrap();
    for compression in ALL {
        let path = dir.path().join("bag.bag");
        let msgs = write_bag(&path, compression, 700, 100);
        let bytes = fs::read(&path).unwrap();
        let mut edited = bytes.clone();
        set_index_pos(&mut edited, 0);
        fs::write(&path, &edited).unwrap();
        let (result, got) = collect(&path, false);
        let report = result.unwrap();
        assert_eq!(messages(&got), msgs);
        assert!(report.skipped.is_empty());
        // An index promised past the end: the file was cut, so it is an error, and recover
        // still reads every message there is.
        for index_pos in [bytes.len() as u64 + 1000, u64::MAX] {
            let mut edited = bytes.clone();
            set_index_pos(&mut edited, index_pos);
            fs::write(&path, &edited).unwrap();
            let (result, _) = collect(&path, false);
            assert!(matches!(result, Err(ReadError::Truncated { .. })), "{result:?}");
            let (result, got) = collect(&path, true);
            assert_eq!(result.unwrap().skipped.len(), 1);
            assert_eq!(messages(&got), msgs);
        }
        // Cut where the index section starts: every message, no error.
        let index_pos = walk(&bytes).iter().find(|r| r.op == op::CONNECTION).unwrap().at;
        fs::write(&path, &bytes[..index_pos]).unwrap();
        let (result, got) = collect(&path, false);
        result.unwrap();
        assert_eq!(messages(&got), msgs);
    }
}

/// ROS declares a connection only in the first chunk that uses it. When that chunk is
/// damaged, the index section still names the connection for the later chunks.
#[test]
fn connections_declared_once_are_found_in_the_index_when_their_chunk_is_lost() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ros.bag");
    let msgs = sample(60);
    write_with(&path, Compression::Bz2, 600, &msgs, false);
    let mut bytes = fs::read(&path).unwrap();
    let first = &chunks(&bytes)[0];
    let (_, full) = collect(&path, false);
    assert_eq!(messages(&full), msgs);
    let in_first = full
        .iter()
        .filter(|g| matches!(g, Got::Message { offset, .. } if *offset == first.at as u64))
        .count();
    let mid = first.data.start + first.data.len() / 2;
    bytes[mid] ^= 0xff;
    fs::write(&path, &bytes).unwrap();

    let (result, got) = collect(&path, true);
    let report = result.unwrap();
    assert_eq!(messages(&got), msgs[in_first..]);
    assert_channels_first(&got);
    assert_eq!(report.lost_messages, in_first as u64);

    // Without the index, the later messages have no connection: counted, not kept.
    set_index_pos(&mut bytes, 0);
    fs::write(&path, &bytes).unwrap();
    let (result, got) = collect(&path, true);
    let report = result.unwrap();
    let kept = messages(&got).len();
    assert_eq!(kept as u64 + report.lost_messages, 60);
    assert!(report
        .skipped
        .iter()
        .any(|s| s.contains("no readable connection record")));
    let (result, _) = collect(&path, false);
    assert!(matches!(result, Err(ReadError::Corrupt { .. })));
}

#[test]
fn files_that_are_not_bags_say_so() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.bag");
    let cases: [(&[u8], &str); 6] = [
        (b"", "empty"),
        (b"hello, world\n", "does not start"),
        (
            b"#ROSBAG V1.3\nwhatever",
            "version 1.3 (`#ROSBAG V1.3`), which lfdpipe does not support",
        ),
        (
            b"#ROSRECORD V1.2\n",
            "version 1.2 (`#ROSRECORD V1.2`), which lfdpipe does not support",
        ),
        (b"#ROSRECORD V1.2\nloggers\n\x01\x00\x00\x00", "version 1.2"),
        (b"\x89PNG\r\n\x1a\n", "does not start"),
    ];
    for (bytes, want) in cases {
        fs::write(&path, bytes).unwrap();
        for recover in [false, true] {
            match collect(&path, recover).0 {
                Err(ReadError::NotARecording { what, .. }) => {
                    assert!(what.contains(want), "{what}")
                }
                other => panic!("{other:?}"),
            }
        }
        // Recognising a recording says the same of an old bag.
        if bytes.starts_with(b"#ROS") {
            match crate::recording::detect(&path) {
                Err(ReadError::NotARecording { what, .. }) => assert!(what.contains(want), "{what}"),
                other => panic!("{other:?}"),
            }
        }
    }
    // An encrypted bag is a bag we cannot read, not corrupt data.
    let mut bytes = MAGIC.to_vec();
    bytes.extend(record(
        &[
            ("op", &[op::BAG_HEADER]),
            ("index_pos", &0u64.to_le_bytes()),
            ("encryptor", b"rosbag/AesCbcEncryptor"),
        ],
        &[b' '; 100],
    ));
    fs::write(&path, &bytes).unwrap();
    match collect(&path, true).0 {
        Err(ReadError::NotARecording { what, .. }) => assert!(what.contains("encrypted")),
        other => panic!("{other:?}"),
    }
}

#[test]
fn impossible_lengths_are_errors_not_allocations() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("big.bag");
    let msgs = write_bag(&path, Compression::Lz4, 1000, 50);
    let good = fs::read(&path).unwrap();

    // A record header length of almost 4 GiB after the last record.
    let mut bytes = good.clone();
    bytes.extend([0xf0, 0xff, 0xff, 0xff]);
    bytes.extend([0u8; 100]);
    fs::write(&path, &bytes).unwrap();
    match collect(&path, false).0 {
        Err(ReadError::Corrupt { offset, .. }) => assert_eq!(offset, good.len() as u64),
        other => panic!("{other:?}"),
    }
    let (result, got) = collect(&path, true);
    assert_eq!(result.unwrap().skipped.len(), 1);
    assert_eq!(messages(&got), msgs);

    // A plausible header length, more than the file holds: the file was cut.
    let mut bytes = good.clone();
    bytes.extend(500u32.to_le_bytes());
    bytes.extend([0u8; 100]);
    fs::write(&path, &bytes).unwrap();
    assert!(matches!(collect(&path, false).0, Err(ReadError::Truncated { .. })));

    // A data length of 4 GiB in a file of a few KiB.
    let mut bytes = good.clone();
    bytes.extend(record(&[("op", &[op::CHUNK_INFO])], &[]));
    let n = bytes.len();
    bytes[n - 4..].copy_from_slice(&u32::MAX.to_le_bytes());
    fs::write(&path, &bytes).unwrap();
    assert!(matches!(collect(&path, false).0, Err(ReadError::Truncated { .. })));

    // A header field whose length overflows its header, in a chunk and at the top level.
    let bad_field = [0xff, 0xff, 0xff, 0xff, b'o', b'p', b'=', 2];
    let mut chunk = Vec::new();
    chunk.extend(8u32.to_le_bytes());
    chunk.extend(bad_field);
    chunk.extend(0u32.to_le_bytes());
    let size = (chunk.len() as u32).to_le_bytes();
    let chunk = record(
        &[("op", &[op::CHUNK]), ("compression", b"none"), ("size", &size)],
        &chunk,
    );
    let mut top = Vec::new();
    top.extend(8u32.to_le_bytes());
    top.extend(bad_field);
    top.extend(0u32.to_le_bytes());
    for bytes in [raw_bag(&[chunk]), raw_bag(&[top])] {
        fs::write(&path, &bytes).unwrap();
        match collect(&path, false).0 {
            Err(ReadError::Corrupt { what, .. }) => {
                assert!(what.contains("overruns"), "{what}")
            }
            other => panic!("{other:?}"),
        }
        let report = collect(&path, true).0.unwrap();
        assert_eq!(report.skipped.len(), 1);
    }
}

#[test]
fn top_level_records_and_unknown_ops_are_read_in_file_order() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("top.bag");
    let conn_data = fields_bytes(&[
        ("type", b"std_msgs/String"),
        ("md5sum", b"992ce8a1687cec8c8bd883ec73ca41d1"),
        ("message_definition", b"string data\n"),
    ])
    .unwrap();
    let time = ros_time(5_000_000_007).unwrap();
    let records = [
        record(
            &[
                ("op", &[op::CONNECTION]),
                ("conn", &7u32.to_le_bytes()),
                ("topic", b"/a"),
            ],
            &conn_data,
        ),
        record(&[("op", &[0x42])], b"from a later format"),
        record(
            &[("op", &[op::MSG_DATA]), ("conn", &7u32.to_le_bytes()), ("time", &time)],
            b"hi",
        ),
    ];
    let bytes = raw_bag(&records);
    fs::write(&path, &bytes).unwrap();
    let (result, got) = collect(&path, false);
    result.unwrap();
    assert_eq!(messages(&got), vec![(7, 5_000_000_007, b"hi".to_vec())]);
    let Got::Message { offset, .. } = got[1] else { panic!() };
    assert_eq!(offset as usize, bytes.len() - records[2].len());
    let Got::Channel(c) = &got[0] else { panic!() };
    assert_eq!((c.topic.as_str(), c.type_name.as_str()), ("/a", "std_msgs/String"));
}

#[test]
fn a_sink_error_stops_the_read() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.bag");
    write_bag(&path, Compression::None, 500, 40);
    let mut seen = 0;
    let result = read(&path, ReadOptions { recover: true }, &mut |ev: Event<'_>| {
        if let Event::Message(_) = ev {
            seen += 1;
            if seen == 5 {
                return Err(ReadError::Other("enough".into()));
            }
        }
        Ok(())
    });
    assert!(matches!(result, Err(ReadError::Other(s)) if s == "enough"));
    assert_eq!(seen, 5);
}

/// Random damage, anywhere: never a panic. Without recover the error names the damage;
/// with it, the read always completes unless the file no longer looks like a bag.
#[test]
fn random_damage_never_panics() {
    let dir = tempfile::tempdir().unwrap();
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    for compression in ALL {
        let path = dir.path().join("ok.bag");
        write_bag(&path, compression, 400, 40);
        let bytes = fs::read(&path).unwrap();
        let bad_path = dir.path().join("bad.bag");
        for round in 0..300 {
            let mut bad = bytes.clone();
            for _ in 0..1 + round % 4 {
                let at = (next() as usize) % bad.len();
                match next() % 3 {
                    0 => bad[at] ^= 1 << (next() % 8),
                    1 => {
                        let end = (at + 4).min(bad.len());
                        let word = (next() as u32).to_le_bytes();
                        bad[at..end].copy_from_slice(&word[..end - at]);
                    }
                    _ => bad.truncate(at.max(MAGIC.len())),
                }
            }
            fs::write(&bad_path, &bad).unwrap();
            let ctx = format!("{compression:?}, round {round}");
            match collect(&bad_path, false).0 {
                Ok(_)
                | Err(ReadError::Truncated { .. })
                | Err(ReadError::Corrupt { .. })
                | Err(ReadError::NotARecording { .. }) => {}
                Err(e) => panic!("{ctx}: {e}"),
            }
            match collect(&bad_path, true).0 {
                Ok(_) | Err(ReadError::NotARecording { .. }) => {}
                Err(e) => panic!("{ctx}: {e}"),
            }
        }
    }
}

/// roslz4, which ROS's own tools decompress with, takes only frames with independent
/// blocks, a content checksum, no block checksums, no content size and a block size id of
/// 4 to 7.
#[test]
fn lz4_frames_are_what_roslz4_accepts() {
    let data: Vec<u8> = (0..3_000_000u32)
        .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
        .collect();
    let frame = Compression::Lz4.compress(&data).unwrap();
    assert_eq!(frame[..4], 0x184D2204u32.to_le_bytes());
    let (flg, bd) = (frame[4], frame[5]);
    assert_eq!(flg, 0b0110_0100, "version 1, independent blocks, content checksum only");
    assert!((4..=7).contains(&(bd >> 4)) && bd & 0x8f == 0, "BD {bd:#x}");
    let mut back = Vec::new();
    lz4_flex::frame::FrameDecoder::new(&frame[..])
        .read_to_end(&mut back)
        .unwrap();
    assert_eq!(back, data);
}

#[test]
fn the_writer_publishes_only_on_finish() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("w.bag");
    let mut w = BagWriter::create(&path, Compression::Lz4, 100).unwrap();
    let c = w.add_connection(
        "/a",
        "std_msgs/String",
        "992ce8a1687cec8c8bd883ec73ca41d1",
        "string data\n",
    );
    for i in 0..100 {
        w.write(c, i * 1000, b"payload").unwrap();
    }
    assert!(!path.exists());
    assert!(w.write(c + 1, 0, b"").is_err(), "unknown connection");
    assert!(w.write(c, -1, b"").is_err(), "before 1970");
    assert!(w.write(c, i64::MAX, b"").is_err(), "after 2106");
    drop(w);
    assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 0, "temporary file left");

    let mut w = BagWriter::create(&path, Compression::None, 100).unwrap();
    w.add_connection(
        "/a",
        "std_msgs/String",
        "992ce8a1687cec8c8bd883ec73ca41d1",
        "string data\n",
    );
    w.finish().unwrap();
    let (result, got) = collect(&path, false);
    assert_eq!(result.unwrap().messages, 0);
    assert_eq!(got.len(), 1, "the connection, from the index section");
    assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1);
}

/// A plain bag of one big chunk cut in its middle: the strict error counts the messages that
/// recover keeps from the chunk's start (it said 0 where recover kept 1,178).
#[test]
fn the_strict_error_counts_the_whole_messages_of_a_cut_chunk() {
    let dir = tempfile::tempdir().unwrap();
    for compression in ALL {
        let path = dir.path().join("one.bag");
        // A chunk of some 2.4 MB: several lz4 and bz2 blocks, of which the cut leaves two.
        let msgs = write_bag(&path, compression, 8 << 20, 30_000);
        let bytes = fs::read(&path).unwrap();
        let chunk = &chunks(&bytes)[0];
        assert_eq!(chunks(&bytes).len(), 1, "{compression:?}");
        let cut = chunk.data.start + chunk.data.len() * 3 / 4;
        fs::write(&path, &bytes[..cut]).unwrap();
        let (result, kept) = collect(&path, true);
        let kept = messages(&kept);
        assert!(result.is_ok());
        assert_eq!(kept[..], msgs[..kept.len()], "{compression:?}");
        assert!(kept.len() > 5000, "{compression:?}: kept {}", kept.len());
        let (result, sent) = collect(&path, false);
        match result {
            Err(ReadError::Truncated { complete, offset, .. }) => {
                assert_eq!(complete, kept.len() as u64, "{compression:?}");
                assert_eq!(offset, chunk.at as u64);
            }
            other => panic!("{compression:?}: {other:?}"),
        }
        assert!(
            sent.is_empty(),
            "{compression:?}: strict sends nothing of the cut chunk"
        );
    }
}

/// The bag minus the chunk records from `from` on, up to the index section, which then starts
/// at `from`: the header still promises every chunk.
fn without_chunks_from(bytes: &[u8], from: usize) -> Vec<u8> {
    let head = Fields::parse(&bytes[walk(bytes)[0].header.clone()]).unwrap();
    let index_pos = head.u64("index_pos").unwrap() as usize;
    let mut out = [&bytes[..from], &bytes[index_pos..]].concat();
    set_index_pos(&mut out, from as u64);
    out
}

/// A bag whose header promises chunks that the file does not hold (rosbags calls its index
/// damaged) is refused naming the mismatch; under recover it warns and reads what is there.
#[test]
fn chunks_promised_by_the_header_but_missing_are_damage() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("promise.bag");
    let msgs = write_bag(&path, Compression::Lz4, 1000, 200);
    let bytes = fs::read(&path).unwrap();
    let all = chunks(&bytes);
    let n = all.len();
    assert!(n > 3);
    let last = all.last().unwrap();
    let (_, full) = collect(&path, false);
    let in_last = full
        .iter()
        .filter(|g| matches!(g, Got::Message { offset, .. } if *offset == last.at as u64))
        .count();
    let cases = [
        (all[0].at, "none".to_string(), 0),
        (last.at, (n - 1).to_string(), msgs.len() - in_last),
    ];
    for (from, holds, kept) in cases {
        let edited = without_chunks_from(&bytes, from);
        fs::write(&path, &edited).unwrap();
        let want = format!("the bag header says the bag holds {n} chunk(s), but the file holds {holds}");
        match collect(&path, false).0 {
            Err(ReadError::Corrupt { what, offset, .. }) => {
                assert!(what.contains(&want), "{what}");
                assert_eq!(offset, MAGIC.len() as u64);
            }
            other => panic!("{other:?}"),
        }
        let (result, got) = collect(&path, true);
        let report = result.unwrap();
        assert_eq!(messages(&got), msgs[..kept]);
        assert_eq!(report.skipped.len(), 1, "{:?}", report.skipped);
        assert!(report.skipped[0].contains(&want), "{}", report.skipped[0]);
        // The connections are still known, from the index section.
        assert_eq!(
            got.iter().filter(|g| matches!(g, Got::Channel(_))).count(),
            CONNECTIONS.len()
        );
    }
}
