//! Every fixture recording (written by rosbags, mcap-ros1-support and mcap-ros2-support; see
//! fixtures/recordings/README.md) is ingested, and the independent tools' own decoding is
//! compared with our Parquet output field by field (tests/peers/check_ingest.py).

use crate::common;
use std::path::{Path, PathBuf};
use std::process::Command;

fn fixtures() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/recordings");
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "bag" || e == "mcap") || p.join("metadata.yaml").exists())
        // The JSON and protobuf recordings have their own checker (below).
        .filter(|p| !["json.mcap", "protobuf.mcap"].contains(&p.file_name().and_then(|n| n.to_str()).unwrap_or("")))
        .collect();
    v.sort();
    v
}

#[test]
fn every_fixture_decodes_exactly_as_the_independent_tools_decode_it() {
    if !common::peers_available("rosbags, mcap, mcap_ros1, mcap_ros2, pyarrow") {
        eprintln!("SKIPPED: python peers not installed and LFDPIPE_SKIP_PEERS is set");
        return;
    }
    let files = fixtures();
    assert!(files.len() >= 12, "fixtures/recordings is incomplete: {files:?}");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/peers/check_ingest.py");
    let mut failures = Vec::new();
    for f in &files {
        let out = tempfile::tempdir().unwrap();
        let run = Command::new(common::bin())
            .arg("ingest")
            .arg(f)
            .arg("--out")
            .arg(out.path())
            .arg("--json")
            .output()
            .unwrap();
        if !run.status.success() {
            failures.push(format!(
                "{}: ingest failed: {}",
                f.display(),
                String::from_utf8_lossy(&run.stderr)
            ));
            continue;
        }
        let check = Command::new("python3")
            .arg(&script)
            .arg(f)
            .arg(out.path())
            .output()
            .unwrap();
        if !check.status.success() {
            failures.push(format!(
                "{}: differs from the peers:\n{}{}",
                f.display(),
                String::from_utf8_lossy(&check.stdout),
                String::from_utf8_lossy(&check.stderr)
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

#[test]
fn the_bundled_definitions_are_used_when_a_db3_bag_has_none() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/recordings/ros2_db3_nodefs");
    let out = tempfile::tempdir().unwrap();
    let run = Command::new(common::bin())
        .arg("ingest")
        .arg(&dir)
        .arg("--out")
        .arg(out.path())
        .arg("--json")
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let v: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    let topics = v["recordings"][0]["topics"].as_array().unwrap();
    assert!(!topics.is_empty());
    assert!(topics.iter().all(|t| t["definition"] == "bundled"), "{topics:?}");
}

#[test]
fn inspect_lists_topics_counts_and_time_range() {
    for name in ["ros2_zstd.mcap", "ros1_bz2.bag", "ros2_db3"] {
        let f = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("fixtures/recordings")
            .join(name);
        let out = Command::new(common::bin())
            .arg("inspect")
            .arg(&f)
            .arg("--json")
            .output()
            .unwrap();
        assert!(out.status.success(), "{name}: {}", String::from_utf8_lossy(&out.stderr));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(v["messages"], 34, "{name}: {v}");
        assert_eq!(v["topics"].as_array().unwrap().len(), 8, "{name}");
        assert!(
            v["first_log_time"].as_i64().unwrap() < v["last_log_time"].as_i64().unwrap(),
            "{name}"
        );
        if name.ends_with(".mcap") {
            assert_eq!(v["from_index"], true, "{name}: an MCAP with a summary answers from it");
        }
    }
}

#[test]
fn a_file_that_is_no_recording_exits_2_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("notes.bag");
    std::fs::write(&f, "just some text").unwrap();
    let out = Command::new(common::bin())
        .arg("ingest")
        .arg(&f)
        .arg("--out")
        .arg(dir.path().join("o"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("notes.bag") && e.contains("not a recording"), "{e}");
}

#[test]
fn json_and_protobuf_channels_decode_as_the_mcap_and_protobuf_packages_decode_them() {
    if !common::peers_available("rosbags, mcap, mcap_ros1, mcap_ros2, pyarrow") {
        eprintln!("SKIPPED: python peers not installed and LFDPIPE_SKIP_PEERS is set");
        return;
    }
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/peers/check_json_protobuf.py");
    for name in ["json.mcap", "protobuf.mcap"] {
        let f = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("fixtures/recordings")
            .join(name);
        let out = tempfile::tempdir().unwrap();
        let run = Command::new(common::bin())
            .arg("ingest")
            .arg(&f)
            .arg("--out")
            .arg(out.path())
            .output()
            .unwrap();
        assert!(run.status.success(), "{name}: {}", String::from_utf8_lossy(&run.stderr));
        let check = Command::new("python3")
            .arg(&script)
            .arg(&f)
            .arg(out.path())
            .output()
            .unwrap();
        assert!(
            check.status.success(),
            "{name}: {}{}",
            String::from_utf8_lossy(&check.stdout),
            String::from_utf8_lossy(&check.stderr)
        );
    }
}
