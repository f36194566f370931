//! `lfdpipe synth` writes real recordings: for each format, the binary writes 3 Nav-World
//! episodes; then (a) `lfdpipe ingest` reads them back and every value in its Parquet tables is
//! compared, bit for bit, with the simulator's demos recomputed through the library, and (b) the
//! independent tools (rosbags, mcap + mcap-ros2-support, genpy) decode every message and compare
//! it with the same expected values (tests/peers/check_synth.py).

use crate::common;
use arrow::array::{Array, AsArray};
use arrow::datatypes::{DataType, Float64Type, TimeUnit, TimestampNanosecondType, UInt32Type, UInt8Type};
use lfdpipe_sim::navworld::{collection_demo, subtask_name};
use lfdpipe_sim::synth::navworld::{episode_start_ns, step_time_ns};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::process::Command;

const EPISODES: u64 = 3;
const SEED: u64 = 7;

fn synth(format: &str, out: &Path, episodes: u64) -> std::process::Output {
    Command::new(common::bin())
        .args([
            "synth",
            "navworld",
            "--seed",
            &SEED.to_string(),
            "--format",
            format,
            "--json",
        ])
        .arg("--episodes")
        .arg(episodes.to_string())
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

/// The messages episode `k` must hold, from the simulator, in the JSON conventions of
/// tests/peers/dump_recording.py. Built from the demo directly (not from synth's message
/// values), so the writers' encoding is under test too.
fn expected(ros1: bool, k: u64) -> Vec<Value> {
    let demo = collection_demo(SEED, k);
    let t0 = episode_start_ns(k);
    let ty = |pkg: &str, name: &str| {
        if ros1 {
            format!("{pkg}/{name}")
        } else {
            format!("{pkg}/msg/{name}")
        }
    };
    let header = |j: usize, t: i64| {
        if ros1 {
            json!({"seq": j as u32, "stamp": t, "frame_id": "map"})
        } else {
            json!({"stamp": t, "frame_id": "map"})
        }
    };
    let msg = |topic: &str, ty: String, t: i64, fields: Value| json!({"topic": topic, "type": ty, "log_time": t, "publish_time": t, "fields": fields});
    let names: Vec<String> = demo.sketch.iter().map(|&l| subtask_name(l)).collect();
    let absolute: Vec<f64> = demo.landmarks.iter().flatten().copied().collect();
    let mut v = Vec::new();
    for (j, s) in demo.steps.iter().enumerate() {
        let t = step_time_ns(t0, j);
        if j == 0 {
            v.push(msg(
                "/navworld/sketch",
                ty("lfdpipe_msgs", "Sketch"),
                t,
                json!({"subtasks": names}),
            ));
        }
        v.push(msg(
            "/navworld/pose",
            ty("geometry_msgs", "PoseStamped"),
            t,
            json!({"header": header(j, t), "pose": {
                "position": {"x": s.position[0], "y": s.position[1], "z": 0.0},
                "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}}),
        ));
        v.push(msg(
            "/navworld/landmarks",
            ty("lfdpipe_msgs", "Landmarks"),
            t,
            json!({"header": header(j, t), "relative": s.state.to_vec(), "absolute": absolute}),
        ));
        v.push(msg(
            "/cmd_vel",
            ty("geometry_msgs", "Twist"),
            t,
            json!({"linear": {"x": s.action[0], "y": s.action[1], "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.0}}),
        ));
        v.push(msg(
            "/navworld/subtask",
            ty("lfdpipe_msgs", "SubTask"),
            t,
            json!({"header": header(j, t), "index": s.subtask as u8, "name": names[s.subtask]}),
        ));
        if j + 1 == demo.steps.len() {
            let outcome = if demo.success { "success" } else { "failure" };
            v.push(msg(
                "/navworld/outcome",
                ty("std_msgs", "String"),
                t,
                json!({"data": outcome}),
            ));
        }
    }
    v
}

/// One Arrow value as JSON, for the column types `ingest` writes for our messages.
fn cell(a: &dyn Array, i: usize) -> Value {
    match a.data_type() {
        DataType::Float64 => json!(a.as_primitive::<Float64Type>().value(i)),
        DataType::UInt8 => json!(a.as_primitive::<UInt8Type>().value(i)),
        DataType::UInt32 => json!(a.as_primitive::<UInt32Type>().value(i)),
        DataType::Timestamp(TimeUnit::Nanosecond, _) => json!(a.as_primitive::<TimestampNanosecondType>().value(i)),
        DataType::Utf8 => json!(a.as_string::<i32>().value(i)),
        DataType::LargeUtf8 => json!(a.as_string::<i64>().value(i)),
        DataType::Struct(fields) => {
            let s = a.as_struct();
            let mut m = serde_json::Map::new();
            for (f, col) in fields.iter().zip(s.columns()) {
                m.insert(f.name().clone(), cell(col.as_ref(), i));
            }
            Value::Object(m)
        }
        DataType::FixedSizeList(..) => {
            let l = a.as_fixed_size_list().value(i);
            Value::Array((0..l.len()).map(|j| cell(l.as_ref(), j)).collect())
        }
        DataType::List(_) => {
            let l = a.as_list::<i32>().value(i);
            Value::Array((0..l.len()).map(|j| cell(l.as_ref(), j)).collect())
        }
        other => panic!("unexpected column type {other}"),
    }
}

/// The rows of one topic table: log_time, publish_time and the message fields.
fn rows(path: &Path) -> Vec<(i64, i64, Value)> {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut out = Vec::new();
    for batch in ParquetRecordBatchReaderBuilder::try_new(file).unwrap().build().unwrap() {
        let batch = batch.unwrap();
        let schema = batch.schema();
        for i in 0..batch.num_rows() {
            let mut fields = serde_json::Map::new();
            // The message's fields follow log_time, publish_time and (MCAP) sequence.
            let envelope = 2 + usize::from(schema.fields().get(2).is_some_and(|f| f.name() == "sequence"));
            for (f, col) in schema.fields().iter().zip(batch.columns()).skip(envelope) {
                fields.insert(f.name().clone(), cell(col.as_ref(), i));
            }
            let t = |c: usize| cell(batch.column(c).as_ref(), i).as_i64().unwrap();
            out.push((t(0), t(1), Value::Object(fields)));
        }
    }
    out
}

/// Exact equality, floats by their bits.
fn same(a: &Value, b: &Value, path: &str, errors: &mut Vec<String>) {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) if x.is_f64() || y.is_f64() => {
            if x.as_f64().map(f64::to_bits) != y.as_f64().map(f64::to_bits) || x.is_f64() != y.is_f64() {
                errors.push(format!("{path}: {x} (ingest) != {y} (simulator)"));
            }
        }
        (Value::Object(x), Value::Object(y)) => {
            let (kx, ky): (Vec<_>, Vec<_>) = (x.keys().collect(), y.keys().collect());
            if kx != ky {
                errors.push(format!("{path}: fields {kx:?} (ingest) != {ky:?} (simulator)"));
                return;
            }
            for k in x.keys() {
                same(&x[k], &y[k], &format!("{path}.{k}"), errors);
            }
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => {
            for (i, (p, q)) in x.iter().zip(y).enumerate() {
                same(p, q, &format!("{path}[{i}]"), errors);
            }
        }
        _ if a == b => {}
        _ => errors.push(format!("{path}: {a} (ingest) != {b} (simulator)")),
    }
}

/// (a): our own reader. Every topic table of every recording equals the simulator's values.
fn check_with_our_ingest(recordings: &[PathBuf], ros1: bool, raw: &Path) {
    let run = Command::new(common::bin())
        .arg("ingest")
        .args(recordings)
        .arg("--out")
        .arg(raw)
        .arg("--json")
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "ingest failed: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    let mut errors = Vec::new();
    let mut compared = 0;
    for (k, rec) in recordings.iter().enumerate() {
        let want = expected(ros1, k as u64);
        let stem = rec.file_stem().unwrap().to_string_lossy().into_owned();
        let dir = raw.join(&stem);
        let mut topics: Vec<&str> = want.iter().map(|m| m["topic"].as_str().unwrap()).collect();
        topics.dedup();
        topics.sort();
        topics.dedup();
        let tables = std::fs::read_dir(&dir).unwrap().count();
        assert_eq!(tables, topics.len(), "{}: one table per topic", dir.display());
        for topic in topics {
            let table = dir.join(format!("{}.parquet", topic.trim_start_matches('/').replace('/', "__")));
            let got = rows(&table);
            let exp: Vec<&Value> = want.iter().filter(|m| m["topic"] == topic).collect();
            assert_eq!(got.len(), exp.len(), "{stem} {topic}: message count");
            for (i, ((log, publish, fields), e)) in got.iter().zip(exp).enumerate() {
                let at = format!("{stem} {topic} message {i}");
                if json!(log) != e["log_time"] || json!(publish) != e["publish_time"] {
                    errors.push(format!("{at}: times {log}/{publish} != {}", e["log_time"]));
                }
                same(fields, &e["fields"], &at, &mut errors);
                compared += 1;
            }
        }
    }
    assert!(
        errors.is_empty(),
        "{} difference(s):\n{}",
        errors.len(),
        errors[..errors.len().min(10)].join("\n")
    );
    assert!(compared > 200, "only {compared} messages compared");
}

/// (b): the independent tools.
fn check_with_peers(format: &str, recordings: &[PathBuf], ros1: bool, dir: &Path) {
    if !common::peers_available("rosbags, mcap, mcap_ros1, mcap_ros2") {
        eprintln!("SKIPPED: python peers not installed and LFDPIPE_SKIP_PEERS is set");
        return;
    }
    let spec = json!({
        "format": format,
        "recordings": recordings.iter().enumerate().map(|(k, p)| json!({
            "path": p.display().to_string(), "messages": expected(ros1, k as u64)
        })).collect::<Vec<_>>(),
    });
    let path = dir.join("expected.json");
    std::fs::write(&path, serde_json::to_string(&spec).unwrap()).unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/peers/check_synth.py");
    let out = Command::new("python3").arg(script).arg(&path).output().unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "peer checks failed for {format}:\n{text}");
    assert!(text.contains("synth peer checks passed"), "{text}");
    eprintln!("{}", text.trim());
}

fn round_trip(format: &str, ext: Option<&str>) {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("demos");
    let run = synth(format, &out, EPISODES);
    assert!(
        run.status.success(),
        "synth failed: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    let report: Value = serde_json::from_slice(&run.stdout).unwrap();
    assert_eq!(report["world"], "navworld");
    assert_eq!(report["format"], format);
    assert_eq!(report["episodes"], EPISODES);
    let recordings: Vec<PathBuf> = report["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| PathBuf::from(f.as_str().unwrap()))
        .collect();
    let names: Vec<String> = (0..EPISODES)
        .map(|k| format!("navworld_{k:04}{}", ext.map(|e| format!(".{e}")).unwrap_or_default()))
        .collect();
    let want: Vec<PathBuf> = names.iter().map(|n| out.join(n)).collect();
    assert_eq!(recordings, want);
    let ros1 = format == "ros1";
    let total: usize = (0..EPISODES).map(|k| expected(ros1, k).len()).sum();
    assert_eq!(report["messages"], total);
    assert!(out.join("map.toml").is_file());
    // Nothing temporary is left beside the recordings.
    let mut entries: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    entries.sort();
    let mut listed = names.clone();
    listed.push("map.toml".into());
    listed.sort();
    assert_eq!(entries, listed);
    if ext.is_none() {
        for n in &names {
            let inner = if format == "ros2-db3" { "db3" } else { "mcap" };
            assert!(out.join(n).join("metadata.yaml").is_file());
            assert!(out.join(n).join(format!("{n}_0.{inner}")).is_file());
        }
    }
    check_with_our_ingest(&recordings, ros1, &tmp.path().join("raw"));
    check_with_peers(format, &recordings, ros1, tmp.path());
}

#[test]
fn mcap_recordings_hold_the_simulators_values() {
    round_trip("mcap", Some("mcap"));
}

#[test]
fn ros1_bags_hold_the_simulators_values() {
    round_trip("ros1", Some("bag"));
}

#[test]
fn ros2_db3_bags_hold_the_simulators_values() {
    round_trip("ros2-db3", None);
}

#[test]
fn ros2_mcap_bags_hold_the_simulators_values() {
    round_trip("ros2-mcap", None);
}

#[test]
fn an_episode_is_the_same_file_whatever_the_number_of_episodes() {
    let tmp = tempfile::tempdir().unwrap();
    for (dir, n) in [("one", 1), ("three", 3)] {
        assert!(synth("mcap", &tmp.path().join(dir), n).status.success());
    }
    let a = std::fs::read(tmp.path().join("one/navworld_0000.mcap")).unwrap();
    let b = std::fs::read(tmp.path().join("three/navworld_0000.mcap")).unwrap();
    assert_eq!(a, b);
    // Rerunning into the same directory replaces the recordings.
    assert!(synth("mcap", &tmp.path().join("three"), 3).status.success());
    // Fewer episodes into a directory holding more: the extra recordings would be mixed into
    // a later `ingest DIR/*.mcap`, so synth refuses and names them.
    let run = synth("mcap", &tmp.path().join("three"), 2);
    assert_eq!(run.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&run.stderr).contains("navworld_0002.mcap"));
}

#[test]
fn bad_invocations_exit_2_and_say_what_is_allowed() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("x");
    let run = |args: &[&str]| {
        let o = Command::new(common::bin())
            .arg("synth")
            .args(args)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        (o.status.code(), String::from_utf8_lossy(&o.stderr).into_owned())
    };
    let (code, err) = run(&["navworld", "--format", "foo"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("foo") && err.contains("ros2-db3"), "{err}");
    let (code, err) = run(&["nowhere"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("unknown world `nowhere`") && err.contains("navworld"),
        "{err}"
    );
    let (code, err) = run(&["navworld", "--episodes", "0"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--episodes"), "{err}");
    assert!(!out.exists(), "nothing is written on a bad invocation");
    let list = Command::new(common::bin()).args(["synth", "--list"]).output().unwrap();
    assert!(list.status.success());
    assert!(String::from_utf8_lossy(&list.stdout).starts_with("navworld "));
}

#[test]
fn the_synth_stage_writes_the_recordings_and_checks_its_params() {
    let w = common::Workspace::new(
        "[stages.demos]\nkind = \"synth\"\nouts = [\"demos\"]\n[stages.demos.params]\nworld = \"navworld\"\nepisodes = 2\nseed = 7\nformat = \"ros1\"\n",
    );
    let (code, st, v) = w.run(&[]);
    assert_eq!(code, 0, "{v}");
    assert_eq!(st["demos"], "ran");
    for f in ["demos/navworld_0000.bag", "demos/navworld_0001.bag", "demos/map.toml"] {
        assert!(w.path(f).is_file(), "{f}");
    }
    // The stage writes what the command writes.
    let tmp = tempfile::tempdir().unwrap();
    assert!(synth("ros1", tmp.path(), 2).status.success());
    assert_eq!(
        std::fs::read(w.path("demos/navworld_0001.bag")).unwrap(),
        std::fs::read(tmp.path().join("navworld_0001.bag")).unwrap()
    );
    w.set_pipeline("[stages.demos]\nkind = \"synth\"\nouts = [\"demos\"]\n[stages.demos.params]\nworld = \"navworld\"\nformat = \"ros3\"\n");
    let out = w.cmd(&["run"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("format") && err.contains("ros2-mcap"), "{err}");
}
