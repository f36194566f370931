//! LeRobot v3.0 datasets out and in, checked by lerobot 0.4.4 itself (its loader and its
//! statistics, in the venv tests/peers/install_lerobot.sh makes): recorded demonstrations →
//! `kind = "lerobot"` → LeRobotDataset iterates every frame and equals frames.parquet, and
//! stats.json equals lerobot's computation; holes in the frames split episodes (or are
//! refused); the export read back trains the same TACO model as the original; and a dataset
//! lerobot writes reads back here as lerobot reads it.

use crate::common;
use lfdpipe_table::{write_episodes, Dataset, Episode, Frames, Label};
use std::path::{Path, PathBuf};
use std::process::Command;

/// lerobot's Python: `$LFDPIPE_LEROBOT_PYTHON`, or the venv install_lerobot.sh makes.
fn lerobot_python() -> PathBuf {
    let p = std::env::var_os("LFDPIPE_LEROBOT_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(std::env::var_os("HOME").expect("HOME")).join(".cache/lfdpipe-lerobot/bin/python")
        });
    assert!(
        p.is_file(),
        "{} is missing: run `bash tests/peers/install_lerobot.sh` (lerobot 0.4.4 in a venv; .ci/run does)",
        p.display()
    );
    p
}

/// Runs check_lerobot.py on an export; returns its JSON report.
fn check_with_lerobot(lerobot_dir: &Path, source: &Path) -> serde_json::Value {
    let out = Command::new(lerobot_python())
        .arg(common::peer_script("check_lerobot.py"))
        .arg(lerobot_dir)
        .arg(source)
        .env("HF_HUB_OFFLINE", "1")
        .env("HF_HOME", lerobot_dir.parent().unwrap().join("hf-home"))
        .output()
        .expect("run lerobot's python");
    assert!(
        out.status.success(),
        "lerobot rejects {}:\n{}",
        lerobot_dir.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("check_lerobot.py prints JSON")
}

fn assert_stats_agree(report: &serde_json::Value) {
    for (stat, worst) in report["worst_relative"].as_object().unwrap() {
        assert!(
            worst.as_f64().unwrap() <= 1e-6,
            "{stat} differs from lerobot's by {worst} (relative): {report}"
        );
    }
}

const PIPELINE: &str = r#"
[stages.rec]
kind = "synth"
outs = ["out/rec"]
[stages.rec.params]
world = "navworld"
episodes = 8
seed = 5
format = "mcap"

[stages.data]
kind = "ingest"
deps = ["out/rec"]
outs = ["out/data"]
[stages.data.params]
map = "out/rec/map.toml"

[stages.export]
kind = "lerobot"
deps = ["out/data"]
outs = ["out/lerobot"]
[stages.export.params]
robot_type = "pointmass"

[stages.taco-ours]
kind = "taco"
deps = ["out/data"]
outs = ["out/taco-ours"]
[stages.taco-ours.params]
method = "taco"
epochs = 2
hidden = [8]

[stages.export-segmented]
kind = "lerobot"
deps = ["out/data", "out/taco-ours"]
outs = ["out/lerobot-segmented"]

[stages.taco-lerobot]
kind = "taco"
deps = ["out/lerobot"]
outs = ["out/taco-lerobot"]
[stages.taco-lerobot.params]
method = "taco"
epochs = 2
hidden = [8]
"#;

#[test]
fn exported_datasets_load_in_lerobot_and_train_the_same_taco_model() {
    let ws = common::Workspace::new(PIPELINE);
    let (code, st, v) = ws.run(&[]);
    assert_eq!(code, 0, "{v}");
    assert!(st.values().all(|s| s == "ran"), "{st:?}");
    let info: serde_json::Value = serde_json::from_str(&ws.read("out/lerobot/meta/info.json")).unwrap();
    assert_eq!(info["codebase_version"], "v3.0");
    assert_eq!(info["robot_type"], "pointmass");
    assert_eq!(info["total_episodes"], 8);
    let source = lfdpipe_table::Frames::read(&ws.path("out/data/frames.parquet")).unwrap();
    assert_eq!(
        info["features"]["observation.state"]["names"],
        serde_json::json!(source.state_names)
    );
    let report = check_with_lerobot(&ws.path("out/lerobot"), &ws.path("out/data"));
    assert_eq!(report["episodes"], 8, "{report}");
    assert_stats_agree(&report);
    // Read back, the export is the same dataset: the same TACO model trains on it.
    for file in ["policies.safetensors", "segments.parquet"] {
        let a = std::fs::read(ws.path(&format!("out/taco-ours/{file}"))).unwrap();
        let b = std::fs::read(ws.path(&format!("out/taco-lerobot/{file}"))).unwrap();
        if file.ends_with("safetensors") {
            assert!(a == b, "{file}: the model trained on the export differs");
        }
    }
    let seg = |d: &str| {
        let t = lfdpipe_table::read_parquet(&ws.path(&format!("out/{d}/segments.parquet"))).unwrap();
        t.concat()
            .unwrap()
            .columns()
            .iter()
            .map(|c| c.to_data())
            .collect::<Vec<_>>()
    };
    assert_eq!(seg("taco-ours"), seg("taco-lerobot"), "the segments differ");
    // With a taco stage's out as a second dep, the sub-tasks are its decoded segments.
    let segmented = Dataset::open(&ws.path("out/lerobot-segmented")).unwrap();
    let seg = lfdpipe_table::read_parquet(&ws.path("out/taco-ours/segments.parquet"))
        .unwrap()
        .concat()
        .unwrap();
    let col = |b: &arrow::array::RecordBatch, name: &str| {
        arrow::compute::cast(b.column_by_name(name).unwrap(), &arrow::datatypes::DataType::Int64)
            .unwrap()
            .as_any()
            .downcast_ref::<arrow::array::Int64Array>()
            .unwrap()
            .values()
            .to_vec()
    };
    let decoded: std::collections::HashMap<(i64, i64), i64> = col(&seg, "episode_index")
        .into_iter()
        .zip(col(&seg, "frame_index"))
        .zip(col(&seg, "sketch_position"))
        .collect();
    let got = segmented.frames.column("subtask_index").expect("sub-tasks exported");
    let got = arrow::compute::cast(got, &arrow::datatypes::DataType::Int64).unwrap();
    let got = got.as_any().downcast_ref::<arrow::array::Int64Array>().unwrap();
    let f = &segmented.frames;
    let source_frame = f.column("source_frame_index").expect("source frames kept");
    let source_frame = source_frame
        .as_any()
        .downcast_ref::<arrow::array::Int64Array>()
        .unwrap();
    let source_episode = f.column("source_episode_index").unwrap();
    let source_episode = source_episode
        .as_any()
        .downcast_ref::<arrow::array::Int64Array>()
        .unwrap();
    for r in 0..f.len() {
        let key = (source_episode.value(r), source_frame.value(r));
        assert_eq!(Some(&got.value(r)), decoded.get(&key), "frame {key:?}");
    }
    // `lfdpipe inspect` describes the LeRobot directory.
    let out = ws.cmd(&["inspect", "out/lerobot"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(text.contains("LeRobot v3.0") && text.contains("8 episodes"), "{text}");
}

/// A dataset of two episodes; episode 0 lost its frame 5 (a hole in frame_index).
fn dataset_with_a_hole(dir: &Path, fps: f64) {
    let mut f = Frames {
        fps,
        state_names: vec!["x".into(), "y".into()],
        action_names: vec!["v".into()],
        ..Default::default()
    };
    let mut episodes = Vec::new();
    let mut row = 0i64;
    for (e, frames) in [(0i64, (0..5).chain(6..10).collect::<Vec<i64>>()), (1, (0..7).collect())] {
        let from = row;
        for &k in &frames {
            let t = (k as f64 * 1e9 / fps) as i64;
            f.push(
                e,
                k,
                t,
                &[k as f32 * 0.5, e as f32 - 0.25 * k as f32],
                &[(k as f32).sin()],
            );
            row += 1;
        }
        episodes.push(Episode {
            episode_index: e,
            source: format!("rec_{e}.mcap"),
            source_blake3: String::new(),
            label: if e == 0 { Label::Success } else { Label::Failure },
            sketch: Vec::new(),
            length: row - from,
            dataset_from_index: from,
            dataset_to_index: row,
            t_start_ns: 0,
            t_end_ns: 0,
        });
    }
    std::fs::create_dir_all(dir).unwrap();
    f.write(&dir.join("frames.parquet")).unwrap();
    write_episodes(&dir.join("episodes.parquet"), &episodes).unwrap();
}

#[test]
fn holes_split_episodes_or_are_refused_and_bad_exports_say_why() {
    let ws = common::Workspace::new("");
    dataset_with_a_hole(&ws.path("data"), 10.0);
    let out = ws.cmd(&["export", "lerobot", "data", "--out", "lr", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(
        (r["episodes"].as_u64(), r["frames"].as_u64()),
        (Some(3), Some(16)),
        "{r}"
    );
    assert_eq!(r["split"], serde_json::json!([{"source_episode": 0, "episodes": 2}]));
    assert_eq!(r["tasks"], serde_json::json!(["success", "failure"]));
    let report = check_with_lerobot(&ws.path("lr"), &ws.path("data"));
    assert_stats_agree(&report);
    let back = Dataset::open(&ws.path("lr")).unwrap();
    let lengths: Vec<i64> = back.episodes.iter().map(|e| e.length).collect();
    assert_eq!(lengths, [5, 4, 7]);
    assert_eq!(back.episodes[1].label, Label::Success);
    assert_eq!(back.episodes[2].label, Label::Failure);
    let source = lfdpipe_table::Frames::read(&ws.path("data/frames.parquet")).unwrap();
    assert_eq!(back.frames.state, source.state, "the frames' values round-trip exactly");
    // Refused, each with exit 2 and what to do.
    let cases: [(&[&str], &str); 3] = [
        (
            &["--on-gap", "refuse", "--out", "lr2"],
            "episode 0 has a hole after frame 4 (the next frame is 6)",
        ),
        (&["--out", "lr"], "already exists and is not empty"),
        (&["--on-gap", "sometimes", "--out", "lr3"], "on_gap = \"sometimes\""),
    ];
    for (args, want) in cases {
        let mut all = vec!["export", "lerobot", "data"];
        all.extend_from_slice(args);
        let out = ws.cmd(&all);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(want), "{args:?}: {err}");
    }
    assert!(!ws.path("lr2").exists(), "nothing half-written");
    // A NaN in the state is refused, naming the feature and the frame, not a panic.
    dataset_with_a_hole(&ws.path("nan"), 10.0);
    let mut f = Frames::read(&ws.path("nan/frames.parquet")).unwrap();
    f.state[7] = f32::NAN;
    f.write(&ws.path("nan/frames.parquet")).unwrap();
    let out = ws.cmd(&["export", "lerobot", "nan", "--out", "lr5"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("`observation.state` is not finite at episode 0 frame 3"),
        "{err}"
    );
    assert!(!ws.path("lr5").exists());
    dataset_with_a_hole(&ws.path("odd"), 7.5);
    let out = ws.cmd(&["export", "lerobot", "odd", "--out", "lr4"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("fps is 7.5: LeRobot datasets have a whole number of frames per second"),
        "{err}"
    );
}

#[test]
fn a_dataset_lerobot_writes_reads_back_as_lerobot_reads_it() {
    let ws = common::Workspace::new(
        r#"
[stages.bc]
kind = "bc"
deps = ["written"]
outs = ["out/bc"]
[stages.bc.params]
model = "gbr"
inputs = ["observation.state", "observation.goal"]
iterations = 5
test_fraction = 0.34
"#,
    );
    let out = Command::new(lerobot_python())
        .arg(common::peer_script("lerobot_write.py"))
        .arg(ws.path("written"))
        .arg(ws.path("dump.json"))
        .env("HF_HUB_OFFLINE", "1")
        .env("HF_HOME", ws.path("hf-home"))
        .output()
        .expect("run lerobot's python");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let dump: serde_json::Value = serde_json::from_str(&ws.read("dump.json")).unwrap();
    let ds = Dataset::open(&ws.path("written")).unwrap();
    let f = &ds.frames;
    assert_eq!(f.fps, 15.0);
    assert_eq!(f.state_names, ["x", "y", "theta"]);
    let frames = dump["frames"].as_array().unwrap();
    assert_eq!(f.len(), frames.len());
    let goal = f.column("observation.goal").expect("the goal feature is a column");
    let goal = goal
        .as_any()
        .downcast_ref::<arrow::array::FixedSizeListArray>()
        .unwrap();
    for (i, want) in frames.iter().enumerate() {
        assert_eq!(f.episode_index[i], want["episode_index"].as_i64().unwrap());
        assert_eq!(f.frame_index[i], want["frame_index"].as_i64().unwrap());
        let floats = |v: &serde_json::Value| {
            v.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap() as f32)
                .collect::<Vec<f32>>()
        };
        assert_eq!(f.state_of(i), floats(&want["state"]).as_slice(), "frame {i}");
        assert_eq!(f.action_of(i), floats(&want["action"]).as_slice(), "frame {i}");
        let g = goal.value(i);
        let g = g.as_any().downcast_ref::<arrow::array::Float32Array>().unwrap();
        assert_eq!(g.values().to_vec(), floats(&want["goal"]), "frame {i}");
    }
    let tasks: Vec<Vec<String>> = ds.episodes.iter().map(|e| e.sketch.clone()).collect();
    assert_eq!(
        tasks,
        [
            vec!["reach the goal".to_string()],
            vec!["reach the goal".into()],
            vec!["park".into()]
        ]
    );
    // And a stage learns from it as from any dataset.
    let (code, _, v) = ws.run(&[]);
    assert_eq!(code, 0, "{v}");
    assert!(ws.path("out/bc/metrics.parquet").is_file());
}
