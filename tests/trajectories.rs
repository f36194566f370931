//! `lfdpipe ingest --map`: trajectories from recordings written by an independent tool
//! (rosbags), compared row by row with frames recomputed in Python by pandas.merge_asof from
//! rosbags' own decoding (tests/peers/align_reference.py); and the errors a user meets.

use crate::common;
use std::path::Path;
use std::process::{Command, Output};

const ASOF_MAP: &str = r#"
fps = 10
clock = "log_time"
align = "asof"
max_staleness = 0.25
[state]
"/odom" = ["pose.pose.position.x", "pose.pose.position.y", "pose.covariance[0]"]
"/battery" = ["data"]
[action]
"/cmd_vel" = ["linear.x", "angular.z"]
[columns]
"observation.ranges" = { topic = "/scan", field = "ranges" }
[episode]
split = { topic = "/episode", field = "data" }
label = { topic = "/outcome", field = "data" }
sketch = ["go_red", "go_blue"]
"#;

const LINEAR_MAP: &str = r#"
fps = 15
clock = "header"
align = "linear"
max_staleness = 0.3
[state]
"/odom" = ["pose.pose.position.x", "pose.pose.position.y"]
"/battery" = ["data"]
[action]
"/cmd_vel" = ["linear.x"]
[columns]
"observation.ranges" = { topic = "/scan", field = "ranges" }
[episode]
label = { file = "labels.csv" }
"#;

fn script() -> std::path::PathBuf {
    common::peer_script("align_reference.py")
}

fn lfdpipe(dir: &Path, args: &[&str]) -> Output {
    common::run_in(dir, args)
}

#[test]
fn aligned_frames_equal_pandas_merge_asof_on_rosbags_recordings() {
    if !common::peers_available("rosbags, pandas, pyarrow, tomllib") {
        eprintln!("SKIPPED: python peers not installed and LFDPIPE_SKIP_PEERS is set");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let w = Command::new("python3")
        .arg(script())
        .arg("write")
        .arg(d)
        .output()
        .unwrap();
    assert!(w.status.success(), "{}", String::from_utf8_lossy(&w.stderr));
    std::fs::write(d.join("asof.toml"), ASOF_MAP).unwrap();
    std::fs::write(d.join("linear.toml"), LINEAR_MAP).unwrap();
    std::fs::write(
        d.join("labels.csv"),
        "recording,label\ndemo.bag,success\ndemo2,failure\n",
    )
    .unwrap();
    for map in ["asof", "linear"] {
        let out = format!("out_{map}");
        let run = lfdpipe(
            d,
            &[
                "ingest",
                "demo.bag",
                "demo2",
                "--map",
                &format!("{map}.toml"),
                "--out",
                &out,
                "--json",
            ],
        );
        assert!(run.status.success(), "{map}: {}", String::from_utf8_lossy(&run.stderr));
        let v: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
        // The recordings have a 0.8 s hole in /odom: it must show as dropped frames and gaps.
        let odom = v["topics"]
            .as_array()
            .unwrap()
            .iter()
            .find(|t| t["topic"] == "/odom")
            .unwrap();
        assert!(odom["dropped_frames"].as_u64().unwrap() > 0, "{v}");
        assert!(odom["gaps"].as_u64().unwrap() >= 2, "one gap per recording: {v}");
        assert!(odom["longest_gap_s"].as_f64().unwrap() > 0.75, "{v}");
        assert_eq!(v["dropped_frames"], odom["dropped_frames"], "{v}");
        let check = Command::new("python3")
            .arg(script())
            .args(["check", &format!("{map}.toml"), &out, "demo.bag", "demo2"])
            .current_dir(d)
            .output()
            .unwrap();
        let said = String::from_utf8_lossy(&check.stdout);
        eprintln!("{said}{}", String::from_utf8_lossy(&check.stderr));
        assert!(check.status.success(), "{map}: lfdpipe and pandas disagree:\n{said}");
    }
    // The alignment report also travels with the table.
    let meta = Command::new("python3")
        .args([
            "-c",
            "import pyarrow.parquet as pq,json,sys; m=pq.read_metadata(sys.argv[1]).metadata; print(json.loads(m[b'lfdpipe.alignment'])['dropped_frames'])",
        ])
        .arg(d.join("out_asof/frames.parquet"))
        .output()
        .unwrap();
    assert!(meta.status.success(), "{}", String::from_utf8_lossy(&meta.stderr));
    assert_ne!(String::from_utf8_lossy(&meta.stdout).trim(), "0");
}

fn fixture(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/recordings")
        .join(name)
        .display()
        .to_string()
}

fn ingest_with(map: &str) -> (Output, tempfile::TempDir) {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("map.toml"), map).unwrap();
    let out = lfdpipe(
        dir.path(),
        &[
            "ingest",
            &fixture("ros2_zstd.mcap"),
            "--map",
            "map.toml",
            "--out",
            "out",
        ],
    );
    (out, dir)
}

#[test]
fn errors_name_the_recording_topic_field_and_the_fix() {
    let base = "fps = 10\n[action]\n\"/cmd_vel\" = [\"linear.x\"]\n";
    let cases = [
        (
            format!("{base}[state]\n\"/odometry\" = [\"pose.pose.position.x\"]\n"),
            vec!["ros2_zstd.mcap", "`/odometry`", "lfdpipe inspect"],
        ),
        (
            format!("{base}[state]\n\"/odom\" = [\"pose.position.x\"]\n"),
            vec!["/odom", "pose.position.x", "no field `position`", "pose, covariance"],
        ),
        (
            format!("{base}[state]\n\"/odom\" = [\"child_frame_id\"]\n"),
            vec!["/odom:child_frame_id", "string", "[columns]"],
        ),
        (
            format!("{base}[state]\n\"/odom\" = [\"pose.covariance[36]\"]\n"),
            vec!["fixed array of 36"],
        ),
        (
            format!("{base}[state]\n\"/odom\" = [\"pose.pose.position.x\"]\n[episode]\nlabel = {{ topic = \"/chatter\", field = \"data\" }}\n"),
            vec!["/chatter:data", "is not a label"],
        ),
        ("fps = \"ten\"\n".to_string(), vec!["map.toml", "`fps` must be a number"]),
    ];
    for (map, needles) in cases {
        let (out, dir) = ingest_with(&map);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{map}\n{err}");
        for n in needles {
            assert!(err.contains(n), "`{n}` missing from:\n{err}\nfor map:\n{map}");
        }
        assert!(
            !dir.path().join("out/frames.parquet").exists(),
            "nothing written on error"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
}

#[test]
fn frames_cover_the_span_where_every_topic_has_samples() {
    let map = "fps = 20\nmax_staleness = 0.5\n[state]\n\"/odom\" = [\"pose.pose.position.x\", \"pose.covariance[0]\"]\n[action]\n\"/cmd_vel\" = [\"linear.x\", \"angular.z\"]\n[episode]\nlabel = \"success\"\n";
    let (out, dir) = ingest_with(map);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let frames = lfdpipe_table::Frames::read(&dir.path().join("out/frames.parquet")).unwrap();
    let episodes = lfdpipe_table::read_episodes(&dir.path().join("out/episodes.parquet")).unwrap();
    assert_eq!(episodes.len(), 1);
    assert_eq!(episodes[0].label, lfdpipe_table::Label::Success);
    assert_eq!(episodes[0].length as usize, frames.len());
    // Frames run every 50 ms from the later first sample to the earlier last sample.
    let t = &frames.t_ns;
    assert!(t.windows(2).all(|w| w[1] - w[0] == 50_000_000), "{t:?}");
    assert_eq!(
        frames.state_names,
        vec!["/odom:pose.pose.position.x", "/odom:pose.covariance[0]"]
    );
    assert_eq!(frames.frame_index, (0..frames.len() as i64).collect::<Vec<_>>());
    assert!(frames.len() >= 2, "{}", frames.len());
}

#[test]
fn ingest_stage_with_a_map_reruns_when_the_map_changes() {
    let rec = fixture("ros2_zstd.mcap");
    let map = "fps = 10\nmax_staleness = 0.5\n[state]\n\"/odom\" = [\"pose.pose.position.x\"]\n[action]\n\"/cmd_vel\" = [\"linear.x\"]\n";
    let pipeline = format!(
        "[stages.traj]\nkind = \"ingest\"\ndeps = [\"{rec}\", \"map.toml\"]\nouts = [\"out\"]\n[stages.traj.params]\nmap = \"map.toml\"\n\n[stages.inline]\nkind = \"ingest\"\ndeps = [\"{rec}\"]\nouts = [\"out_inline\"]\n[stages.inline.params.map]\nfps = 5\nmax_staleness = 0.5\nstate = {{ \"/odom\" = [\"pose.pose.position.y\"] }}\naction = {{ \"/cmd_vel\" = [\"angular.z\"] }}\n"
    );
    let ws = common::Workspace::new(&pipeline);
    ws.write("map.toml", map);
    let (code, st, v) = ws.run(&[]);
    assert_eq!(code, 0, "{v}");
    assert_eq!(st, common::expect(&[("inline", "ran"), ("traj", "ran")]));
    assert!(ws.path("out/frames.parquet").exists() && ws.path("out/episodes.parquet").exists());
    assert!(ws.path("out_inline/frames.parquet").exists());
    assert!(
        !ws.path("out/inventory.parquet").exists(),
        "raw tables only with raw = true"
    );
    let (_, st, _) = ws.run(&[]);
    assert_eq!(st, common::expect(&[("inline", "cached"), ("traj", "cached")]));
    ws.write("map.toml", &map.replace("fps = 10", "fps = 20"));
    let (_, st, _) = ws.run(&[]);
    assert_eq!(st, common::expect(&[("inline", "cached"), ("traj", "ran")]));
    let frames = lfdpipe_table::Frames::read(&ws.path("out/frames.parquet")).unwrap();
    assert_eq!(frames.fps, 20.0);

    // A map file outside the deps would not rerun the stage when edited: refused up front.
    ws.set_pipeline(&pipeline.replace(", \"map.toml\"]", "]"));
    let out = ws.cmd(&["run"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("traj") && err.contains("map.toml") && err.contains("must be in deps"),
        "{err}"
    );
}

#[test]
fn synth_then_ingest_map_gives_back_exactly_the_simulated_demonstrations() {
    use lfdpipe_sim::navworld::{collection_demo, subtask_name};
    const SEED: u64 = 11;
    const EPISODES: u64 = 5;
    for format in ["mcap", "ros1", "ros2-db3", "ros2-mcap"] {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        let run = lfdpipe(
            d,
            &[
                "synth",
                "navworld",
                "--out",
                "rec",
                "--episodes",
                "5",
                "--seed",
                "11",
                "--format",
                format,
            ],
        );
        assert!(
            run.status.success(),
            "{format}: {}",
            String::from_utf8_lossy(&run.stderr)
        );
        let run = lfdpipe(d, &["ingest", "rec", "--map", "rec/map.toml", "--out", "out", "--json"]);
        assert!(
            run.status.success(),
            "{format}: {}",
            String::from_utf8_lossy(&run.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
        assert_eq!(v["dropped_frames"], 0, "{format}: {v}");
        let frames = lfdpipe_table::Frames::read(&d.join("out/frames.parquet")).unwrap();
        let episodes = lfdpipe_table::read_episodes(&d.join("out/episodes.parquet")).unwrap();
        assert_eq!(episodes.len() as u64, EPISODES, "{format}");
        let subtask = frames.column("subtask_index").expect("subtask_index column");
        let subtask = subtask
            .as_any()
            .downcast_ref::<arrow::array::Int64Array>()
            .expect("int64");
        let mut row = 0;
        for k in 0..EPISODES {
            let demo = collection_demo(SEED, k);
            let e = &episodes[k as usize];
            assert_eq!(e.length as usize, demo.steps.len(), "{format} episode {k}");
            assert_eq!(
                e.sketch,
                demo.sketch.iter().map(|&l| subtask_name(l)).collect::<Vec<_>>()
            );
            let want_label = if demo.success {
                lfdpipe_table::Label::Success
            } else {
                lfdpipe_table::Label::Failure
            };
            assert_eq!(e.label, want_label);
            for (j, step) in demo.steps.iter().enumerate() {
                assert_eq!(frames.episode_index[row], k as i64);
                assert_eq!(frames.frame_index[row], j as i64);
                let state: Vec<f32> = step.state.iter().map(|&x| x as f32).collect();
                let action: Vec<f32> = step.action.iter().map(|&x| x as f32).collect();
                assert_eq!(frames.state_of(row), state.as_slice(), "{format} episode {k} step {j}");
                assert_eq!(
                    frames.action_of(row),
                    action.as_slice(),
                    "{format} episode {k} step {j}"
                );
                assert_eq!(subtask.value(row), step.subtask as i64, "{format} episode {k} step {j}");
                row += 1;
            }
        }
        assert_eq!(row, frames.len(), "{format}: no extra frames");
    }
}
