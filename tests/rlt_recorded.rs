//! RLT* on recorded scenes (issue 24, item 3): ROS 1 bags written by rosbags
//! (tests/peers/rlt_scene_bags.py: a latched nav_msgs/OccupancyGrid, PoseArray people, a
//! PoseStamped goal, odometry and commands; demonstrations by a planner that keeps away from
//! people) → `ingest --map` → `rlt` with the scene's columns named. Without a ground truth the
//! held-out score is how close the planned paths come to the demonstrations: the learned
//! weights must plan the held-out scenes closer than the shortest-path weights they start from.

use crate::common;
use lfdpipe_table::MetricsTable;
use std::process::Command;

const PIPELINE: &str = r#"
[stages.data]
kind = "ingest"
deps = ["rec"]
outs = ["out/data"]
[stages.data.params]
map = "rec/map.toml"

[stages.learn]
kind = "rlt"
deps = ["out/data"]
outs = ["out/w.parquet", "out/p.parquet", "out/m.parquet"]
[stages.learn.params]
method = "rlt"
robot = "holonomic"
budget = 600
train = 10
iterations = 30
seed = 1
people_column = "observation.humans"
goal_column = "observation.nav_goal"
grid_column = "observation.map_data"
grid_info_column = "observation.map_info"
clearance = 0.2
"#;

/// A workspace holding the recordings (16 episodes) in `rec/`.
fn workspace(pipeline: &str) -> common::Workspace {
    let ws = common::Workspace::new(pipeline);
    let out = Command::new("python3")
        .arg(common::peer_script("rlt_scene_bags.py"))
        .arg(ws.path("rec"))
        .args(["--episodes", "16", "--seed", "3"])
        .output()
        .expect("run python3");
    assert!(
        out.status.success(),
        "rlt_scene_bags.py failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    ws
}

#[test]
fn rlt_recorded_scenes_learn_to_plan_closer_to_the_held_out_demonstrations() {
    let ws = workspace(PIPELINE);
    let (code, st, v) = ws.run(&[]);
    assert_eq!(code, 0, "{v}");
    assert_eq!(st, common::expect(&[("data", "ran"), ("learn", "ran")]));
    let m = MetricsTable::read(&ws.path("out/m.parquet")).unwrap();
    assert_eq!(m.rows, 1);
    assert_eq!(m.text("scenario").unwrap(), &["recorded"]);
    let get = |c: &str| m.number(c).unwrap()[0];
    // No ground truth: no cost difference.
    assert_eq!((get("cost_diff"), get("initial_cost_diff")), (None, None));
    let (learned, initial) = (
        get("closest_point_distance").unwrap(),
        get("initial_closest_point_distance").unwrap(),
    );
    eprintln!(
        "held-out mean closest-point distance: learned {learned:.3} m, initial {initial:.3} m; final point {:?} vs {:?}; cost gap {:?} vs {:?}",
        get("final_point_distance"),
        get("initial_final_point_distance"),
        get("cost_gap"),
        get("initial_cost_gap")
    );
    assert!(
        learned < 0.8 * initial,
        "learned {learned} m against initial {initial} m"
    );
    for c in [
        "final_point_distance",
        "initial_final_point_distance",
        "cost_gap",
        "initial_cost_gap",
    ] {
        assert!(get(c).is_some_and(f64::is_finite), "{c}");
    }
    // The shortest path walks through the people; the learned cost weighs being near them.
    let w = MetricsTable::read(&ws.path("out/w.parquet")).unwrap();
    let social: f64 = w
        .text("feature")
        .unwrap()
        .iter()
        .zip(w.number("weight").unwrap())
        .filter(|(f, _)| f.starts_with("s1_"))
        .map(|(_, x)| x.unwrap())
        .sum();
    assert!(social > 0.0, "social weights {social}");
    // 6 held-out episodes.
    let p = MetricsTable::read(&ws.path("out/p.parquet")).unwrap();
    let episodes: std::collections::BTreeSet<i64> = p
        .number("episode_index")
        .unwrap()
        .iter()
        .map(|e| e.unwrap() as i64)
        .collect();
    assert_eq!(episodes.len(), 6);
}

#[test]
fn rlt_recorded_a_missing_scene_column_is_refused_naming_it() {
    let ws = workspace(&PIPELINE.replace("\"observation.map_data\"", "\"observation.occupancy\""));
    let out = ws.cmd(&["run"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("no column `observation.occupancy`"), "{err}");
    // It says what there is to name instead.
    assert!(err.contains("observation.map_data"), "{err}");
    assert!(!ws.path("out/m.parquet").exists());
    // A grid without its info is a param refusal before anything runs.
    ws.set_pipeline(&PIPELINE.replace("grid_info_column = \"observation.map_info\"\n", ""));
    let out = ws.cmd(&["run"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("`grid_info_column`"), "{err}");
}
