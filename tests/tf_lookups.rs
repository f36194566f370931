//! `lfdpipe ingest --map` with TF lookups `tf(PARENT, CHILD)`, yaw/pitch/roll/unwrap,
//! selections by value (`transforms[child_frame_id="base_link"]`, `position[name="elbow"]`) and
//! per-topic alignment tables, on recordings written by rosbags (a ROS 1 bag and a ROS 2 MCAP
//! bag), compared frame by frame with tests/peers/tf_reference.py (scipy's Rotation,
//! RigidTransform and Slerp, pandas.merge_asof with per-topic tolerance); the errors a user
//! meets; clock diagnostics; `inspect --tf`.

use crate::common;
use std::path::Path;
use std::process::{Command, Output};

/// The robot's tree on /tf and /tf_static, as-of on log times: lookups through two dynamic
/// links and a static one, angles unwrapped, a 1 Hz topic with its own max_staleness, joints by
/// name, a /tf field selected by child frame, lookups and selections as extra columns.
const ASOF_MAP: &str = r#"
fps = 30
clock = "log_time"
align = "asof"
max_staleness = 0.05
[state]
"tf(map, base_link)" = ["translation.x", "translation.y", "yaw(rotation)"]
"tf(odom, camera)" = ["translation.x", "translation.z", "unwrap(yaw(rotation))", "pitch(rotation)", "roll(rotation)", "rotation.w"]
"/odom" = ["pose.pose.position.x", "unwrap(yaw(pose.pose.orientation))"]
"/amcl_pose" = { fields = ["pose.pose.position.x", "yaw(pose.pose.orientation)"], max_staleness = 1.5 }
"/joint_states" = ['position[name="elbow"]', 'position[name="wrist"]']
"/tf" = ['transforms[child_frame_id="base_link"].transform.translation.x', 'yaw(transforms[child_frame_id="base_link"].transform.rotation)']
[action]
"/cmd_vel" = ["linear.x", "angular.z"]
[columns]
"observation.camera_rotation" = { topic = "tf(map, camera)", field = "rotation" }
"observation.elbow_velocity" = { topic = "/joint_states", field = 'velocity[name="elbow"]' }
"#;

/// Header stamps, linear alignment (translation linear, rotation slerp) with as-of keys.
const LINEAR_MAP: &str = r#"
fps = 15
clock = "header"
align = "linear"
max_staleness = 0.06
[state]
"tf(map, camera)" = ["translation.x", "translation.y", "translation.z", "yaw(rotation)", "rotation.x"]
"/odom" = ["pose.pose.position.y", "yaw(pose.pose.orientation)"]
"/amcl_pose" = { fields = ["pose.pose.position.x"], max_staleness = 1.5, align = "asof" }
[action]
"/cmd_vel" = { fields = ["linear.x"], max_staleness = 0.2, align = "asof" }
[columns]
"observation.base" = { topic = "tf(odom, base_link)", field = "translation" }
"observation.base_yaw" = { topic = "tf(odom, base_link)", field = "unwrap(yaw(rotation))" }
"#;

/// Nav2's layout on its own TF topics: odom → base_footprint with the wheel links in the same
/// messages, base_footprint → base_link static.
const NAV2_MAP: &str = r#"
fps = 10
max_staleness = 0.1
[tf]
topics = ["/nav2/tf", "/nav2/tf_static"]
[state]
"tf(odom, base_link)" = ["translation.x", "translation.y", "unwrap(yaw(rotation))"]
"tf(odom, base_scan)" = ["translation.x", "yaw(rotation)"]
"/nav2/tf" = ['transforms[child_frame_id="wheel_left_link"].transform.rotation.y']
[action]
"/cmd_vel" = ["linear.x"]
"#;

fn script() -> std::path::PathBuf {
    common::peer_script("tf_reference.py")
}

fn lfdpipe(dir: &Path, args: &[&str]) -> Output {
    common::run_in(dir, args)
}

/// The recordings, written by rosbags into a temporary folder (None: no peers, skipped).
fn recordings() -> Option<tempfile::TempDir> {
    if !common::peers_available("rosbags, pandas, pyarrow, tomllib; from scipy.spatial.transform import RigidTransform")
    {
        eprintln!("SKIPPED: python peers not installed and LFDPIPE_SKIP_PEERS is set");
        return None;
    }
    let dir = tempfile::tempdir().unwrap();
    let w = Command::new("python3")
        .arg(script())
        .arg("write")
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(w.status.success(), "{}", String::from_utf8_lossy(&w.stderr));
    Some(dir)
}

#[test]
fn lookups_angles_and_selections_equal_scipy_and_pandas_on_rosbags_recordings() {
    let Some(dir) = recordings() else { return };
    let d = dir.path();
    for (name, map) in [("asof", ASOF_MAP), ("linear", LINEAR_MAP), ("nav2", NAV2_MAP)] {
        std::fs::write(d.join(format!("{name}.toml")), map).unwrap();
        let out = format!("out_{name}");
        let run = lfdpipe(
            d,
            &[
                "ingest",
                "robot.bag",
                "robot2",
                "--map",
                &format!("{name}.toml"),
                "--out",
                &out,
                "--json",
            ],
        );
        assert!(run.status.success(), "{name}: {}", String::from_utf8_lossy(&run.stderr));
        let v: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
        let topics = v["topics"].as_array().unwrap();
        let stream = |n: &str| {
            topics
                .iter()
                .find(|t| t["topic"] == n)
                .unwrap_or_else(|| panic!("{n}: {v}"))
        };
        if name == "asof" {
            // The 0.5 s hole in odom → base_link drops frames of every lookup through it, and
            // the report says which link did.
            let tf = stream("tf(map, base_link)");
            let links = tf["links"].as_array().unwrap();
            assert_eq!(links.len(), 2, "{tf}");
            let base = links.iter().find(|l| l["link"] == "odom → base_link").unwrap();
            assert!(base["dropped_frames"].as_u64().unwrap() > 10, "{tf}");
            assert!(base["longest_gap_s"].as_f64().unwrap() > 0.5, "{tf}");
            // The 1 Hz topic, with its own max_staleness, drops nothing.
            assert_eq!(stream("/amcl_pose")["dropped_frames"], 0, "{v}");
            // A missing wrist makes the wrist stale, not the elbow.
            assert_eq!(
                stream("/joint_states:position[name=\"elbow\"]")["dropped_frames"],
                0,
                "{v}"
            );
            assert!(
                stream("/joint_states:position[name=\"wrist\"]")["dropped_frames"]
                    .as_u64()
                    .unwrap()
                    > 0
            );
        }
        let check = Command::new("python3")
            .arg(script())
            .args(["check", &format!("{name}.toml"), &out, "robot.bag", "robot2"])
            .current_dir(d)
            .output()
            .unwrap();
        let said = String::from_utf8_lossy(&check.stdout);
        eprintln!("{said}{}", String::from_utf8_lossy(&check.stderr));
        assert!(
            check.status.success(),
            "{name}: lfdpipe and the reference disagree:\n{said}"
        );
    }
    // Unwrapped angles run past ±π (the robot turns at 0.8 rad/s for 12 s).
    let frames = lfdpipe_table::Frames::read(&d.join("out_asof/frames.parquet")).unwrap();
    let k = frames
        .state_names
        .iter()
        .position(|n| n == "tf(odom, camera):unwrap(yaw(rotation))")
        .unwrap();
    let last = frames.state_of(frames.episode_index.iter().rposition(|&e| e == 0).unwrap())[k];
    assert!(last > 6.0, "{last}");
}

#[test]
fn errors_name_the_missing_name_link_or_parents_and_exit_2() {
    let Some(dir) = recordings() else { return };
    let d = dir.path();
    let base = "fps = 10\n[action]\n\"/cmd_vel\" = [\"linear.x\"]\n";
    let cases = [
        (
            format!("{base}[state]\n\"/joint_states\" = ['position[name=\"knee\"]']\n"),
            vec!["robot.bag", "`/joint_states`", "name = \"knee\"", "the names present are elbow, shoulder, wrist"],
        ),
        (
            format!("{base}[state]\n\"/tf\" = ['transforms[child_frame_id=\"/gripper\"].transform.translation.x']\n"),
            vec!["child_frame_id = \"/gripper\"", "base_link, odom"],
        ),
        (
            format!("{base}[state]\n\"tf(map, gripper)\" = [\"translation.x\"]\n"),
            vec!["tf(map, gripper)", "frame `gripper` is in no transform", "base_link, camera, map, odom"],
        ),
        (
            format!("{base}[tf]\ntopics = [\"/tf\"]\n[state]\n\"tf(odom, camera)\" = [\"translation.x\"]\n"),
            vec!["frame `camera` is in no transform on /tf"],
        ),
        (
            format!("{base}[tf]\ntopics = [\"/tf\", \"/nav2/tf\", \"/nav2/tf_static\"]\n[state]\n\"tf(map, base_link)\" = [\"translation.x\"]\n"),
            vec!["`base_link` has two parents, `base_footprint` and `odom`"],
        ),
        (
            format!("{base}[state]\n\"tf(map, base_link)\" = [\"translation.w\"]\n"),
            vec!["map.toml", "a TF lookup has translation.x"],
        ),
        (
            format!("{base}[state]\n\"/odom\" = [\"yaw(pose.pose.position)\"]\n"),
            vec!["yaw(…) takes a quaternion"],
        ),
    ];
    for (map, needles) in cases {
        std::fs::write(d.join("map.toml"), &map).unwrap();
        let out = lfdpipe(d, &["ingest", "robot.bag", "--map", "map.toml", "--out", "out"]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{map}\n{err}");
        for n in needles {
            assert!(err.contains(n), "`{n}` missing from:\n{err}\nfor map:\n{map}");
        }
        assert!(!err.contains("panicked"), "{err}");
        assert!(!d.join("out/frames.parquet").exists());
    }
}

#[test]
fn clock_diagnostics_say_why_there_are_no_or_few_frames() {
    let Some(dir) = recordings() else { return };
    let d = dir.path();
    // Simulation time: /odom's header stamps count from 100 s, /cmd_vel has no header.
    std::fs::write(
        d.join("sim.toml"),
        "fps = 10\nclock = \"header\"\n[state]\n\"/odom\" = [\"pose.pose.position.x\"]\n[action]\n\"/cmd_vel\" = [\"linear.x\"]\n",
    )
    .unwrap();
    let out = lfdpipe(d, &["ingest", "sim.bag", "--map", "sim.toml", "--out", "out"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    for n in [
        "no frames",
        "1970-01-01T00:01:40.000Z",
        "(100.000 … 104.900 s",
        "2023-11-14T22:13:20.000Z",
        "do not overlap in time",
        "simulation time? use clock = \"log_time\"",
    ] {
        assert!(err.contains(n), "`{n}` missing from:\n{err}");
    }
    // On log times the same recording gives its frames.
    std::fs::write(
        d.join("sim_log.toml"),
        std::fs::read_to_string(d.join("sim.toml"))
            .unwrap()
            .replace("\"header\"", "\"log_time\""),
    )
    .unwrap();
    let out = lfdpipe(d, &["ingest", "sim.bag", "--map", "sim_log.toml", "--out", "out_log"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // One max_staleness for a 1 Hz topic: few frames, and the warning names the topic.
    std::fs::write(
        d.join("amcl.toml"),
        "fps = 30\nmax_staleness = 0.05\n[state]\n\"/amcl_pose\" = [\"pose.pose.position.x\"]\n[action]\n\"/cmd_vel\" = [\"linear.x\"]\n",
    )
    .unwrap();
    let out = lfdpipe(
        d,
        &["ingest", "robot.bag", "--map", "amcl.toml", "--out", "out", "--json"],
    );
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let w = v["warnings"].to_string();
    assert!(
        w.contains("fewer than half of the") && w.contains("`/amcl_pose` made most frames stale"),
        "{w}"
    );
}

#[test]
fn inspect_tf_prints_each_tree_with_rates_and_static_links() {
    let Some(dir) = recordings() else { return };
    let d = dir.path();
    for rec in ["robot.bag", "robot2"] {
        let out = lfdpipe(d, &["inspect", rec, "--tf"]);
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        assert!(text.contains("on /tf + /tf_static (3 link(s)"), "{text}");
        assert!(text.contains("on /nav2/tf + /nav2/tf_static (5 link(s)"), "{text}");
        assert!(text.contains("map\n└─ odom"), "{text}");
        assert!(
            text.contains("   └─ base_link") && text.contains("      └─ camera"),
            "{text}"
        );
        assert!(text.contains("static") && text.contains(" Hz"), "{text}");
        let out = lfdpipe(d, &["inspect", rec, "--tf", "--json"]);
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let main = v["trees"]
            .as_array()
            .unwrap()
            .iter()
            .find(|t| t["topics"][0] == "/tf")
            .unwrap();
        let links = main["links"].as_array().unwrap();
        let camera = links.iter().find(|l| l["child"] == "camera").unwrap();
        assert_eq!(camera["static"], true);
        let base = links.iter().find(|l| l["child"] == "base_link").unwrap();
        let rate = base["rate_hz"].as_f64().unwrap();
        assert!((40.0..55.0).contains(&rate), "{base}");
        assert_eq!(base["parent"], "odom", "ROS 1's leading / dropped: {base}");
    }
    let out = lfdpipe(d, &["inspect", "nothing.bag", "--tf"]);
    assert_eq!(out.status.code(), Some(2));
}
