//! Topics lfdpipe cannot decode (`--undecodable fail|skip|raw`), checked against the MCAP
//! conformance suite's own record streams: every conformance message has an encoding no tool
//! decodes (`a`), so `raw` must keep each one's times, sequence and bytes exactly as the suite's
//! `.json` lists them, `skip` must list the topic in the inventory with its count and why, and
//! `fail` must name the topic and the flag and leave the output folder as it was.

use crate::common;
use arrow::array::{Array, BinaryArray, Int64Array, StringArray, TimestampNanosecondArray, UInt32Array};
use lfdpipe_ingest::{IngestOptions, Kept, Undecodable};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn conformance() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/corpora/mcap-conformance");
    if dir.is_dir() {
        return Some(dir);
    }
    assert!(
        std::env::var_os("LFDPIPE_SKIP_CORPORA").is_some(),
        "{} is missing: the MCAP conformance corpus (../shared/corpora) is needed (or set LFDPIPE_SKIP_CORPORA=1)",
        dir.display()
    );
    None
}

/// One message as the suite records it.
#[derive(Debug, PartialEq)]
struct Expected {
    log_time: i64,
    publish_time: i64,
    sequence: u32,
    data: Vec<u8>,
}

fn field<'a>(record: &'a Value, name: &str) -> &'a Value {
    record["fields"]
        .as_array()
        .and_then(|f| f.iter().find(|kv| kv[0] == name))
        .map(|kv| &kv[1])
        .unwrap_or_else(|| panic!("no field {name} in {record}"))
}

fn number(v: &Value) -> i64 {
    v.as_str().and_then(|s| s.parse().ok()).expect("a number as a string")
}

/// The messages of a variant in file order (summary records come after DataEnd and carry none).
fn expected_messages(mcap: &Path) -> Vec<Expected> {
    let json: Value = serde_json::from_str(&std::fs::read_to_string(mcap.with_extension("json")).unwrap()).unwrap();
    json["records"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|r| r["type"] == "Message")
        .map(|r| Expected {
            log_time: number(field(r, "log_time")),
            publish_time: number(field(r, "publish_time")),
            sequence: number(field(r, "sequence")) as u32,
            data: field(r, "data")
                .as_array()
                .unwrap()
                .iter()
                .map(|b| number(b) as u8)
                .collect(),
        })
        .collect()
}

/// The variants whose record streams hold messages.
fn variants_with_messages(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = ["OneMessage", "OneSchemalessMessage", "TenMessages"]
        .iter()
        .flat_map(|d| std::fs::read_dir(dir.join(d)).unwrap())
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    v.sort();
    v
}

fn column<'a, T: 'static>(batch: &'a arrow::array::RecordBatch, name: &str) -> &'a T {
    batch
        .column_by_name(name)
        .unwrap_or_else(|| panic!("no column {name}"))
        .as_any()
        .downcast_ref::<T>()
        .unwrap()
}

#[test]
fn raw_keeps_every_conformance_message_as_the_suite_records_it() {
    let Some(dir) = conformance() else { return };
    let files = variants_with_messages(&dir);
    assert!(
        files.len() >= 100,
        "the conformance corpus is incomplete: {} variants",
        files.len()
    );
    let opts = IngestOptions {
        undecodable: Undecodable::Raw,
        ..Default::default()
    };
    let out = tempfile::tempdir().unwrap();
    for path in &files {
        let ctx = path.file_name().unwrap().to_string_lossy().to_string();
        let summary = lfdpipe_ingest::ingest_recording(path, &ctx, "r", out.path(), &opts, &|_, _| {})
            .unwrap_or_else(|e| panic!("{ctx}: {e}"));
        let want = expected_messages(path);
        assert_eq!(summary.topics.len(), 1, "{ctx}");
        let t = &summary.topics[0];
        assert_eq!(
            (t.kept, t.count as usize, t.definition),
            (Kept::Raw, want.len(), "none"),
            "{ctx}"
        );
        assert!(
            t.reason.as_deref().is_some_and(|r| r.contains("example")),
            "{ctx}: {:?}",
            t.reason
        );
        let table = lfdpipe_table::read_parquet(&out.path().join(t.path.as_ref().unwrap())).unwrap();
        let mut got = Vec::new();
        for b in &table.batches {
            let (log, publish) = (
                column::<TimestampNanosecondArray>(b, "log_time"),
                column::<TimestampNanosecondArray>(b, "publish_time"),
            );
            let (seq, data) = (column::<UInt32Array>(b, "sequence"), column::<BinaryArray>(b, "data"));
            for i in 0..b.num_rows() {
                got.push(Expected {
                    log_time: log.value(i),
                    publish_time: publish.value(i),
                    sequence: seq.value(i),
                    data: data.value(i).to_vec(),
                });
            }
        }
        assert_eq!(got, want, "{ctx}");
    }
}

#[test]
fn an_undecodable_topic_with_messages_fails_naming_it_and_the_flag_and_writes_nothing() {
    let Some(dir) = conformance() else { return };
    let input = dir.join("TenMessages/TenMessages-ch-chx-mx-st-sum.mcap");
    let out = tempfile::tempdir().unwrap();
    std::fs::write(out.path().join("keep.txt"), "a user's file").unwrap();
    let run = common::ingest(&input, out.path(), &[]);
    let err = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(2), "{err}");
    for needle in ["example", "`a`", "--undecodable skip", "--undecodable raw"] {
        assert!(err.contains(needle), "the error should mention {needle}: {err}");
    }
    let left: Vec<_> = std::fs::read_dir(out.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(
        left,
        vec![std::ffi::OsString::from("keep.txt")],
        "a failed ingest leaves DIR as it was"
    );
}

#[test]
fn skip_lists_the_topic_in_the_inventory_with_its_count_and_the_reason() {
    let Some(dir) = conformance() else { return };
    let input = dir.join("TenMessages/TenMessages-ch-chx-mx-st-sum.mcap");
    let want = expected_messages(&input).len();
    let out = tempfile::tempdir().unwrap();
    let run = common::ingest(&input, out.path(), &["--undecodable", "skip"]);
    assert_eq!(run.status.code(), Some(0), "{}", String::from_utf8_lossy(&run.stderr));
    let inv = lfdpipe_table::read_validated(
        &out.path().join("inventory.parquet"),
        &lfdpipe_table::tables::inventory(),
    )
    .unwrap();
    let b = &inv.batches[0];
    assert_eq!(b.num_rows(), 1);
    assert_eq!(column::<StringArray>(b, "topic").value(0), "example");
    assert_eq!(column::<StringArray>(b, "kept").value(0), "skipped");
    assert_eq!(column::<Int64Array>(b, "count").value(0), 0);
    assert_eq!(column::<Int64Array>(b, "skipped").value(0) as usize, want);
    assert!(column::<StringArray>(b, "path").is_null(0));
    let reason = column::<StringArray>(b, "reason").value(0);
    assert!(reason.contains("`a`"), "the reason names the encoding: {reason}");
}

#[test]
fn an_undecodable_topic_without_messages_never_fails_a_recording() {
    if !common::peers_available("mcap") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("quiet.mcap");
    // A recording with a decodable topic that has messages and an undecodable one that has none.
    let script = r#"
import sys
from mcap.writer import Writer
with open(sys.argv[1], "wb") as f:
    w = Writer(f)
    w.start()
    s = w.register_schema(name="std_msgs/String", encoding="ros1msg", data=b"string data\n")
    ok = w.register_channel(topic="/chatter", message_encoding="ros1", schema_id=s)
    w.register_channel(topic="/weird", message_encoding="no-such-encoding", schema_id=0)
    for i in range(3):
        w.add_message(channel_id=ok, log_time=i, publish_time=i, data=(2).to_bytes(4, "little") + b"hi", sequence=i)
    w.finish()
"#;
    let made = Command::new("python3")
        .arg("-c")
        .arg(script)
        .arg(&input)
        .output()
        .unwrap();
    assert!(made.status.success(), "{}", String::from_utf8_lossy(&made.stderr));
    let out = dir.path().join("tables");
    let run = common::ingest(&input, &out, &["--json"]);
    assert_eq!(run.status.code(), Some(0), "{}", String::from_utf8_lossy(&run.stderr));
    let v: Value = serde_json::from_slice(&run.stdout).unwrap();
    let topics = v["recordings"][0]["topics"].as_array().unwrap();
    let by_topic = |t: &str| {
        topics
            .iter()
            .find(|x| x["topic"] == t)
            .unwrap_or_else(|| panic!("{t} in {v}"))
    };
    assert_eq!(
        (
            by_topic("/chatter")["kept"].as_str(),
            by_topic("/chatter")["count"].as_u64()
        ),
        (Some("decoded"), Some(3))
    );
    let weird = by_topic("/weird");
    assert_eq!(weird["kept"], "skipped");
    assert_eq!(weird["count"], 0);
    assert!(
        weird["reason"].as_str().unwrap().starts_with("no messages; "),
        "{weird}"
    );
}
