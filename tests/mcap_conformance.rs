//! The MCAP conformance suite (`../shared/corpora/mcap-conformance`, read in place): each of its
//! 416 variants against the record stream the suite expects of it (`.json`, the suite's own
//! format: every record in file order, chunks flattened, integers as strings, bytes as arrays of
//! strings). `inspect`, the reader's events and ingest must all say what the suite says.

use lfdpipe_formats::{self as formats, Event, ReadOptions, TopicInfo};
use serde_json::Value;
use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};

/// The suite's variants, or `None` (said on stderr) where the corpus is absent and
/// LFDPIPE_SKIP_CORPORA is set; absent without it, the test fails.
fn variants() -> Option<Vec<PathBuf>> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/corpora/mcap-conformance");
    if !dir.is_dir() {
        assert!(
            std::env::var_os("LFDPIPE_SKIP_CORPORA").is_some(),
            "the MCAP conformance corpus is not at {} (see ../shared/corpora/README.md); set \
             LFDPIPE_SKIP_CORPORA=1 to skip, knowing that nothing is then checked",
            dir.display()
        );
        eprintln!("SKIPPED: {} is absent and LFDPIPE_SKIP_CORPORA is set", dir.display());
        return None;
    }
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .flat_map(|input| std::fs::read_dir(input.unwrap().path()).unwrap())
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    files.sort();
    assert_eq!(files.len(), 416, "the suite has 416 variants");
    Some(files)
}

/// A channel as the suite has it: topic, schema name, message encoding, schema encoding and
/// schema data.
type ExpectedChannel = (String, String, String, String, Vec<u8>);
/// A message: channel, sequence, log time, publish time, data.
type ExpectedMessage = (u32, u32, i64, i64, Vec<u8>);

/// What the suite's `.json` says of a variant.
struct Expected {
    /// The data section's channels, in the order they are first declared.
    channels: Vec<(u32, ExpectedChannel)>,
    messages: Vec<ExpectedMessage>,
    /// The summary section has statistics and repeats every channel and its schema, so that
    /// it can answer `inspect` alone.
    summary_answers: bool,
}

fn field<'a>(record: &'a Value, name: &str) -> &'a Value {
    record["fields"]
        .as_array()
        .unwrap()
        .iter()
        .find(|f| f[0] == name)
        .map(|f| &f[1])
        .unwrap_or_else(|| panic!("no field `{name}` in {record}"))
}

fn int(record: &Value, name: &str) -> i64 {
    field(record, name).as_str().unwrap().parse().unwrap()
}

fn text(record: &Value, name: &str) -> String {
    field(record, name).as_str().unwrap().to_string()
}

fn bytes(record: &Value, name: &str) -> Vec<u8> {
    field(record, name)
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b.as_str().unwrap().parse().unwrap())
        .collect()
}

fn expected(mcap: &Path) -> Expected {
    let v: Value = serde_json::from_slice(&std::fs::read(mcap.with_extension("json")).unwrap()).unwrap();
    let mut schemas: BTreeMap<i64, (String, String, Vec<u8>)> = BTreeMap::new();
    let mut channels = Vec::new();
    let mut seen = HashSet::new();
    let mut messages = Vec::new();
    let (mut in_summary, mut statistics) = (false, false);
    let (mut summary_channels, mut summary_schemas) = (HashSet::new(), HashSet::new());
    let mut channel_schemas = BTreeMap::new();
    for r in v["records"].as_array().unwrap() {
        match (r["type"].as_str().unwrap(), in_summary) {
            ("DataEnd", _) => in_summary = true,
            ("Schema", false) => {
                let s = (text(r, "name"), text(r, "encoding"), bytes(r, "data"));
                schemas.insert(int(r, "id"), s);
            }
            ("Channel", false) => {
                let id = int(r, "id");
                let sid = int(r, "schema_id");
                let (name, encoding, data) = schemas.get(&sid).cloned().unwrap_or_default();
                if seen.insert(id) {
                    let c = (text(r, "topic"), name, text(r, "message_encoding"), encoding, data);
                    channels.push((id as u32, c));
                    channel_schemas.insert(id, sid);
                }
            }
            ("Message", false) => messages.push((
                int(r, "channel_id") as u32,
                int(r, "sequence") as u32,
                int(r, "log_time"),
                int(r, "publish_time"),
                bytes(r, "data"),
            )),
            ("Statistics", true) => statistics = true,
            ("Channel", true) => {
                summary_channels.insert(int(r, "id"));
            }
            ("Schema", true) => {
                summary_schemas.insert(int(r, "id"));
            }
            _ => {}
        }
    }
    let summary_answers = statistics
        && channel_schemas
            .iter()
            .all(|(id, sid)| summary_channels.contains(id) && (*sid == 0 || summary_schemas.contains(sid)));
    Expected {
        channels,
        messages,
        summary_answers,
    }
}

/// The topics `inspect` should list: channels of one topic and type together, sorted.
fn expected_topics(e: &Expected) -> Vec<TopicInfo> {
    let mut topics: BTreeMap<(String, String), TopicInfo> = BTreeMap::new();
    for (id, (topic, type_name, encoding, ..)) in &e.channels {
        let t = topics.entry((topic.clone(), type_name.clone())).or_insert(TopicInfo {
            topic: topic.clone(),
            type_name: type_name.clone(),
            encoding: encoding.clone(),
            count: 0,
            first_log_time: None,
            last_log_time: None,
        });
        for m in e.messages.iter().filter(|m| m.0 == *id) {
            t.count += 1;
            t.first_log_time = Some(t.first_log_time.map_or(m.2, |f| f.min(m.2)));
            t.last_log_time = Some(t.last_log_time.map_or(m.2, |l| l.max(m.2)));
        }
    }
    topics.into_values().collect()
}

/// `inspect` on every variant: the topics, their types (schema names), encodings and counts,
/// and the time range, from the summary where it can answer alone and from a scan where not
/// (it was wrong on 140 variants whose summary lacks the channels or the schemas).
#[test]
fn inspect_says_what_the_suite_expects_of_every_variant() {
    let Some(files) = variants() else { return };
    let mut from_index = 0;
    for path in &files {
        let e = expected(path);
        let ctx = path.file_name().unwrap().to_string_lossy();
        let info = formats::inspect_recording(path).unwrap_or_else(|err| panic!("{ctx}: {err}"));
        assert_eq!(info.format, "mcap", "{ctx}");
        assert!(info.problems.is_empty(), "{ctx}: {:?}", info.problems);
        assert_eq!(info.from_index, e.summary_answers, "{ctx}: answered from the summary");
        from_index += usize::from(info.from_index);
        let want = expected_topics(&e);
        let strip = |t: &[TopicInfo]| -> Vec<(String, String, String, u64)> {
            t.iter()
                .map(|t| (t.topic.clone(), t.type_name.clone(), t.encoding.clone(), t.count))
                .collect()
        };
        assert_eq!(strip(&info.topics), strip(&want), "{ctx}");
        if !info.from_index {
            assert_eq!(info.topics, want, "{ctx}: per-topic times");
        }
        assert_eq!(info.messages, e.messages.len() as u64, "{ctx}");
        let times = || e.messages.iter().map(|m| m.2);
        assert_eq!(
            (info.first_log_time, info.last_log_time),
            (times().min(), times().max()),
            "{ctx}"
        );
    }
    // Both ways are exercised.
    assert!(
        from_index > 50 && from_index < files.len() - 50,
        "{from_index} from the summary"
    );
}

/// The reader's events on every variant: each channel once, before its messages, with its
/// topic, schema and encodings; every message in file order with its channel, sequence, log
/// and publish times and bytes.
#[test]
fn the_reader_sends_every_channel_and_message_the_suite_expects() {
    let Some(files) = variants() else { return };
    for path in &files {
        let e = expected(path);
        let ctx = path.file_name().unwrap().to_string_lossy();
        let mut channels = Vec::new();
        let mut messages = Vec::new();
        let report = formats::read_mcap(path, ReadOptions::default(), &mut |ev: Event<'_>| {
            match ev {
                Event::Channel(c) => channels.push((
                    c.id,
                    (
                        c.topic.clone(),
                        c.type_name.clone(),
                        c.encoding.name().to_string(),
                        c.schema_encoding.clone(),
                        c.schema.clone(),
                    ),
                )),
                Event::Message(m) => messages.push((
                    m.channel,
                    m.sequence.expect("MCAP messages have a sequence"),
                    m.log_time,
                    m.publish_time,
                    m.data.to_vec(),
                )),
            }
            Ok(())
        })
        .unwrap_or_else(|err| panic!("{ctx}: {err}"));
        assert_eq!(channels, e.channels, "{ctx}");
        assert_eq!(messages, e.messages, "{ctx}");
        assert_eq!(report.messages, e.messages.len() as u64, "{ctx}");
        assert!(report.skipped.is_empty(), "{ctx}: {:?}", report.skipped);
    }
}

/// Ingest on every variant, as far as it goes today: every conformance message has an encoding
/// that lfdpipe cannot decode (`a`, `text`), so a variant with messages is refused naming the
/// topic and encoding, and under `--recover` the topic is skipped, saying why, while the read
/// still counts every message; no table is written. Variants without messages ingest cleanly.
/// (Once `--undecodable raw` keeps such topics, their tables' log_time, publish_time and
/// sequence columns belong here, against `Expected::messages`.)
#[test]
fn ingest_refuses_the_suites_undecodable_topics_and_counts_their_messages() {
    let Some(files) = variants() else { return };
    let out = tempfile::tempdir().unwrap();
    let strict = lfdpipe_ingest::IngestOptions::default();
    let recover = lfdpipe_ingest::IngestOptions {
        recover: true,
        ..Default::default()
    };
    let quiet = |_: u64, _: u64| {};
    let tables = || -> usize {
        std::fs::read_dir(out.path().join("r"))
            .map(|d| {
                d.filter(|e| e.as_ref().unwrap().path().extension().is_some_and(|x| x == "parquet"))
                    .count()
            })
            .unwrap_or(0)
    };
    for path in &files {
        let e = expected(path);
        let ctx = path.file_name().unwrap().to_string_lossy();
        let ingest = |opts| lfdpipe_ingest::ingest_recording(path, &ctx, "r", out.path(), opts, &quiet);
        match (ingest(&strict), e.channels.first()) {
            (Ok(_), None) => assert_eq!(tables(), 0, "{ctx}"),
            (Err(err), Some((_, (topic, _, encoding, ..)))) => {
                let err = err.to_string();
                assert!(
                    err.contains(&format!("`{topic}`")) && err.contains(&format!("encoding `{encoding}`")),
                    "{ctx}: {err}"
                );
            }
            (Ok(_), Some(_)) => panic!("{ctx}: ingested an undecodable topic"),
            (Err(err), None) => panic!("{ctx}: {err}"),
        }
        let s = ingest(&recover).unwrap_or_else(|err| panic!("{ctx}: {err}"));
        assert_eq!(tables(), 0, "{ctx}");
        assert_eq!(s.report.messages, e.messages.len() as u64, "{ctx}");
        let skipped = s
            .skipped
            .iter()
            .filter(|w| w.contains("unsupported message encoding"))
            .count();
        assert_eq!(skipped, e.channels.len(), "{ctx}: {:?}", s.skipped);
    }
}

/// The CLI prints what `inspect` found, here for a variant whose summary has statistics but
/// neither channels nor schemas (it said no topics and no messages).
#[test]
fn the_cli_inspects_a_variant_whose_summary_cannot_answer() {
    let Some(files) = variants() else { return };
    let path = files
        .iter()
        .find(|p| p.ends_with("TenMessages/TenMessages-ch-chx-mx-st-sum.mcap"))
        .unwrap();
    let run = std::process::Command::new(crate::common::bin())
        .arg("inspect")
        .arg(path)
        .arg("--json")
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let v: Value = serde_json::from_slice(&run.stdout).unwrap();
    assert_eq!(v["messages"], 10, "{v}");
    assert_eq!(v["from_index"], false, "{v}");
    assert_eq!(v["topics"][0]["topic"], "example", "{v}");
    assert_eq!(v["topics"][0]["type"], "Example", "{v}");
    assert_eq!(
        (v["first_log_time"].as_i64(), v["last_log_time"].as_i64()),
        (Some(0), Some(9)),
        "{v}"
    );
}
