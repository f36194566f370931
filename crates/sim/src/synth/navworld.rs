//! Nav-World demonstrations as recordings. Per control step j of episode k, at
//! `t = 2026-01-01T00:00:00Z + k·1000 s + j/10 s` (log time = publish time = header stamp):
//!
//! | topic | type | content |
//! | --- | --- | --- |
//! | `/navworld/pose` | geometry_msgs/PoseStamped | agent position (z = 0, identity orientation) |
//! | `/navworld/landmarks` | lfdpipe_msgs/Landmarks | `relative` = the 8-dim state, `absolute` = landmarks |
//! | `/cmd_vel` | geometry_msgs/Twist | the action taken at step j: `linear.x`, `linear.y` |
//! | `/navworld/subtask` | lfdpipe_msgs/SubTask | ground truth: position in the sketch, its name |
//! | `/navworld/sketch` | lfdpipe_msgs/Sketch | once, at the first step: the sub-task names |
//! | `/navworld/outcome` | std_msgs/String | once, at the last step: `success` or `failure` |
//!
//! Only steps that have an action are published (not the state the last action leads to), so
//! every per-step topic has the same first and last times. Sub-task names are `landmark_<i>`.

use super::{Episode, Stamped, TopicDecl, World};
use crate::navworld::{collection_demo, subtask_name, Demo};
use lfdpipe_formats::Value;

pub struct NavWorldSynth;

/// Control rate of the recordings.
pub const FPS: i64 = 10;
/// 2026-01-01T00:00:00Z: episode k starts `k · EPISODE_SPACING_S` later.
pub const EPOCH_S: i64 = 1_767_225_600;
pub const EPISODE_SPACING_S: i64 = 1000;
pub const FRAME_ID: &str = "map";

const POSE: usize = 0;
const LANDMARKS: usize = 1;
const CMD_VEL: usize = 2;
const SUBTASK: usize = 3;
const SKETCH: usize = 4;
const OUTCOME: usize = 5;

pub const TOPICS: [TopicDecl; 6] = [
    TopicDecl {
        topic: "/navworld/pose",
        type_name: "geometry_msgs/PoseStamped",
    },
    TopicDecl {
        topic: "/navworld/landmarks",
        type_name: "lfdpipe_msgs/Landmarks",
    },
    TopicDecl {
        topic: "/cmd_vel",
        type_name: "geometry_msgs/Twist",
    },
    TopicDecl {
        topic: "/navworld/subtask",
        type_name: "lfdpipe_msgs/SubTask",
    },
    TopicDecl {
        topic: "/navworld/sketch",
        type_name: "lfdpipe_msgs/Sketch",
    },
    TopicDecl {
        topic: "/navworld/outcome",
        type_name: "std_msgs/String",
    },
];

const MAP_TOML: &str = r#"# How `lfdpipe ingest --map` turns lfdpipe synth navworld recordings into trajectories.
# observation.state names: rel_x0, rel_y0, rel_x1, rel_y1, rel_x2, rel_y2, rel_x3, rel_y3
#   (agent position minus landmark i); action names: dx, dy (velocity per step).
fps = 10
clock = "log_time"
align = "asof"
max_staleness = 0.25
[state]
"/navworld/landmarks" = ["relative[0]", "relative[1]", "relative[2]", "relative[3]", "relative[4]", "relative[5]", "relative[6]", "relative[7]"]
[action]
"/cmd_vel" = ["linear.x", "linear.y"]
[columns]
"subtask_index" = { topic = "/navworld/subtask", field = "index" }
[episode]
split = "recording"
label = { topic = "/navworld/outcome", field = "data" }
sketch = { topic = "/navworld/sketch", field = "subtasks" }
"#;

/// Start time of episode `k`, in ns since the epoch.
pub fn episode_start_ns(k: u64) -> i64 {
    // k ≤ MAX_EPISODES, so this stays far inside i64 (and inside 2038).
    (EPOCH_S + k as i64 * EPISODE_SPACING_S) * 1_000_000_000
}

/// Time of step `j` of an episode starting at `t0`.
pub fn step_time_ns(t0: i64, j: usize) -> i64 {
    t0 + j as i64 * (1_000_000_000 / FPS)
}

/// A std_msgs/Header in the `map` frame: step `seq` at `t` (ns). Shared by the worlds that
/// record in the map frame (socialnav, social).
pub(super) fn header(seq: usize, t: i64) -> Value {
    Value::Header {
        seq: seq as u32,
        stamp_ns: t,
        frame_id: FRAME_ID.into(),
    }
}

fn vec3(x: f64, y: f64, z: f64) -> Value {
    Value::Msg(vec![Value::F64(x), Value::F64(y), Value::F64(z)])
}

/// The messages of one demonstration starting at `t0`.
pub fn messages(demo: &Demo, t0: i64) -> Vec<Stamped> {
    let absolute: Vec<f64> = demo.landmarks.iter().flatten().copied().collect();
    let names: Vec<String> = demo.sketch.iter().map(|&l| subtask_name(l)).collect();
    let mut out = Vec::with_capacity(4 * demo.steps.len() + 2);
    let mut push = |topic, time_ns, msg| out.push(Stamped { topic, time_ns, msg });
    let last = demo.steps.len().saturating_sub(1);
    for (j, s) in demo.steps.iter().enumerate() {
        let t = step_time_ns(t0, j);
        if j == 0 {
            push(SKETCH, t, Value::Msg(vec![Value::StrSeq(names.clone())]));
        }
        let pose = Value::Msg(vec![
            vec3(s.position[0], s.position[1], 0.0),
            Value::Msg(vec![Value::F64(0.0), Value::F64(0.0), Value::F64(0.0), Value::F64(1.0)]),
        ]);
        push(POSE, t, Value::Msg(vec![header(j, t), pose]));
        push(
            LANDMARKS,
            t,
            Value::Msg(vec![
                header(j, t),
                Value::F64Array(s.state.to_vec()),
                Value::F64Array(absolute.clone()),
            ]),
        );
        push(
            CMD_VEL,
            t,
            Value::Msg(vec![vec3(s.action[0], s.action[1], 0.0), vec3(0.0, 0.0, 0.0)]),
        );
        // A sketch position fits u8: sketches are a handful of sub-tasks.
        let index = u8::try_from(s.subtask).unwrap_or(u8::MAX);
        push(
            SUBTASK,
            t,
            Value::Msg(vec![
                header(j, t),
                Value::U8(index),
                Value::Str(names[s.subtask].clone()),
            ]),
        );
        if j == last {
            let outcome = if demo.success { "success" } else { "failure" };
            push(OUTCOME, t, Value::Msg(vec![Value::Str(outcome.into())]));
        }
    }
    out
}

impl World for NavWorldSynth {
    fn name(&self) -> &'static str {
        "navworld"
    }
    fn summary(&self) -> &'static str {
        "TACO Nav-World (thesis §6.4.1): an expert visits 3 of 4 noisy landmarks in the order of a sketch; 8-dim state, 2-dim velocity action, ground-truth sub-tasks"
    }
    fn episode(&self, seed: u64, episode: u64) -> Episode {
        let demo = collection_demo(seed, episode);
        Episode {
            topics: TOPICS.to_vec(),
            messages: messages(&demo, episode_start_ns(episode)),
        }
    }
    fn map_toml(&self) -> String {
        MAP_TOML.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn per_step_topics_share_first_and_last_times_and_one_offs_are_once() {
        let ep = NavWorldSynth.episode(7, 1);
        let times = |topic: usize| -> Vec<i64> {
            ep.messages
                .iter()
                .filter(|m| m.topic == topic)
                .map(|m| m.time_ns)
                .collect()
        };
        let pose = times(POSE);
        for t in [LANDMARKS, CMD_VEL, SUBTASK] {
            assert_eq!(times(t), pose);
        }
        assert_eq!(times(SKETCH), vec![pose[0]]);
        assert_eq!(times(OUTCOME), vec![*pose.last().unwrap()]);
        assert_eq!(pose[0], episode_start_ns(1));
        assert_eq!(pose[1] - pose[0], 100_000_000);
        // Messages are in time order.
        assert!(ep.messages.windows(2).all(|w| w[0].time_ns <= w[1].time_ns));
    }

    #[test]
    fn the_map_file_is_toml_with_the_topics_we_write() {
        let map: toml::Table = toml::from_str(&NavWorldSynth.map_toml()).unwrap();
        assert_eq!(map["fps"].as_integer(), Some(FPS));
        let topics: Vec<&str> = TOPICS.iter().map(|t| t.topic).collect();
        for section in ["state", "action"] {
            for topic in map[section].as_table().unwrap().keys() {
                assert!(topics.contains(&topic.as_str()), "{topic}");
            }
        }
    }
}
