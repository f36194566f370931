//! Bad input never panics and never loses data silently: truncated files, corrupt chunks and
//! messages that do not match their definition give errors naming the file, topic and offset,
//! and `--recover` keeps every complete message.

use crate::common;
use lfdpipe_formats::ReadError;
use lfdpipe_formats::{self as formats, Format};
use lfdpipe_formats::{Event, ReadOptions};
use std::path::{Path, PathBuf};
use std::process::Command;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/recordings")
        .join(name)
}

/// Messages read from `path` (recover or not), or the error.
fn count(path: &Path, format: Format, recover: bool) -> Result<u64, ReadError> {
    let mut n = 0u64;
    let mut sink = |ev: Event<'_>| -> Result<(), ReadError> {
        if let Event::Message(_) = ev {
            n += 1;
        }
        Ok(())
    };
    formats::read_recording(path, format, ReadOptions { recover }, &mut sink)?;
    Ok(n)
}

fn prefixes_never_panic(name: &str, format: Format, total: u64, step: usize) {
    let bytes = std::fs::read(fixture(name)).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let cut = dir.path().join(name);
    let mut last = 0;
    let mut k = 0;
    while k <= bytes.len() {
        std::fs::write(&cut, &bytes[..k]).unwrap();
        let recovered = count(&cut, format, true);
        match count(&cut, format, false) {
            Ok(n) => assert_eq!(
                n, total,
                "{name}: a prefix of {k} bytes read without error must be whole"
            ),
            Err(ReadError::Truncated { complete, .. }) => {
                assert!(complete <= total);
                // The error's count is what --recover keeps.
                assert_eq!(Some(complete), recovered.as_ref().ok().copied(), "{name}: prefix {k}");
            }
            Err(ReadError::NotARecording { .. }) => assert!(k < 16, "{name}: {k} bytes"),
            Err(e) => panic!("{name}: prefix {k}: unexpected error {e}"),
        }
        if let Ok(n) = recovered {
            assert!(
                n >= last,
                "{name}: recover kept {n} messages from {k} bytes but {last} from fewer"
            );
            last = n;
        }
        k += step;
    }
    std::fs::write(&cut, &bytes).unwrap();
    assert_eq!(count(&cut, format, true).unwrap(), total);
}

#[test]
fn every_prefix_of_an_mcap_file_is_an_error_or_its_complete_messages() {
    prefixes_never_panic("ros2_zstd.mcap", Format::Mcap, 34, 7);
    prefixes_never_panic("ros2_unchunked.mcap", Format::Mcap, 34, 11);
}

#[test]
fn every_prefix_of_a_ros1_bag_is_an_error_or_its_complete_messages() {
    prefixes_never_panic("ros1_bz2.bag", Format::Ros1Bag, 34, 13);
    prefixes_never_panic("ros1_plain.bag", Format::Ros1Bag, 34, 17);
}

#[test]
fn a_corrupt_mcap_chunk_is_named_and_skipped_under_recover() {
    let mut bytes = std::fs::read(fixture("ros2_lz4.mcap")).unwrap();
    // Damage the middle of the file: inside a compressed chunk.
    let mid = bytes.len() / 2;
    for b in &mut bytes[mid..mid + 16] {
        *b ^= 0x5a;
    }
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("damaged.mcap");
    std::fs::write(&f, &bytes).unwrap();
    match count(&f, Format::Mcap, false) {
        Err(ReadError::Corrupt { offset, .. }) => assert!(offset > 0),
        Err(ReadError::Truncated { .. }) => {} // the damage hit a record length
        other => panic!("expected a corrupt-data error, got {other:?}"),
    }
    let kept = count(&f, Format::Mcap, true).unwrap();
    assert!(kept > 0 && kept < 34, "kept {kept}");
}

#[test]
fn truncated_recording_exits_2_without_recover_and_keeps_messages_with_it() {
    let bytes = std::fs::read(fixture("ros1_lz4.bag")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("cut.bag");
    std::fs::write(&f, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let out_dir = dir.path().join("out");
    let run = Command::new(common::bin())
        .arg("ingest")
        .arg(&f)
        .arg("--out")
        .arg(&out_dir)
        .output()
        .unwrap();
    assert_eq!(run.status.code(), Some(2));
    let e = String::from_utf8_lossy(&run.stderr);
    assert!(
        e.contains("cut.bag") && e.contains("cut short") && e.contains("complete message"),
        "{e}"
    );
    assert!(!out_dir.join("cut").exists(), "nothing half-written is left behind");
    let run = Command::new(common::bin())
        .arg("ingest")
        .arg(&f)
        .arg("--out")
        .arg(&out_dir)
        .arg("--recover")
        .arg("--json")
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let v: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    let kept = v["recordings"][0]["messages"].as_u64().unwrap();
    assert!(kept > 0 && kept < 34, "{v}");
    assert!(
        !v["recordings"][0]["skipped"].as_array().unwrap().is_empty(),
        "what was skipped is reported: {v}"
    );
}

/// An MCAP file whose definition says `float64 x` but whose messages hold 4 bytes.
fn mismatched_mcap(path: &Path) {
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::Writer::new(file).unwrap();
    let schema = w.add_schema("p/msg/X", "ros2msg", b"float64 x").unwrap();
    let ch = w.add_channel(schema, "/x", "cdr", &Default::default()).unwrap();
    let good = schema; // second channel, correct data
    let ok_ch = w.add_channel(good, "/ok", "cdr", &Default::default()).unwrap();
    for i in 0..10u32 {
        let header = mcap::records::MessageHeader {
            channel_id: ch,
            sequence: i,
            log_time: i as u64,
            publish_time: i as u64,
        };
        let data: Vec<u8> = if i == 3 {
            vec![0, 1, 0, 0, 1, 2, 3, 4]
        } else {
            [vec![0, 1, 0, 0], (i as f64).to_le_bytes().to_vec()].concat()
        };
        w.write_to_known_channel(&header, &data).unwrap();
        let header = mcap::records::MessageHeader {
            channel_id: ok_ch,
            ..header
        };
        w.write_to_known_channel(&header, &[vec![0, 1, 0, 0], 1.5f64.to_le_bytes().to_vec()].concat())
            .unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn a_message_that_does_not_match_its_definition_is_named_and_counted_under_recover() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("bad.mcap");
    mismatched_mcap(&f);
    let out = dir.path().join("out");
    let run = Command::new(common::bin())
        .arg("ingest")
        .arg(&f)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(run.status.code(), Some(2));
    let e = String::from_utf8_lossy(&run.stderr);
    assert!(
        e.contains("bad.mcap") && e.contains("topic `/x`") && e.contains("at byte") && e.contains("p/msg/X"),
        "{e}"
    );
    let run = Command::new(common::bin())
        .arg("ingest")
        .arg(&f)
        .arg("--out")
        .arg(&out)
        .arg("--recover")
        .arg("--json")
        .output()
        .unwrap();
    assert!(run.status.success());
    let v: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    let topics = v["recordings"][0]["topics"].as_array().unwrap();
    let x = topics.iter().find(|t| t["topic"] == "/x").unwrap();
    assert_eq!(
        (x["count"].as_u64(), x["decode_errors"].as_u64()),
        (Some(9), Some(1)),
        "{x}"
    );
    let ok = topics.iter().find(|t| t["topic"] == "/ok").unwrap();
    assert_eq!(ok["count"], 10);
    // The inventory carries the count of skipped messages too.
    let inv =
        lfdpipe_table::read_validated(&out.join("inventory.parquet"), &lfdpipe_table::tables::inventory()).unwrap();
    assert_eq!(inv.num_rows(), 2);
}

/// Inputs that fuzzing found to crash earlier readers (the `mcap` crate's parsers panicked or
/// tried to allocate petabytes on them); kept as regression cases.
#[test]
fn inputs_found_by_fuzzing_are_errors_not_crashes() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/damaged");
    let mut n = 0;
    for (sub, format) in [("mcap", Format::Mcap), ("ros1bag", Format::Ros1Bag)] {
        let Ok(entries) = std::fs::read_dir(dir.join(sub)) else {
            continue;
        };
        for e in entries {
            let p = e.unwrap().path();
            let _ = count(&p, format, false);
            let _ = count(&p, format, true);
            n += 1;
        }
    }
    assert!(n >= 4, "fixtures/damaged holds the inputs fuzzing found");
}

/// Cut in the middle, each fixture's strict error says how many complete messages there are
/// before the cut, and `--recover` keeps exactly that many (a plain bag said 0 and kept 1,178:
/// the error did not count the whole records of the cut chunk).
#[test]
fn the_strict_errors_count_is_what_recover_keeps() {
    let dir = tempfile::tempdir().unwrap();
    let fixtures = [
        "ros1_plain.bag",
        "ros1_lz4.bag",
        "ros1_bz2.bag",
        "ros1_zstd.mcap",
        "ros1_lz4.mcap",
        "ros2_zstd.mcap",
        "ros2_lz4.mcap",
        "ros2_unchunked.mcap",
    ];
    let mut counted = Vec::new();
    for name in fixtures {
        let bytes = std::fs::read(fixture(name)).unwrap();
        let cut = dir.path().join(name);
        std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
        let out = dir.path().join("out");
        let run = common::ingest(&cut, &out, &[]);
        assert_eq!(run.status.code(), Some(2), "{name}");
        let e = String::from_utf8_lossy(&run.stderr);
        let said: u64 = e
            .split(" complete message(s)")
            .next()
            .and_then(|s| s.rsplit(' ').next())
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("{name}: {e}"));
        let run = common::ingest(&cut, &out, &["--recover", "--json"]);
        assert!(run.status.success(), "{name}: {}", String::from_utf8_lossy(&run.stderr));
        let v: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
        assert_eq!(v["recordings"][0]["messages"].as_u64(), Some(said), "{name}: {e}\n{v}");
        counted.push((name, said));
    }
    // Every fixture but bz2's (whose one block is cut) keeps something before its middle.
    for (name, said) in counted {
        assert!(said > 0 || name == "ros1_bz2.bag", "{name}: {said}");
    }
}

/// A `#ROSRECORD V1.2` bag (ROS before 2010) is refused with exit 2 naming its version, by
/// ingest and inspect alike; it was "unknown file format".
#[test]
fn a_version_1_2_bag_is_named_and_refused() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("old.bag");
    let mut bytes = b"#ROSRECORD V1.2\n".to_vec();
    bytes.extend(b"\x17\x00\x00\x00topic=/chatter\x00type=std_msgs/String");
    std::fs::write(&bag, &bytes).unwrap();
    for run in [
        common::ingest(&bag, &dir.path().join("out"), &[]),
        common::ingest(&bag, &dir.path().join("out"), &["--recover"]),
        Command::new(common::bin()).arg("inspect").arg(&bag).output().unwrap(),
    ] {
        assert_eq!(run.status.code(), Some(2));
        let e = String::from_utf8_lossy(&run.stderr);
        assert!(
            e.contains("old.bag") && e.contains("format version 1.2") && e.contains("does not support"),
            "{e}"
        );
    }
}

/// The value of header field `name` in a ROS 1 record header.
fn header_field<'a>(mut header: &'a [u8], name: &str) -> Option<&'a [u8]> {
    while header.len() >= 4 {
        let n = u32::from_le_bytes(header[..4].try_into().unwrap()) as usize;
        let field = &header[4..4 + n];
        if let Some(v) = field.strip_prefix(format!("{name}=").as_bytes()) {
            return Some(v);
        }
        header = &header[4 + n..];
    }
    None
}

/// A fixture bag without its chunks: the bag header, then the index section (connections and
/// chunk infos), which the header says starts right there, and still promises every chunk.
fn bag_without_chunks(name: &str) -> Vec<u8> {
    let bytes = std::fs::read(fixture(name)).unwrap();
    let mut at = b"#ROSBAG V2.0\n".len();
    let (mut first_chunk, mut index_pos) = (None, 0);
    while at < bytes.len() {
        let u32_at = |i: usize| u32::from_le_bytes(bytes[i..i + 4].try_into().unwrap()) as usize;
        let hlen = u32_at(at);
        let header = &bytes[at + 4..at + 4 + hlen];
        match header_field(header, "op") {
            Some([0x03]) => {
                index_pos = u64::from_le_bytes(header_field(header, "index_pos").unwrap().try_into().unwrap()) as usize;
                assert!(u32::from_le_bytes(header_field(header, "chunk_count").unwrap().try_into().unwrap()) > 0);
            }
            Some([0x05]) => {
                first_chunk.get_or_insert(at);
            }
            _ => {}
        }
        at += 8 + hlen + u32_at(at + 4 + hlen);
    }
    let first_chunk = first_chunk.unwrap();
    let mut out = [&bytes[..first_chunk], &bytes[index_pos..]].concat();
    let key = b"index_pos=";
    let k = out.windows(key.len()).position(|w| w == key).unwrap() + key.len();
    out[k..k + 8].copy_from_slice(&(first_chunk as u64).to_le_bytes());
    out
}

/// A bag whose header promises chunks that it does not hold exited 0 with nothing said
/// (rosbags calls its index damaged): it is refused naming the mismatch, and under `--recover`
/// read for what is there with a warning.
#[test]
fn a_bag_missing_the_chunks_its_header_promises_is_refused_or_warned_about() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("hollow.bag");
    std::fs::write(&bag, bag_without_chunks("ros1_lz4.bag")).unwrap();
    let out = dir.path().join("out");
    let run = common::ingest(&bag, &out, &[]);
    assert_eq!(run.status.code(), Some(2));
    let e = String::from_utf8_lossy(&run.stderr);
    assert!(
        e.contains("hollow.bag") && e.contains("chunk(s), but the file holds none") && e.contains("--recover"),
        "{e}"
    );
    let run = common::ingest(&bag, &out, &["--recover"]);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let e = String::from_utf8_lossy(&run.stderr);
    assert!(e.contains("warning:") && e.contains("the file holds none"), "{e}");
    let run = common::ingest(&bag, &out, &["--recover", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    assert_eq!(v["recordings"][0]["messages"], 0, "{v}");
}

/// A run that fails leaves the output folder as it was: a user's file stays, and nothing of
/// the recordings that did read (before the damaged one) is left, not even the folder itself
/// when the run made it.
#[test]
fn a_failed_ingest_leaves_the_output_folder_as_it_was() {
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/recordings");
    let dir = tempfile::tempdir().unwrap();
    let bytes = std::fs::read(fixtures.join("ros1_plain.bag")).unwrap();
    let cut = dir.path().join("cut.bag");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let out = dir.path().join("out");
    std::fs::create_dir(&out).unwrap();
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    let run = Command::new(common::bin())
        .arg("ingest")
        .arg(fixtures.join("ros2_zstd.mcap"))
        .arg(fixtures.join("ros1_lz4.bag"))
        .arg(&cut)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(run.status.code(), Some(2), "{}", String::from_utf8_lossy(&run.stderr));
    let left: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(left, vec![std::ffi::OsString::from("notes.txt")]);
    let fresh = dir.path().join("fresh");
    let run = common::ingest(&cut, &fresh, &[]);
    assert_eq!(run.status.code(), Some(2));
    assert!(!fresh.exists(), "a failed run removes the folder it made");
}

/// `--topics` with a topic no recording has is refused, naming it and listing the topics
/// there are, and writes nothing.
#[test]
fn a_topic_no_recording_has_is_refused_listing_the_topics() {
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/recordings");
    let out = tempfile::tempdir().unwrap();
    let run = common::ingest(
        &fixtures.join("ros2_zstd.mcap"),
        &out.path().join("t"),
        &["--topics", "/odm"],
    );
    let err = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(2), "{err}");
    assert!(err.contains("`/odm`") && err.contains("/odom"), "{err}");
    assert!(!out.path().join("t").exists());
    let run = common::ingest(
        &fixtures.join("ros2_zstd.mcap"),
        &out.path().join("t"),
        &["--topics", "/odom"],
    );
    assert_eq!(run.status.code(), Some(0), "{}", String::from_utf8_lossy(&run.stderr));
}

/// A folder with no recordings in it is refused, naming it and what lfdpipe reads; a missing
/// file is named once, with no cause said twice.
#[test]
fn a_folder_without_recordings_and_a_missing_file_are_refused_naming_them() {
    let dir = tempfile::tempdir().unwrap();
    let empty = dir.path().join("last_week");
    std::fs::create_dir(&empty).unwrap();
    std::fs::write(empty.join("notes.txt"), "no bags here").unwrap();
    let out = dir.path().join("out");
    let run = common::ingest(&empty, &out, &[]);
    let err = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(2), "{err}");
    assert!(
        err.contains("last_week") && err.contains("no recordings") && err.contains(".mcap"),
        "{err}"
    );
    assert!(!out.exists(), "nothing written");
    let run = common::ingest(&dir.path().join("nothere.bag"), &out, &[]);
    let err = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(2), "{err}");
    assert!(err.contains("nothere.bag"), "{err}");
    assert_eq!(err.matches("no such file or directory").count(), 1, "{err}");
}

/// Inputs that share a stem (a bag file and a bag folder) get folders named by their whole
/// names; inputs that do not keep their stems.
#[test]
fn inputs_that_share_a_stem_are_named_by_their_whole_names() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("tf_example.bag");
    std::fs::copy(fixture("ros1_plain.bag"), &bag).unwrap();
    let folder = dir.path().join("tf_example");
    std::fs::create_dir(&folder).unwrap();
    for e in std::fs::read_dir(fixture("ros2_db3")).unwrap() {
        let e = e.unwrap();
        let name = e.file_name().to_string_lossy().replace("ros2_db3", "tf_example");
        std::fs::copy(e.path(), folder.join(name)).unwrap();
    }
    let yaml = folder.join("metadata.yaml");
    let text = std::fs::read_to_string(&yaml)
        .unwrap()
        .replace("ros2_db3", "tf_example");
    std::fs::write(&yaml, text).unwrap();
    let other = dir.path().join("run2.mcap");
    std::fs::copy(fixture("ros2_zstd.mcap"), &other).unwrap();
    let out = dir.path().join("out");
    let run = Command::new(common::bin())
        .arg("ingest")
        .args([&bag, &folder, &other])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(run.status.code(), Some(0), "{}", String::from_utf8_lossy(&run.stderr));
    let mut names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["inventory.parquet", "run2", "tf_example", "tf_example.bag"]);
}

/// Ctrl-C (SIGINT) in the middle of a recording: exit 130, a line saying what was stopped and
/// that nothing was kept, and the output folder as it was.
#[test]
fn ctrl_c_stops_ingest_saying_what_it_stopped_and_keeps_nothing() {
    let dir = tempfile::tempdir().unwrap();
    // Enough messages that reading them takes a while: the signal comes while the staging
    // folder exists, i.e. in the middle of the read.
    let bag = dir.path().join("long.bag");
    let mut w = lfdpipe_formats::BagWriter::create(&bag, lfdpipe_formats::Compression::None, 1 << 20).unwrap();
    let conn = w.add_connection("/n", "std_msgs/Int32", "da5909fbe378aeaf85e547e830cc1bb7", "int32 data");
    for i in 0..3_000_000i64 {
        w.write(conn, 1_000_000_000 + i * 1000, &(i as i32).to_le_bytes())
            .unwrap();
    }
    w.finish().unwrap();
    let out = dir.path().join("out");
    std::fs::create_dir(&out).unwrap();
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    let mut child = Command::new(common::bin())
        .arg("ingest")
        .arg(&bag)
        .arg("--out")
        .arg(&out)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let staging = || {
        std::fs::read_dir(&out)
            .unwrap()
            .any(|e| e.unwrap().file_name().to_string_lossy().starts_with(".long.tmp"))
    };
    while !staging() && child.try_wait().unwrap().is_none() {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let run = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(130), "{err}");
    assert!(
        err.contains("interrupted") && err.contains("long.bag") && err.contains("again"),
        "{err}"
    );
    let left: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(left, vec![std::ffi::OsString::from("notes.txt")]);
}
