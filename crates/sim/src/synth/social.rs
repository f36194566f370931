//! The DBSoC social tasks ([`crate::social`]) as recordings: `social-group` and
//! `social-follow`. Per control step j of episode k, at `t = 2026-01-01T00:00:00Z + k·1000 s +
//! j/10 s` (log time = publish time = header stamp):
//!
//! | topic | type | content |
//! | --- | --- | --- |
//! | `/people` | lfdpipe_msgs/People | the tracker's output: ρ, φ, ρ̇, φ̇ (float32), primary flag |
//! | `/cmd_vel` | geometry_msgs/Twist | the pilot's command: `linear.x` = v, `angular.z` = ω |
//! | `/odom/twist` | geometry_msgs/Twist | the robot's measured velocity (`linear.x`, `angular.z`) |
//! | `/robot/pose` | geometry_msgs/PoseStamped | ground truth pose in the world (for inspection) |
//!
//! Every value is the simulator's f32, written exactly (as float32, or as float64 holding an
//! f32), so the frames `ingest --map` makes from these recordings hold the simulator's numbers
//! bit for bit. The default sizes of the thesis: `--episodes 90` (group, 27 000 samples) and
//! `--episodes 100` (follow, 43 500 samples).

use super::navworld::{episode_start_ns, header, step_time_ns};
use super::{Episode, Stamped, TopicDecl, World};
use crate::episode_rng;
use crate::social::{follow, group, Demo};
use lfdpipe_formats::Value;

const PEOPLE: usize = 0;
const CMD_VEL: usize = 1;
const ODOM: usize = 2;
const POSE: usize = 3;

pub const TOPICS: [TopicDecl; 4] = [
    TopicDecl {
        topic: "/people",
        type_name: "lfdpipe_msgs/People",
    },
    TopicDecl {
        topic: "/cmd_vel",
        type_name: "geometry_msgs/Twist",
    },
    TopicDecl {
        topic: "/odom/twist",
        type_name: "geometry_msgs/Twist",
    },
    TopicDecl {
        topic: "/robot/pose",
        type_name: "geometry_msgs/PoseStamped",
    },
];

const MAP_TOML: &str = r#"# How `lfdpipe ingest --map` turns lfdpipe synth social-group / social-follow recordings into
# trajectories. observation.state: the robot's measured velocity (v, w); action: the pilot's
# command (v, w); observation.people: the tracked people (rho, phi, rho_dot, phi_dot, primary).
fps = 10
clock = "log_time"
align = "asof"
max_staleness = 0.25
[state]
"/odom/twist" = ["linear.x", "angular.z"]
[action]
"/cmd_vel" = ["linear.x", "angular.z"]
[columns]
"observation.people" = { topic = "/people", field = "people" }
[episode]
split = "recording"
label = "success"
"#;

fn twist(v: f32, w: f32) -> Value {
    let vec3 = |x: f64, y: f64, z: f64| Value::Msg(vec![Value::F64(x), Value::F64(y), Value::F64(z)]);
    Value::Msg(vec![vec3(v as f64, 0.0, 0.0), vec3(0.0, 0.0, w as f64)])
}

/// The messages of one demonstration starting at `t0`.
pub fn messages(demo: &Demo, t0: i64) -> Vec<Stamped> {
    let mut out = Vec::with_capacity(4 * demo.steps.len());
    for (j, s) in demo.steps.iter().enumerate() {
        let t = step_time_ns(t0, j);
        let header = header(j, t);
        let people = s
            .people
            .iter()
            .map(|p| {
                Value::Msg(vec![
                    Value::F32(p.rho),
                    Value::F32(p.phi),
                    Value::F32(p.rho_dot),
                    Value::F32(p.phi_dot),
                    Value::Bool(p.primary),
                ])
            })
            .collect();
        out.push(Stamped {
            topic: PEOPLE,
            time_ns: t,
            msg: Value::Msg(vec![header.clone(), Value::Seq(people)]),
        });
        out.push(Stamped {
            topic: CMD_VEL,
            time_ns: t,
            msg: twist(s.action[0], s.action[1]),
        });
        out.push(Stamped {
            topic: ODOM,
            time_ns: t,
            msg: twist(s.odometry[0], s.odometry[1]),
        });
        let [x, y, theta] = s.pose.map(|v| v as f64);
        let pose = Value::Msg(vec![
            Value::Msg(vec![Value::F64(x), Value::F64(y), Value::F64(0.0)]),
            Value::Msg(vec![
                Value::F64(0.0),
                Value::F64(0.0),
                Value::F64((theta / 2.0).sin()),
                Value::F64((theta / 2.0).cos()),
            ]),
        ]);
        out.push(Stamped {
            topic: POSE,
            time_ns: t,
            msg: Value::Msg(vec![header, pose]),
        });
    }
    out
}

/// The group-interaction task.
pub struct SocialGroupSynth;
/// The following task.
pub struct SocialFollowSynth;

/// Demonstration `episode` of the group task seeded with `seed`.
pub fn group_demo(seed: u64, episode: u64) -> Demo {
    group::demo(&group::GroupTask::DEFAULT, &mut episode_rng(seed, episode))
}

/// Demonstration `episode` of the following task seeded with `seed`.
pub fn follow_demo(seed: u64, episode: u64) -> Demo {
    follow::demo(&follow::FollowTask::DEFAULT, &mut episode_rng(seed, episode))
}

impl World for SocialGroupSynth {
    fn name(&self) -> &'static str {
        "social-group"
    }
    fn summary(&self) -> &'static str {
        "DBSoC group interaction (thesis §5.2.1): a conversation group changes size and shape among bystanders; a group-aware pilot keeps the robot in the circle facing its centre; noisy people tracks (misses, false positives), (v, ω) commands; 300 steps per episode, thesis size --episodes 90"
    }
    fn episode(&self, seed: u64, episode: u64) -> Episode {
        Episode {
            topics: TOPICS.to_vec(),
            messages: messages(&group_demo(seed, episode), episode_start_ns(episode)),
        }
    }
    fn map_toml(&self) -> String {
        MAP_TOML.to_string()
    }
}

impl World for SocialFollowSynth {
    fn name(&self) -> &'static str {
        "social-follow"
    }
    fn summary(&self) -> &'static str {
        "DBSoC following (thesis §5.2.2): two people walk, turn, stop and change formation among bystanders; the pilot follows the pair; noisy people tracks (misses, false positives), (v, ω) commands; 435 steps per episode, thesis size --episodes 100"
    }
    fn episode(&self, seed: u64, episode: u64) -> Episode {
        Episode {
            topics: TOPICS.to_vec(),
            messages: messages(&follow_demo(seed, episode), episode_start_ns(episode)),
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
    fn every_step_publishes_each_topic_once_at_the_same_time() {
        let ep = SocialGroupSynth.episode(3, 1);
        let times = |topic: usize| -> Vec<i64> {
            ep.messages
                .iter()
                .filter(|m| m.topic == topic)
                .map(|m| m.time_ns)
                .collect()
        };
        let people = times(PEOPLE);
        assert_eq!(people.len(), 300);
        for t in [CMD_VEL, ODOM, POSE] {
            assert_eq!(times(t), people);
        }
        assert_eq!(people[0], episode_start_ns(1));
        assert!(ep.messages.windows(2).all(|w| w[0].time_ns <= w[1].time_ns));
    }

    #[test]
    fn the_map_file_names_the_topics_we_write() {
        let map: toml::Table = toml::from_str(&SocialFollowSynth.map_toml()).unwrap();
        let topics: Vec<&str> = TOPICS.iter().map(|t| t.topic).collect();
        for section in ["state", "action"] {
            for topic in map[section].as_table().unwrap().keys() {
                assert!(topics.contains(&topic.as_str()), "{topic}");
            }
        }
        assert_eq!(map["columns"]["observation.people"]["topic"].as_str(), Some("/people"));
    }
}
