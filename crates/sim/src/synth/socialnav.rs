//! RLT* social-navigation demonstrations (thesis §4.5.1) as recordings: episode k is the
//! ground-truth path through scene k of `sim::socialnav` (a long RRT* under w_gt), one robot
//! pose per control step at `t = 2026-01-01T00:00:00Z + k·1000 s + j/10 s`:
//!
//! | topic | type | content |
//! | --- | --- | --- |
//! | `/robot/pose2d` | geometry_msgs/Pose2D | the robot's pose along the path (x, y, θ) |
//! | `/cmd_vel` | geometry_msgs/Twist | the velocity to the next pose, map frame (`linear.x`, `linear.y`, `angular.z`); 0 at the last |
//! | `/people` | geometry_msgs/PoseArray | the people (position, heading as a yaw quaternion), as a tracker publishes them |
//! | `/goal` | geometry_msgs/PoseStamped | the navigation goal |
//! | `/obstacles` | lfdpipe_msgs/DiscObstacles | the room's bounds, the robot's clearance, the round obstacles |
//! | `/socialnav/outcome` | std_msgs/String | once, at the last step: `success`, or `failure` when no path was found |
//!
//! The scene topics are published at every step (a people tracker and a costmap publish at
//! the control rate), so `ingest --map` carries them into every frame as `observation.*`
//! columns and the learner rebuilds each scene from its episode's first frame: the scene
//! reaches it only through the recordings. One world per (robot, scenario), as the IRLF
//! gridworld has one per scenario.

use super::navworld::{episode_start_ns, header, step_time_ns, FPS};
use super::{Episode, Stamped, TopicDecl, World};
use crate::episode_rng;
use crate::socialnav::{w_gt, Scenario, World as SocialWorld};
use crate::{Result, SimError};
use lfdpipe_algo::plan::{Pose, Robot};
use lfdpipe_algo::rlt::tree_seed;
use lfdpipe_algo::rlt::{plan_fresh, PlannerConfig};
use lfdpipe_algo::rlt::{Demo, Scene};
use lfdpipe_formats::Value;

/// A (robot, scenario) of the social-navigation world, as a synth world.
pub struct SocialNavSynth {
    pub name: &'static str,
    pub summary: &'static str,
    pub robot: Robot,
    pub scenario: Scenario,
    /// RRT* vertices of each ground-truth path (the pipeline's `demo_vertices`).
    pub vertices: usize,
}

/// The unicycle's heading scale, as `rlt-experiment` and the `rlt` stage use it.
pub const UNICYCLE: Robot = Robot::Unicycle { heading_scale: 0.5 };

pub static HOLONOMIC_UNKNOWN_WEIGHTS: SocialNavSynth = SocialNavSynth {
    name: "socialnav-holonomic-unknown-weights",
    summary: "RLT* social navigation (thesis §4.5.1), holonomic robot, scenario 1: ground-truth paths by RRT* (8000 vertices) under w_gt with the learner's features S1",
    robot: Robot::Holonomic,
    scenario: Scenario::UnknownWeights,
    vertices: 8000,
};

pub static HOLONOMIC_UNKNOWN_FEATURES: SocialNavSynth = SocialNavSynth {
    name: "socialnav-holonomic-unknown-weights-and-features",
    summary: "RLT* social navigation, holonomic robot, scenario 2: ground-truth paths under w_gt with features S2 (the learner has S1)",
    robot: Robot::Holonomic,
    scenario: Scenario::UnknownWeightsAndFeatures,
    vertices: 8000,
};

pub static UNICYCLE_UNKNOWN_WEIGHTS: SocialNavSynth = SocialNavSynth {
    name: "socialnav-unicycle-unknown-weights",
    summary: "RLT* social navigation, unicycle robot with POSQ steering (thesis Table 4.1), scenario 1: ground-truth paths by RRT* (6000 vertices) under w_gt",
    robot: UNICYCLE,
    scenario: Scenario::UnknownWeights,
    vertices: 6000,
};

pub static UNICYCLE_UNKNOWN_FEATURES: SocialNavSynth = SocialNavSynth {
    name: "socialnav-unicycle-unknown-weights-and-features",
    summary: "RLT* social navigation, unicycle robot with POSQ steering, scenario 2 (ground truth S2, learner S1)",
    robot: UNICYCLE,
    scenario: Scenario::UnknownWeightsAndFeatures,
    vertices: 6000,
};

const POSE: usize = 0;
const CMD_VEL: usize = 1;
const PEOPLE: usize = 2;
const GOAL: usize = 3;
const OBSTACLES: usize = 4;
const OUTCOME: usize = 5;

pub const TOPICS: [TopicDecl; 6] = [
    TopicDecl {
        topic: "/robot/pose2d",
        type_name: "geometry_msgs/Pose2D",
    },
    TopicDecl {
        topic: "/cmd_vel",
        type_name: "geometry_msgs/Twist",
    },
    TopicDecl {
        topic: "/people",
        type_name: "geometry_msgs/PoseArray",
    },
    TopicDecl {
        topic: "/goal",
        type_name: "geometry_msgs/PoseStamped",
    },
    TopicDecl {
        topic: "/obstacles",
        type_name: "lfdpipe_msgs/DiscObstacles",
    },
    TopicDecl {
        topic: "/socialnav/outcome",
        type_name: "std_msgs/String",
    },
];

/// The frames columns the scene arrives in (what `experiments::rlt_data` reads).
pub const PEOPLE_COLUMN: &str = "observation.people_poses";
pub const GOAL_COLUMN: &str = "observation.goal";
pub const BOUNDS_COLUMN: &str = "observation.room_bounds";
pub const CLEARANCE_COLUMN: &str = "observation.clearance";
pub const OBSTACLES_COLUMN: &str = "observation.obstacles";

const MAP_TOML: &str = r#"# How `lfdpipe ingest --map` turns lfdpipe synth socialnav-* recordings into trajectories.
# observation.state: the robot's pose (x, y, theta); action: its velocity in the map frame.
# The scene rides along in every frame: observation.people_poses (geometry_msgs/Pose[]),
# observation.goal (geometry_msgs/Pose), observation.room_bounds ([x0, y0, x1, y1]),
# observation.clearance (the robot's radius) and observation.obstacles (discs x, y, radius).
fps = 10
clock = "log_time"
align = "asof"
max_staleness = 0.25
state_names = ["x", "y", "theta"]
action_names = ["vx", "vy", "omega"]
[state]
"/robot/pose2d" = ["x", "y", "theta"]
[action]
"/cmd_vel" = ["linear.x", "linear.y", "angular.z"]
[columns]
"observation.people_poses" = { topic = "/people", field = "poses" }
"observation.goal" = { topic = "/goal", field = "pose" }
"observation.room_bounds" = { topic = "/obstacles", field = "bounds" }
"observation.clearance" = { topic = "/obstacles", field = "clearance" }
"observation.obstacles" = { topic = "/obstacles", field = "discs" }
[episode]
split = "recording"
label = { topic = "/socialnav/outcome", field = "data" }
"#;

/// The ground-truth demonstration of episode `k`: scene k of `seed` planned by RRT* with
/// `vertices` vertices under w_gt — the same as `sim::socialnav::World::demonstrations`
/// gives for k (a test holds the two together).
pub fn demonstration(robot: Robot, scenario: Scenario, vertices: usize, seed: u64, k: u64) -> Result<Demo> {
    let scene = SocialWorld::default().scene(&mut episode_rng(seed, k))?;
    let social = scenario.ground_truth_social();
    let mut cfg = PlannerConfig::new(robot);
    cfg.vertices = vertices;
    let planned = plan_fresh(
        &cfg,
        &scene,
        social,
        None,
        tree_seed(seed, k as usize, usize::MAX),
        &w_gt(social),
        0.0,
    )
    .map_err(|source| SimError::GroundTruth { episode: k, source })?;
    Ok(Demo {
        scene,
        path: planned.path,
    })
}

fn f64s(xs: &[f64]) -> Value {
    Value::Msg(xs.iter().map(|&x| Value::F64(x)).collect())
}

/// geometry_msgs/Pose at (x, y) facing `theta` (a rotation about z).
fn pose_msg(x: f64, y: f64, theta: f64) -> Value {
    Value::Msg(vec![
        f64s(&[x, y, 0.0]),
        f64s(&[0.0, 0.0, (theta / 2.0).sin(), (theta / 2.0).cos()]),
    ])
}

/// The heading a yaw quaternion (rotation about z only) stands for.
pub fn yaw_of(z: f64, w: f64) -> f64 {
    lfdpipe_algo::plan::wrap_angle(2.0 * z.atan2(w))
}

/// The scene's messages at step `seq`, time `t`: people, goal, obstacles.
fn scene_messages(scene: &Scene, seq: usize, t: i64, out: &mut Vec<Stamped>) {
    let people = scene.people.iter().map(|p| pose_msg(p.x, p.y, p.theta)).collect();
    out.push(Stamped {
        topic: PEOPLE,
        time_ns: t,
        msg: Value::Msg(vec![header(seq, t), Value::Seq(people)]),
    });
    let g = scene.goal;
    out.push(Stamped {
        topic: GOAL,
        time_ns: t,
        msg: Value::Msg(vec![header(seq, t), pose_msg(g.x, g.y, g.theta)]),
    });
    let m = &scene.map;
    let b = m.bounds;
    let discs = m.discs.iter().map(|d| f64s(&[d.x, d.y, d.r])).collect();
    out.push(Stamped {
        topic: OBSTACLES,
        time_ns: t,
        msg: Value::Msg(vec![
            header(seq, t),
            Value::F64Array(vec![b.x0, b.y0, b.x1, b.y1]),
            Value::F64(m.clearance),
            Value::Seq(discs),
        ]),
    });
}

/// The messages of one demonstration starting at `t0`; `path` is the demonstrated path, or
/// just the start when none was found (`success` false).
pub fn messages(scene: &Scene, path: &[Pose], success: bool, t0: i64) -> Vec<Stamped> {
    let dt = 1.0 / FPS as f64;
    let mut out = Vec::with_capacity(5 * path.len() + 1);
    for (j, p) in path.iter().enumerate() {
        let t = step_time_ns(t0, j);
        out.push(Stamped {
            topic: POSE,
            time_ns: t,
            msg: f64s(&[p.x, p.y, p.theta]),
        });
        let (vx, vy, omega) = match path.get(j + 1) {
            Some(q) => (
                (q.x - p.x) / dt,
                (q.y - p.y) / dt,
                lfdpipe_algo::plan::wrap_angle(q.theta - p.theta) / dt,
            ),
            None => (0.0, 0.0, 0.0),
        };
        out.push(Stamped {
            topic: CMD_VEL,
            time_ns: t,
            msg: Value::Msg(vec![f64s(&[vx, vy, 0.0]), f64s(&[0.0, 0.0, omega])]),
        });
        scene_messages(scene, j, t, &mut out);
        if j + 1 == path.len() {
            let outcome = if success { "success" } else { "failure" };
            out.push(Stamped {
                topic: OUTCOME,
                time_ns: t,
                msg: Value::Msg(vec![Value::Str(outcome.into())]),
            });
        }
    }
    out
}

impl World for SocialNavSynth {
    fn name(&self) -> &'static str {
        self.name
    }
    fn summary(&self) -> &'static str {
        self.summary
    }
    fn episode(&self, seed: u64, episode: u64) -> Episode {
        let t0 = episode_start_ns(episode);
        let messages = match demonstration(self.robot, self.scenario, self.vertices, seed, episode) {
            Ok(d) => messages(&d.scene, &d.path, true, t0),
            // No path (RRT* missed the goal region) or no scene: a one-step episode labelled
            // `failure`, which the learners skip; the scene's own draw cannot fail for the
            // default room, so the start pose is there.
            Err(_) => match SocialWorld::default().scene(&mut episode_rng(seed, episode)) {
                Ok(scene) => messages(&scene, &[scene.start], false, t0),
                Err(_) => Vec::new(),
            },
        };
        Episode {
            topics: TOPICS.to_vec(),
            messages,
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
    fn a_demonstration_is_the_simulators_and_every_step_carries_the_scene() {
        let sim = SocialWorld::default()
            .demonstrations(Robot::Holonomic, Scenario::UnknownWeights, 2, 300, 5)
            .unwrap();
        let d = demonstration(Robot::Holonomic, Scenario::UnknownWeights, 300, 5, 1).unwrap();
        assert_eq!(d, sim[1]);
        let msgs = messages(&d.scene, &d.path, true, episode_start_ns(1));
        let times =
            |topic: usize| -> Vec<i64> { msgs.iter().filter(|m| m.topic == topic).map(|m| m.time_ns).collect() };
        let pose = times(POSE);
        assert_eq!(pose.len(), d.path.len());
        for t in [CMD_VEL, PEOPLE, GOAL, OBSTACLES] {
            assert_eq!(times(t), pose);
        }
        assert_eq!(times(OUTCOME), vec![*pose.last().unwrap()]);
        assert!(msgs.windows(2).all(|w| w[0].time_ns <= w[1].time_ns));
    }

    #[test]
    fn yaw_quaternions_round_trip() {
        for theta in [-3.0, -1.0, 0.0, 0.5, 3.1] {
            let (z, w) = ((theta / 2.0f64).sin(), (theta / 2.0f64).cos());
            assert!((yaw_of(z, w) - theta).abs() < 1e-12);
        }
    }

    #[test]
    fn the_map_file_is_toml_with_the_topics_we_write() {
        let map: toml::Table = toml::from_str(&HOLONOMIC_UNKNOWN_WEIGHTS.map_toml()).unwrap();
        let topics: Vec<&str> = TOPICS.iter().map(|t| t.topic).collect();
        for section in ["state", "action"] {
            for topic in map[section].as_table().unwrap().keys() {
                assert!(topics.contains(&topic.as_str()), "{topic}");
            }
        }
        let columns = map["columns"].as_table().unwrap();
        for c in [
            PEOPLE_COLUMN,
            GOAL_COLUMN,
            BOUNDS_COLUMN,
            CLEARANCE_COLUMN,
            OBSTACLES_COLUMN,
        ] {
            assert!(columns.contains_key(c), "{c}");
        }
    }
}
