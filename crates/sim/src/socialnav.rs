//! The RLT* social-navigation world (thesis §4.5.1, benchmarks.md §3): a room with people at
//! random positions and orientations and a few round obstacles; the robot crosses the room
//! from one side to the other. Ground-truth demonstrations are paths planned by a long RRT*
//! under the ground-truth weights w_gt and features (S1 in scenario 1, S2 in scenario 2).
//!
//! Draws, in order, from the scene's stream: start (x, y, θ), goal (x, y), the number of
//! people, each person (x, y, θ; redrawn while within `keep_clear` of the start or goal), each
//! obstacle (x, y, r; redrawn while it covers a person, the start or the goal).

use crate::{Result, SimError};
use lfdpipe_algo::plan::{Disc, ObstacleMap, Pose, Rect, Robot};
use lfdpipe_algo::rlt::tree_seed;
use lfdpipe_algo::rlt::{plan_fresh, PlannerConfig};
use lfdpipe_algo::rlt::{Demo, Person, Scene, Social, K};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::f64::consts::PI;

#[derive(Debug, Clone, PartialEq)]
pub struct World {
    pub room: Rect,
    /// People per scene, inclusive range.
    pub people: (usize, usize),
    pub obstacles: usize,
    /// Obstacle radii, uniform in this range (m).
    pub obstacle_radius: (f64, f64),
    /// The robot's radius (m).
    pub clearance: f64,
    /// People and obstacles stay this far from the start and the goal (m).
    pub keep_clear: f64,
}

impl Default for World {
    fn default() -> Self {
        World {
            room: Rect {
                x0: 0.0,
                y0: 0.0,
                x1: 8.0,
                y1: 8.0,
            },
            people: (3, 6),
            obstacles: 2,
            obstacle_radius: (0.3, 0.6),
            clearance: 0.2,
            keep_clear: 0.8,
        }
    }
}

/// The two learning scenarios of the thesis.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scenario {
    /// 1: demonstrations and learner share S1; only w_gt is unknown.
    UnknownWeights,
    /// 2: demonstrations use S2, the learner S1.
    UnknownWeightsAndFeatures,
}

impl Scenario {
    pub fn name(&self) -> &'static str {
        match self {
            Scenario::UnknownWeights => "unknown-weights",
            Scenario::UnknownWeightsAndFeatures => "unknown-weights-and-features",
        }
    }

    pub fn parse(s: &str) -> Result<Scenario> {
        match s {
            "unknown-weights" | "1" => Ok(Scenario::UnknownWeights),
            "unknown-weights-and-features" | "2" => Ok(Scenario::UnknownWeightsAndFeatures),
            other => Err(SimError::config(format!(
                "unknown scenario `{other}`; the scenarios are unknown-weights, unknown-weights-and-features"
            ))),
        }
    }

    /// The features the demonstrator's cost uses.
    pub fn ground_truth_social(&self) -> Social {
        match self {
            Scenario::UnknownWeights => Social::S1,
            Scenario::UnknownWeightsAndFeatures => Social::S2,
        }
    }
}

/// w_gt over (length, social ×3, goal linear/exponential/logarithmic, obstacle). The thesis
/// does not publish its weights; these make people matter as much as a detour of a metre or
/// two: passing through a person costs about what 3–5 m of path does (S1: the on-person
/// Gaussian, σ = 0.3, integrates to ≈ 0.75 across a person; S2: personal space is ≈ 1.5 m
/// wide).
pub fn w_gt(social: Social) -> [f64; K] {
    match social {
        Social::S1 => [1.0, 2.0, 1.0, 4.0, 0.05, 0.0, 0.3, 0.5],
        Social::S2 => [1.0, 0.5, 1.0, 2.0, 0.05, 0.0, 0.3, 0.5],
    }
}

impl World {
    /// One random scene.
    pub fn scene(&self, rng: &mut ChaCha8Rng) -> Result<Scene> {
        let r = &self.room;
        let margin = 0.5;
        let start = Pose::new(
            rng.random_range(r.x0 + margin..r.x0 + 1.5),
            rng.random_range(r.y0 + 1.0..r.y1 - 1.0),
            rng.random_range(-PI / 2.0..PI / 2.0),
        );
        let goal = Pose::new(
            rng.random_range(r.x1 - 1.5..r.x1 - margin),
            rng.random_range(r.y0 + 1.0..r.y1 - 1.0),
            0.0,
        );
        let clear = |x: f64, y: f64, d: f64| (x - start.x).hypot(y - start.y) > d && (x - goal.x).hypot(y - goal.y) > d;
        let n = rng.random_range(self.people.0..=self.people.1);
        let mut people = Vec::with_capacity(n);
        while people.len() < n {
            let (x, y) = (
                rng.random_range(r.x0 + 1.5..r.x1 - 1.5),
                rng.random_range(r.y0 + margin..r.y1 - margin),
            );
            let theta = rng.random_range(-PI..PI);
            if clear(x, y, self.keep_clear) {
                people.push(Person { x, y, theta });
            }
        }
        let mut discs = Vec::with_capacity(self.obstacles);
        while discs.len() < self.obstacles {
            let rad = rng.random_range(self.obstacle_radius.0..=self.obstacle_radius.1);
            let (x, y) = (
                rng.random_range(r.x0 + 2.0..r.x1 - 2.0),
                rng.random_range(r.y0 + 1.0..r.y1 - 1.0),
            );
            let off_people = people.iter().all(|p| (x - p.x).hypot(y - p.y) > rad + 0.4);
            if off_people && clear(x, y, rad + self.keep_clear) {
                discs.push(Disc { x, y, r: rad });
            }
        }
        Ok(Scene {
            people,
            start,
            goal,
            map: ObstacleMap::new(*r, discs, Vec::new(), self.clearance)?,
        })
    }

    /// `n` ground-truth demonstrations (scene k from stream k of `seed`), each planned by
    /// RRT* with `vertices` vertices under w_gt, in parallel.
    pub fn demonstrations(
        &self,
        robot: Robot,
        scenario: Scenario,
        n: usize,
        vertices: usize,
        seed: u64,
    ) -> Result<Vec<Demo>> {
        let social = scenario.ground_truth_social();
        let w = w_gt(social);
        let mut cfg = PlannerConfig::new(robot);
        cfg.vertices = vertices;
        (0..n)
            .into_par_iter()
            .map(|k| {
                let scene = self.scene(&mut super::episode_rng(seed, k as u64))?;
                let planned = plan_fresh(&cfg, &scene, social, None, tree_seed(seed, k, usize::MAX), &w, 0.0).map_err(
                    |source| SimError::GroundTruth {
                        episode: k as u64,
                        source,
                    },
                )?;
                Ok(Demo {
                    scene,
                    path: planned.path,
                })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::episode_rng;

    #[test]
    fn scenes_are_free_where_they_must_be_and_repeat_from_their_seed() {
        let world = World::default();
        for k in 0..50 {
            let scene = world.scene(&mut episode_rng(4, k)).unwrap();
            assert_eq!(scene, world.scene(&mut episode_rng(4, k)).unwrap());
            let (s, g) = (scene.start, scene.goal);
            assert!(scene.map.is_free(s.x, s.y) && scene.map.is_free(g.x, g.y));
            assert!(g.x - s.x > 4.0, "start and goal across the room");
            assert!((world.people.0..=world.people.1).contains(&scene.people.len()));
            for p in &scene.people {
                assert!((p.x - s.x).hypot(p.y - s.y) > world.keep_clear);
                assert!((p.x - g.x).hypot(p.y - g.y) > world.keep_clear);
            }
            assert_eq!(scene.map.discs.len(), world.obstacles);
        }
    }

    #[test]
    fn ground_truth_demonstrations_join_start_and_goal_without_collisions() {
        let world = World::default();
        let demos = world
            .demonstrations(Robot::Holonomic, Scenario::UnknownWeightsAndFeatures, 2, 500, 9)
            .unwrap();
        for d in &demos {
            assert_eq!(d.path[0], d.scene.start);
            assert!(d.path.last().unwrap().planar_distance(&d.scene.goal) <= 0.3);
            assert!(d.scene.map.path_is_free(&d.path));
        }
        assert_eq!(Scenario::parse("2").unwrap(), Scenario::UnknownWeightsAndFeatures);
        assert!(Scenario::parse("3").is_err());
    }
}
