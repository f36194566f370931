//! TACO's Nav-World (thesis §6.4.1, benchmarks.md §5): an agent and four landmarks in the
//! plane; a task is a sketch of landmarks to visit in order.
//!
//! - State: agent position minus each landmark position, flattened (`x0, y0, x1, y1, …`).
//! - Action: a velocity `(dx, dy)`; the transition is `pos += a + ε·‖a‖`, ε ~ N(0, σ²) per
//!   coordinate, σ = `transition_noise`.
//! - The expert heads to the current landmark at speed 0.1 (the remaining distance if shorter).
//! - A sub-task ends when the agent is within `reach_radius` of its landmark; one that takes
//!   more than `max_steps_per_subtask` steps fails the episode.
//!
//! Determinism: all randomness comes from the [`ChaCha8Rng`] handed in, drawn in a fixed order
//! (landmarks x0, y0 … x3, y3, then the start x, y, then two normals per step), and distances use
//! `sqrt` (correctly rounded everywhere) rather than `hypot` (the platform's libm). The normal
//! sampler's rare tail draws use `ln`, which comes from the platform's libm too: the numbers are
//! the same on every platform whose libm rounds `ln` the same, which the common ones do.

use crate::{Result, SimError};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

pub const LANDMARKS: usize = 4;
/// Agent position minus each landmark position.
pub const STATE_DIM: usize = 2 * LANDMARKS;
pub const ACTION_DIM: usize = 2;

/// Where the landmarks are on average; each coordinate is perturbed at every reset.
pub const LANDMARK_MEANS: [[f64; 2]; LANDMARKS] = [[0.8, 1.0], [0.7, 0.2], [0.1, 0.3], [0.2, 1.2]];

/// The agent starts uniform in `[START_LOW, START_HIGH]²`.
pub const START_LOW: f64 = 0.2;
pub const START_HIGH: f64 = 0.5;

/// The expert's speed (distance per step).
pub const EXPERT_SPEED: f64 = 0.1;

/// The 12 training sketches (L = 3) of the thesis; episode k uses `TRAINING_SKETCHES[k % 12]`.
pub const TRAINING_SKETCHES: [[usize; 3]; 12] = [
    [0, 1, 3],
    [1, 2, 3],
    [3, 2, 1],
    [2, 3, 0],
    [1, 2, 0],
    [1, 0, 2],
    [1, 3, 2],
    [0, 3, 2],
    [1, 2, 3],
    [3, 2, 0],
    [2, 1, 3],
    [1, 3, 0],
];

/// A world's noise and termination settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Config {
    /// σ of the per-coordinate transition noise, scaled by ‖a‖.
    pub transition_noise: f64,
    /// σ of the per-coordinate landmark perturbation at reset.
    pub location_noise: f64,
    /// A sub-task is done when the agent is this close to its landmark.
    pub reach_radius: f64,
    /// A sub-task not done after this many steps fails the episode.
    pub max_steps_per_subtask: usize,
}

impl Config {
    /// How the demonstrations are collected. The step cap is ours (the thesis gives none for
    /// collection): the expert needs at most ~15 steps per sub-task, so 100 is never reached by
    /// the expert unless something is wrong, and nothing can loop forever.
    pub const COLLECTION: Config = Config {
        transition_noise: 0.01,
        location_noise: 0.3,
        reach_radius: 0.001,
        max_steps_per_subtask: 100,
    };
    /// How a learned policy is evaluated.
    pub const EVALUATION: Config = Config {
        transition_noise: 0.02,
        location_noise: 0.1,
        reach_radius: 0.03,
        max_steps_per_subtask: 100,
    };
}

/// The name of the sub-task "go to landmark `i`", as recordings and tables spell it.
pub fn subtask_name(landmark: usize) -> String {
    format!("landmark_{landmark}")
}

/// The sketch of episode `episode` in the collection set.
pub fn training_sketch(episode: u64) -> [usize; 3] {
    TRAINING_SKETCHES[(episode % TRAINING_SKETCHES.len() as u64) as usize]
}

/// Where an episode stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    Running,
    /// Every sub-task of the sketch was done.
    Succeeded,
    /// A sub-task ran out of steps.
    Failed,
}

/// What one [`NavWorld::step`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepResult {
    /// The state after the step.
    pub state: [f64; STATE_DIM],
    /// The step completed the current sub-task.
    pub reached: bool,
    pub status: Status,
}

/// One Nav-World episode in progress: create with [`NavWorld::reset`], then [`NavWorld::step`]
/// until the status is no longer `Running`.
#[derive(Debug, Clone)]
pub struct NavWorld {
    cfg: Config,
    rng: ChaCha8Rng,
    landmarks: [[f64; 2]; LANDMARKS],
    pos: [f64; 2],
    sketch: Vec<usize>,
    /// Position in `sketch` of the sub-task being done.
    current: usize,
    steps_in_subtask: usize,
    status: Status,
}

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    rng.sample(StandardNormal)
}

fn norm(v: [f64; 2]) -> f64 {
    (v[0] * v[0] + v[1] * v[1]).sqrt()
}

impl NavWorld {
    /// Starts an episode of `sketch` (landmark indices, visited in order): perturbs the
    /// landmarks and places the agent, drawing from `rng`.
    pub fn reset(cfg: Config, sketch: &[usize], mut rng: ChaCha8Rng) -> Result<NavWorld> {
        if sketch.is_empty() {
            return Err(SimError::world("a Nav-World sketch needs at least one landmark"));
        }
        if let Some(bad) = sketch.iter().find(|&&l| l >= LANDMARKS) {
            return Err(SimError::world(format!(
                "Nav-World has landmarks 0 to {}; the sketch names landmark {bad}",
                LANDMARKS - 1
            )));
        }
        let mut landmarks = LANDMARK_MEANS;
        for l in landmarks.iter_mut() {
            for c in l.iter_mut() {
                *c += cfg.location_noise * normal(&mut rng);
            }
        }
        let x = rng.random_range(START_LOW..=START_HIGH);
        let y = rng.random_range(START_LOW..=START_HIGH);
        Ok(NavWorld {
            cfg,
            rng,
            landmarks,
            pos: [x, y],
            sketch: sketch.to_vec(),
            current: 0,
            steps_in_subtask: 0,
            status: Status::Running,
        })
    }

    pub fn config(&self) -> &Config {
        &self.cfg
    }
    pub fn sketch(&self) -> &[usize] {
        &self.sketch
    }
    pub fn landmarks(&self) -> [[f64; 2]; LANDMARKS] {
        self.landmarks
    }
    pub fn position(&self) -> [f64; 2] {
        self.pos
    }
    pub fn status(&self) -> Status {
        self.status
    }
    /// Position in the sketch of the sub-task being done (the sketch's length once done).
    pub fn subtask(&self) -> usize {
        self.current
    }

    /// Agent position minus each landmark position, flattened.
    pub fn state(&self) -> [f64; STATE_DIM] {
        let mut s = [0.0; STATE_DIM];
        for (i, l) in self.landmarks.iter().enumerate() {
            s[2 * i] = self.pos[0] - l[0];
            s[2 * i + 1] = self.pos[1] - l[1];
        }
        s
    }

    /// The expert's action: towards the current landmark at [`EXPERT_SPEED`], or the whole
    /// remaining distance if it is shorter. Zero once the episode is over.
    pub fn expert_action(&self) -> [f64; ACTION_DIM] {
        let Some(&target) = self.sketch.get(self.current).filter(|_| self.status == Status::Running) else {
            return [0.0, 0.0];
        };
        let l = self.landmarks[target];
        let d = [l[0] - self.pos[0], l[1] - self.pos[1]];
        let n = norm(d);
        if n <= EXPERT_SPEED {
            d
        } else {
            let k = EXPERT_SPEED / n;
            [d[0] * k, d[1] * k]
        }
    }

    /// Moves the agent by `action` with the transition noise, leaving the sub-task
    /// bookkeeping alone: for controllers that decide themselves when a sub-task ends (a
    /// learned policy's STOP), as TACO's evaluation does.
    pub fn move_agent(&mut self, action: [f64; ACTION_DIM]) -> [f64; STATE_DIM] {
        let speed = norm(action);
        let (ex, ey) = (normal(&mut self.rng), normal(&mut self.rng));
        self.pos[0] += action[0] + self.cfg.transition_noise * ex * speed;
        self.pos[1] += action[1] + self.cfg.transition_noise * ey * speed;
        self.state()
    }

    /// Distance from the agent to landmark `landmark`.
    pub fn distance_to(&self, landmark: usize) -> f64 {
        let l = self.landmarks[landmark.min(LANDMARKS - 1)];
        norm([l[0] - self.pos[0], l[1] - self.pos[1]])
    }

    /// Applies `action`. Once the episode is over, nothing moves and nothing is drawn.
    pub fn step(&mut self, action: [f64; ACTION_DIM]) -> StepResult {
        if self.status != Status::Running {
            return StepResult {
                state: self.state(),
                reached: false,
                status: self.status,
            };
        }
        self.move_agent(action);
        self.steps_in_subtask += 1;
        let l = self.landmarks[self.sketch[self.current]];
        let reached = norm([l[0] - self.pos[0], l[1] - self.pos[1]]) <= self.cfg.reach_radius;
        if reached {
            self.current += 1;
            self.steps_in_subtask = 0;
            if self.current == self.sketch.len() {
                self.status = Status::Succeeded;
            }
        } else if self.steps_in_subtask >= self.cfg.max_steps_per_subtask {
            self.status = Status::Failed;
        }
        StepResult {
            state: self.state(),
            reached,
            status: self.status,
        }
    }
}

/// One step of a demonstration: where the agent was, what it saw and did, and which sub-task
/// it was doing (its position in the sketch: the ground-truth segmentation).
#[derive(Debug, Clone, PartialEq)]
pub struct DemoStep {
    pub position: [f64; 2],
    pub state: [f64; STATE_DIM],
    pub action: [f64; ACTION_DIM],
    pub subtask: usize,
}

/// An expert demonstration.
#[derive(Debug, Clone, PartialEq)]
pub struct Demo {
    pub sketch: Vec<usize>,
    pub landmarks: [[f64; 2]; LANDMARKS],
    pub steps: Vec<DemoStep>,
    /// Every sub-task was done within its step cap.
    pub success: bool,
}

/// The expert rolled out on `sketch` from the stream `rng`.
pub fn expert_demo(cfg: Config, sketch: &[usize], rng: ChaCha8Rng) -> Result<Demo> {
    let mut world = NavWorld::reset(cfg, sketch, rng)?;
    let landmarks = world.landmarks();
    let mut steps = Vec::new();
    while world.status() == Status::Running {
        let (position, state, subtask) = (world.position(), world.state(), world.subtask());
        let action = world.expert_action();
        world.step(action);
        steps.push(DemoStep {
            position,
            state,
            action,
            subtask,
        });
    }
    Ok(Demo {
        sketch: sketch.to_vec(),
        landmarks,
        steps,
        success: world.status() == Status::Succeeded,
    })
}

/// Episode `episode` of the collection set seeded with `seed`: the expert on
/// [`training_sketch`]`(episode)` under [`Config::COLLECTION`].
pub fn collection_demo(seed: u64, episode: u64) -> Demo {
    let sketch = training_sketch(episode);
    // The training sketches name only landmarks 0..4 and are never empty.
    expert_demo(Config::COLLECTION, &sketch, super::episode_rng(seed, episode))
        .unwrap_or_else(|e| unreachable!("the training sketches are valid: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::episode_rng;

    fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
        norm([a[0] - b[0], a[1] - b[1]])
    }

    #[test]
    fn the_expert_reaches_every_landmark_of_every_training_sketch() {
        for k in 0..48 {
            let demo = collection_demo(11, k);
            assert!(demo.success, "episode {k} failed");
            assert_eq!(demo.sketch, training_sketch(k));
            // Far fewer steps than the cap: about 1.3 / 0.1 per sub-task at worst.
            assert!(demo.steps.len() < 3 * 40, "episode {k}: {} steps", demo.steps.len());
        }
    }

    #[test]
    fn a_noise_free_transition_adds_the_action_exactly() {
        let cfg = Config {
            transition_noise: 0.0,
            ..Config::COLLECTION
        };
        let mut w = NavWorld::reset(cfg, &[0, 1], episode_rng(3, 0)).unwrap();
        let p = w.position();
        let a = [0.03125, -0.0625];
        w.step(a);
        assert_eq!(w.position(), [p[0] + a[0], p[1] + a[1]]);
        // The state is the position minus each landmark, exactly.
        let s = w.state();
        let l = w.landmarks();
        for i in 0..LANDMARKS {
            assert_eq!(
                [s[2 * i], s[2 * i + 1]],
                [w.position()[0] - l[i][0], w.position()[1] - l[i][1]]
            );
        }
    }

    #[test]
    fn the_expert_moves_at_its_speed_until_the_last_stretch() {
        let w = NavWorld::reset(Config::COLLECTION, &[0], episode_rng(5, 2)).unwrap();
        let a = w.expert_action();
        let d = dist(w.position(), w.landmarks()[0]);
        if d > EXPERT_SPEED {
            assert!((norm(a) - EXPERT_SPEED).abs() < 1e-12);
        } else {
            assert!((norm(a) - d).abs() < 1e-12);
        }
    }

    #[test]
    fn episodes_are_deterministic_and_independent_of_how_many_are_made() {
        assert_eq!(collection_demo(7, 5), collection_demo(7, 5));
        assert_ne!(collection_demo(7, 5), collection_demo(8, 5));
        assert_ne!(collection_demo(7, 5).landmarks, collection_demo(7, 6).landmarks);
        // Episode 2 made after 0 and 1, or alone, is the same.
        let in_order: Vec<Demo> = (0..3).map(|k| collection_demo(7, k)).collect();
        assert_eq!(in_order[2], collection_demo(7, 2));
    }

    #[test]
    fn sub_task_labels_change_exactly_when_a_landmark_is_reached() {
        let cfg = Config::COLLECTION;
        for k in 0..12 {
            let demo = collection_demo(21, k);
            let mut labels = Vec::new();
            for (j, s) in demo.steps.iter().enumerate() {
                labels.push(s.subtask);
                // Where the agent ends up after step j: the next step's position, or (last
                // step) the position the action led to, which we recompute from the state.
                let next = demo.steps.get(j + 1).map(|n| n.position);
                let target = demo.landmarks[demo.sketch[s.subtask]];
                if let Some(next) = next {
                    let reached = dist(next, target) <= cfg.reach_radius;
                    let advanced = demo.steps[j + 1].subtask == s.subtask + 1;
                    assert_eq!(reached, advanced, "episode {k} step {j}");
                    if !advanced {
                        assert_eq!(demo.steps[j + 1].subtask, s.subtask);
                    }
                }
            }
            assert_eq!(labels.first(), Some(&0));
            assert_eq!(labels.last(), Some(&(demo.sketch.len() - 1)));
        }
    }

    #[test]
    fn a_subtask_that_runs_out_of_steps_fails_the_episode() {
        let cfg = Config {
            max_steps_per_subtask: 3,
            ..Config::COLLECTION
        };
        let mut w = NavWorld::reset(cfg, &[0, 1], episode_rng(1, 1)).unwrap();
        let mut last = w.step([0.0, 0.0]);
        for _ in 0..5 {
            last = w.step([0.0, 0.0]);
        }
        assert_eq!(last.status, Status::Failed);
        assert_eq!(w.expert_action(), [0.0, 0.0]);
    }

    #[test]
    fn the_expert_succeeds_under_the_evaluation_settings_on_longer_sketches() {
        // A policy rollout the way TACO's evaluation will do it: reset, then step with actions.
        for k in 0..20 {
            let sketch = [
                k as usize % 4,
                (k as usize + 1) % 4,
                (k as usize + 3) % 4,
                k as usize % 4,
            ];
            let mut w = NavWorld::reset(Config::EVALUATION, &sketch, episode_rng(99, k)).unwrap();
            let mut steps = 0;
            while w.status() == Status::Running {
                w.step(w.expert_action());
                steps += 1;
            }
            assert_eq!(w.status(), Status::Succeeded, "sketch {sketch:?}");
            assert_eq!(w.subtask(), sketch.len());
            assert!(steps <= 4 * Config::EVALUATION.max_steps_per_subtask);
        }
    }

    #[test]
    fn bad_sketches_are_refused() {
        assert!(NavWorld::reset(Config::EVALUATION, &[], episode_rng(0, 0)).is_err());
        let e = NavWorld::reset(Config::EVALUATION, &[0, 4], episode_rng(0, 0)).unwrap_err();
        assert!(e.to_string().contains("landmark 4"), "{e}");
        assert!(matches!(e, crate::SimError::World(_)), "{e:?}");
    }
}
