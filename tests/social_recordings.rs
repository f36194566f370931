//! `lfdpipe synth social-group | social-follow` → `lfdpipe ingest --map` → frames whose people,
//! actions and states equal the simulator's, bit for bit, per episode, in every recording
//! format; and the independent tools (rosbags, mcap + mcap-ros2-support, genpy;
//! tests/peers/check_synth.py) decode every message to the simulator's values, the custom
//! lfdpipe_msgs/People (float32, bool, a Person[] array) included.

use crate::common;
use lfdpipe::data::social as social_data;
use lfdpipe_sim::social::Demo;
use lfdpipe_sim::synth::navworld::{episode_start_ns, step_time_ns};
use lfdpipe_sim::synth::social::{follow_demo, group_demo};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::process::Command;

const EPISODES: u64 = 2;
const SEED: u64 = 11;

fn demo(world: &str, k: u64) -> Demo {
    match world {
        "social-group" => group_demo(SEED, k),
        _ => follow_demo(SEED, k),
    }
}

/// Runs synth; returns the recordings it reports.
fn synth(world: &str, format: &str, out: &Path) -> Vec<PathBuf> {
    let run = Command::new(common::bin())
        .args([
            "synth",
            world,
            "--seed",
            &SEED.to_string(),
            "--format",
            format,
            "--json",
        ])
        .arg("--episodes")
        .arg(EPISODES.to_string())
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(run.status.success(), "synth: {}", String::from_utf8_lossy(&run.stderr));
    let report: Value = serde_json::from_slice(&run.stdout).unwrap();
    assert_eq!(report["world"], world);
    report["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| PathBuf::from(f.as_str().unwrap()))
        .collect()
}

fn ingest(recordings: &[PathBuf], map: &Path, out: &Path) {
    let run = Command::new(common::bin())
        .arg("ingest")
        .args(recordings)
        .arg("--map")
        .arg(map)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(run.status.success(), "ingest: {}", String::from_utf8_lossy(&run.stderr));
}

/// The messages of episode `k` in the conventions of tests/peers/dump_recording.py, built
/// from the simulator's demo (not from synth's message values).
fn expected(world: &str, ros1: bool, k: u64) -> Vec<Value> {
    let d = demo(world, k);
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
    let twist = |v: f32, w: f32| json!({"linear": {"x": v as f64, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": w as f64}});
    let msg = |topic: &str, ty: String, t: i64, fields: Value| json!({"topic": topic, "type": ty, "log_time": t, "publish_time": t, "fields": fields});
    let mut v = Vec::new();
    for (j, s) in d.steps.iter().enumerate() {
        let t = step_time_ns(t0, j);
        let people: Vec<Value> = s
            .people
            .iter()
            .map(|p| json!({"rho": p.rho as f64, "phi": p.phi as f64, "rho_dot": p.rho_dot as f64, "phi_dot": p.phi_dot as f64, "primary": p.primary}))
            .collect();
        v.push(msg(
            "/people",
            ty("lfdpipe_msgs", "People"),
            t,
            json!({"header": header(j, t), "people": people}),
        ));
        v.push(msg(
            "/cmd_vel",
            ty("geometry_msgs", "Twist"),
            t,
            twist(s.action[0], s.action[1]),
        ));
        v.push(msg(
            "/odom/twist",
            ty("geometry_msgs", "Twist"),
            t,
            twist(s.odometry[0], s.odometry[1]),
        ));
        let th = s.pose[2] as f64;
        v.push(msg(
            "/robot/pose",
            ty("geometry_msgs", "PoseStamped"),
            t,
            json!({"header": header(j, t), "pose": {
                "position": {"x": s.pose[0] as f64, "y": s.pose[1] as f64, "z": 0.0},
                "orientation": {"x": 0.0, "y": 0.0, "z": (th / 2.0).sin(), "w": (th / 2.0).cos()}}}),
        ));
    }
    v
}

fn check_with_peers(world: &str, format: &str, recordings: &[PathBuf], dir: &Path) {
    if !common::peers_available("rosbags, mcap, mcap_ros1, mcap_ros2") {
        eprintln!("SKIPPED: python peers not installed and LFDPIPE_SKIP_PEERS is set");
        return;
    }
    let ros1 = format == "ros1";
    let spec = json!({
        "format": format,
        "recordings": recordings.iter().enumerate().map(|(k, p)| json!({
            "path": p.display().to_string(), "messages": expected(world, ros1, k as u64)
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
    assert!(out.status.success(), "peer checks failed for {world} {format}:\n{text}");
    assert!(text.contains("synth peer checks passed"), "{text}");
}

fn round_trip(world: &str, format: &str) {
    let tmp = tempfile::tempdir().unwrap();
    let rec_dir = tmp.path().join("recordings");
    let recordings = synth(world, format, &rec_dir);
    assert_eq!(recordings.len(), EPISODES as usize);
    let frames_dir = tmp.path().join("frames");
    ingest(&recordings, &rec_dir.join("map.toml"), &frames_dir);
    let episodes = social_data::load(&frames_dir).unwrap();
    assert_eq!(episodes.len(), EPISODES as usize);
    let frames = lfdpipe_table::Frames::read(&frames_dir.join("frames.parquet")).unwrap();
    assert_eq!(
        frames.state_names,
        ["linear.x", "angular.z"].map(|s| format!("/odom/twist:{s}"))
    );
    let mut row = 0;
    for (k, ep) in episodes.iter().enumerate() {
        let d = demo(world, k as u64);
        assert_eq!(ep.episode_index, k as i64);
        assert_eq!(ep.len(), d.steps.len(), "{world} {format} episode {k}: frames");
        for (j, s) in d.steps.iter().enumerate() {
            let at = format!("{world} {format} episode {k} frame {j}");
            // Person is f32 all through: equal means the same bits (no NaNs are simulated).
            assert_eq!(ep.people[j], s.people, "{at}: people");
            assert_eq!(ep.actions[j], s.action, "{at}: action");
            assert_eq!(frames.state_of(row), &s.odometry, "{at}: state");
            row += 1;
        }
    }
    // A world with people coming and going, misses and false positives: lists vary in length.
    let lengths: Vec<usize> = episodes[0].people.iter().map(|p| p.len()).collect();
    assert!(lengths.iter().min() < lengths.iter().max(), "{world}: {lengths:?}");
    check_with_peers(world, format, &recordings, tmp.path());
}

#[test]
fn social_group_recordings_become_the_simulators_frames_in_every_format() {
    for format in ["mcap", "ros1", "ros2-db3", "ros2-mcap"] {
        round_trip("social-group", format);
    }
}

#[test]
fn social_follow_recordings_become_the_simulators_frames_in_every_format() {
    for format in ["mcap", "ros1", "ros2-db3", "ros2-mcap"] {
        round_trip("social-follow", format);
    }
}

#[test]
fn frames_without_people_are_refused_with_what_to_do() {
    let tmp = tempfile::tempdir().unwrap();
    let rec_dir = tmp.path().join("recordings");
    let recordings = synth("social-group", "mcap", &rec_dir);
    let map = std::fs::read_to_string(rec_dir.join("map.toml")).unwrap();
    let no_people: String = map
        .lines()
        .filter(|l| !l.contains("observation.people"))
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(tmp.path().join("map.toml"), no_people).unwrap();
    ingest(&recordings, &tmp.path().join("map.toml"), &tmp.path().join("frames"));
    let e = social_data::load(&tmp.path().join("frames")).unwrap_err();
    assert!(e.contains("observation.people") && e.contains("frames.parquet"), "{e}");
}
