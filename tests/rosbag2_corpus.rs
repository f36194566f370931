//! rosbag2's own test bags (`../shared/corpora/rosbag2`, read in place; see its README): every
//! bag that rosbags reads is ingested and compared with rosbags' reading (AnyReader and its
//! deserializers) field by field, and with its metadata.yaml's message counts
//! (tests/peers/check_ingest.py, one process for all of them); every bag rosbags cannot read
//! is refused, exit 2, naming the file and the cause, and the checker confirms that rosbags
//! refuses it too. Then a split bag's damaged storage file under `--recover`.

use crate::common;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The bags rosbags cannot read and we refuse (exit 2), each with what our refusal must say
/// besides the bag's name (one of `|`-separated texts: which topic fails first may change),
/// and why neither reads it. The checker confirms that rosbags fails.
const REFUSED: &[(&str, &str, &str)] = &[
    // Service event topics: rosbag2 stores the `.srv` text (request `---` response) as the
    // definition of `pkg/srv/Name_Event`, not the event message's; rosbags cannot parse it.
    ("head+rosbag2_cpp+test+rosbag2_cpp+bags+only_services.mcap", "a service or action definition", "srv text"),
    ("head+rosbag2_cpp+test+rosbag2_cpp+bags+topics_and_services.mcap", "a service or action definition", "srv text"),
    ("head+rosbag2_tests+resources+mcap+bag_with_topics_and_service_events", "a service or action definition", "srv text"),
    // …and in .db3 under the service's name, so the event type has none.
    (
        "head+rosbag2_cpp+test+rosbag2_cpp+bags+topics_and_services.db3",
        "no definition of `example_interfaces/srv/AddTwoInts_Event`",
        "srv text",
    ),
    (
        "head+rosbag2_tests+resources+sqlite3+bag_with_topics_and_service_events",
        "no definition of `test_msgs/srv/BasicTypes_Event`",
        "srv text",
    ),
    // .db3 bags of test_msgs written before Iron, with no definitions: test_msgs is no
    // standard package (neither rosbags' type stores nor our bundled definitions have it).
    ("head+rosbag2_py+test+resources+sqlite3+convert_a", "no definition of `test_msgs/msg/Empty`", "no definitions"),
    ("head+rosbag2_py+test+resources+sqlite3+convert_b", "no definition of `test_msgs/msg/Empty`", "no definitions"),
    ("head+rosbag2_transport+test+resources+sqlite3+rewriter_a", "no definition of `test_msgs/msg/Empty`", "no definitions"),
    ("head+rosbag2_transport+test+resources+sqlite3+rewriter_b", "no definition of `test_msgs/msg/Empty`", "no definitions"),
    ("old+rosbag2_py+test+resources+convert_a", "no definition of `test_msgs/msg/Empty`", "no definitions"),
    ("old+rosbag2_py+test+resources+convert_b", "no definition of `test_msgs/msg/Empty`", "no definitions"),
    ("old+rosbag2_transport+test+resources+rewriter_a", "no definition of `test_msgs/msg/Empty`", "no definitions"),
    ("old+rosbag2_transport+test+resources+rewriter_b", "no definition of `test_msgs/msg/Empty`", "no definitions"),
    ("head+rosbag2_transport+test+resources+sqlite3+test_bag_for_seek", "no definition of `test_msgs/BasicTypes`", "no definitions"),
    // metadata.yaml says `serialization_format: wrong_format` (rosbags refuses that) and the
    // .db3 has no definition of its test_msgs types; the MCAP's channels say it too.
    ("head+rosbag2_tests+resources+sqlite3+wrong_rmw_test", "no definition of `test_msgs/msg/", "wrong format"),
    ("head+rosbag2_tests+resources+mcap+wrong_rmw_test", "unsupported message encoding `wrong_format`", "wrong format"),
    ("old+rosbag2_tests+resources+wrong_rmw_test+wrong_rmw_test.db3", "unsupported message encoding `wrong_format`", "wrong format"),
    // Placeholder definitions (`Parameter[] new_parameters` without Parameter, `uint8 level`
    // for a whole Log): a test of rosbag2's own, not a recording.
    (
        "head+rosbag2_py+test+resources+sqlite3+talker",
        "the definition of `rcl_interfaces/Parameter` is missing|does not match its definition `rcl_interfaces/msg/Log`",
        "placeholders",
    ),
    // metadata.yaml names a fourth storage file that the folder lacks (`--recover` reads the three).
    ("old+ros2bag+reindexing", "names the storage file `reindex_test_3.db3`, which is not in the folder", "file missing"),
];

/// Bags whose reference is the reading of one storage file, and by which tool: rosbags reads
/// none of these folders' messages (it matches the storage file's topics to metadata.yaml's by
/// their QoS profiles, which differ; metadata.yaml's counts are still checked), and
/// test_bag_for_seek's type `test_msgs/BasicTypes` (no `/msg/`) defeats rosbags altogether,
/// so mcap-ros2-support decodes it.
const STORAGE_REFERENCE: &[(&str, &str, &str)] = &[
    (
        "head+rosbag2_py+test+resources+mcap+convert_a",
        "rewriter_a_0.mcap",
        "rosbags",
    ),
    ("head+rosbag2_py+test+resources+mcap+talker", "talker.mcap", "rosbags"),
    (
        "head+rosbag2_transport+test+resources+mcap+rewriter_a",
        "rewriter_a_0.mcap",
        "rosbags",
    ),
    (
        "head+rosbag2_transport+test+resources+mcap+test_bag_for_seek",
        "test_bag_for_seek_0.mcap",
        "mcap",
    ),
];

fn corpus_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/corpora/rosbag2")
}

/// The corpus's bags (folders, and storage files alone), or `None` (said on stderr) where the
/// corpus is absent and LFDPIPE_SKIP_CORPORA is set; absent without it, the test fails.
fn bags() -> Option<Vec<PathBuf>> {
    let dir = corpus_dir();
    if !dir.is_dir() {
        assert!(
            std::env::var_os("LFDPIPE_SKIP_CORPORA").is_some(),
            "the rosbag2 corpus is not at {} (see ../shared/corpora/README.md); set \
             LFDPIPE_SKIP_CORPORA=1 to skip, knowing that nothing is then checked",
            dir.display()
        );
        eprintln!("SKIPPED: {} is absent and LFDPIPE_SKIP_CORPORA is set", dir.display());
        return None;
    }
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect();
    v.sort();
    assert_eq!(
        v.len(),
        41,
        "the corpus has 41 bags (31 at rosbag2's HEAD, 10 from its history)"
    );
    Some(v)
}

fn name(p: &Path) -> String {
    p.file_name().unwrap().to_string_lossy().into_owned()
}

fn ingest(input: &Path, out: &Path, extra: &[&str]) -> Output {
    Command::new(common::bin())
        .arg("ingest")
        .arg(input)
        .arg("--out")
        .arg(out)
        .arg("--json")
        .args(extra)
        .output()
        .unwrap()
}

#[test]
fn every_rosbag2_bag_reads_as_rosbags_reads_it_and_the_rest_is_refused_naming_why() {
    let Some(bags) = bags() else { return };
    if !common::peers_available("rosbags, pyarrow, polars, duckdb") {
        eprintln!("SKIPPED: python peers not installed and LFDPIPE_SKIP_PEERS is set");
        return;
    }
    for bag in REFUSED.iter().map(|r| r.0).chain(STORAGE_REFERENCE.iter().map(|r| r.0)) {
        assert!(bags.iter().any(|b| name(b) == bag), "{bag} is not in the corpus");
    }
    assert_eq!(REFUSED.len(), 19);
    let scratch = tempfile::tempdir().unwrap();
    let mut failures = Vec::new();
    let mut batch = Vec::new();
    for (k, bag) in bags.iter().enumerate() {
        let out = scratch.path().join(format!("out{k}"));
        let run = ingest(bag, &out, &[]);
        let stderr = String::from_utf8_lossy(&run.stderr);
        if let Some((_, cause, why)) = REFUSED.iter().find(|(b, _, _)| *b == name(bag)) {
            // The bag (or its file), the cause, and no panic.
            let says_why = cause.split('|').any(|c| stderr.contains(c));
            if run.status.code() != Some(2) || !stderr.contains(&name(bag)) || !says_why {
                failures.push(format!(
                    "{} ({why}): expected exit 2 naming it and `{cause}`, got {:?}: {stderr}",
                    name(bag),
                    run.status.code()
                ));
            }
            batch.push(serde_json::json!({"recording": bag, "unreadable": true}));
            continue;
        }
        if !run.status.success() {
            failures.push(format!(
                "{}: ingest failed ({:?}): {stderr}",
                name(bag),
                run.status.code()
            ));
            continue;
        }
        // The reference is rosbags' reading, for an MCAP storage file alone too.
        let mut entry = serde_json::json!({"recording": bag, "out": out, "reader": "rosbags"});
        if let Some((_, file, reader)) = STORAGE_REFERENCE.iter().find(|(b, _, _)| *b == name(bag)) {
            entry["reference"] = serde_json::json!(bag.join(file));
            entry["reader"] = serde_json::json!(reader);
        }
        batch.push(entry);
    }
    let batch_file = scratch.path().join("batch.json");
    std::fs::write(&batch_file, serde_json::to_vec(&batch).unwrap()).unwrap();
    let check = Command::new("python3")
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/peers/check_ingest.py"))
        .arg("--batch")
        .arg(&batch_file)
        .output()
        .unwrap();
    let report = String::from_utf8_lossy(&check.stdout);
    if !check.status.success() {
        failures.push(format!(
            "the checker disagrees:\n{report}{}",
            String::from_utf8_lossy(&check.stderr)
        ));
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
    let agree = report.lines().filter(|l| l.starts_with("ok ")).count();
    assert_eq!(agree, bags.len(), "{report}");
}

/// A copy of the corpus's five-file `.db3` bag, without SQLite's side files.
fn split_bag_copy(to: &Path) -> PathBuf {
    let from = corpus_dir().join("head+rosbag2_py+test+resources+sqlite3+wbag");
    let bag = to.join("wbag");
    std::fs::create_dir(&bag).unwrap();
    for f in [
        "metadata.yaml",
        "wbag_0.db3",
        "wbag_1.db3",
        "wbag_2.db3",
        "wbag_3.db3",
        "wbag_4.db3",
    ] {
        std::fs::copy(from.join(f), bag.join(f)).unwrap();
    }
    bag
}

fn summary(run: &Output) -> serde_json::Value {
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let v: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    v["recordings"][0].clone()
}

#[test]
fn recover_keeps_the_intact_files_of_a_split_db3_bag_and_names_the_damaged_one() {
    if bags().is_none() {
        return;
    }
    let scratch = tempfile::tempdir().unwrap();
    let bag = split_bag_copy(scratch.path());
    let whole = summary(&ingest(&bag, &scratch.path().join("whole"), &[]));
    assert_eq!(whole["messages"], 6074);
    let damaged = bag.join("wbag_2.db3");
    let bytes = std::fs::read(&damaged).unwrap();
    // wbag_2.db3 holds 1240 of the bag's 6074 messages.
    for (what, cut) in [("empty", 0), ("cut short", bytes.len() / 2)] {
        std::fs::write(&damaged, &bytes[..cut]).unwrap();
        let strict = ingest(&bag, &scratch.path().join("strict"), &[]);
        let e = String::from_utf8_lossy(&strict.stderr);
        assert_eq!(strict.status.code(), Some(2), "{what}: {e}");
        assert!(
            e.contains("wbag_2.db3") && e.contains(what) && e.contains("--recover"),
            "{what}: {e}"
        );
        let kept = summary(&ingest(&bag, &scratch.path().join("kept"), &["--recover"]));
        let n = kept["messages"].as_u64().unwrap();
        assert!((6074 - 1240..6074).contains(&n), "{what}: kept {n}");
        let counted: u64 = kept["topics"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| t["count"].as_u64().unwrap())
            .sum();
        assert_eq!(counted, n, "{what}");
        let skipped = kept["skipped"].to_string();
        assert!(
            skipped.contains("wbag_2.db3") && skipped.contains(what),
            "{what}: {skipped}"
        );
    }
}
