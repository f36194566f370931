//! The thesis' RLT* experiments (§4.5.1: Fig 4.2, Fig 4.3, Table 4.1) as a protocol over the
//! social-navigation world: 20 ground-truth demonstrations, random 10/10 train/test splits;
//! each method learns at each planning budget (RRT* vertices, or A*'s grid resolution) from
//! the shortest-path cost, and is scored on the test split by the cost difference of eq 4.15
//! between the paths it plans there and the demonstrations, under the ground truth; the
//! initial cost's cost difference and the learning time come with it.
//!
//! Recorded demonstrations have no ground truth (`scenario` None): there the scores are how
//! close the planned paths come to the demonstrated ones (mean closest-point and final-point
//! distances) and how much more the demonstration costs than the planned path under the learned
//! cost; these are computed for simulated data too.

use super::error::{ExperimentError, Result};
use lfdpipe_algo::plan::{Pose, Robot};
use lfdpipe_algo::rlt::compare::{final_point_distance, mean_closest_point_distance};
use lfdpipe_algo::rlt::dot;
use lfdpipe_algo::rlt::{cost_difference, learn, Config, Demo, Method, PlannerConfig, Social, K};
use lfdpipe_algo::rlt::{path_features, tree_seed, Prepared};
use lfdpipe_sim::socialnav::{w_gt, Scenario};
use rand::seq::SliceRandom;
use rayon::prelude::*;

/// One method at one planning budget.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setting {
    pub method: Method,
    /// RRT* vertices (RLT*, RLT*-NC) or the grid resolution in metres (MMP).
    pub budget: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Protocol {
    pub robot: Robot,
    /// The ground truth the demonstrations were made under; None for recorded data.
    pub scenario: Option<Scenario>,
    pub train: usize,
    pub splits: usize,
    pub settings: Vec<Setting>,
    pub iterations: usize,
    pub lambda: f64,
    pub delta: f64,
    pub margin_scale: f64,
    pub margin_radius: f64,
    pub seed: u64,
}

impl Protocol {
    /// The thesis' holonomic protocol (Fig 4.2) for a scenario, at the given settings.
    pub fn holonomic(scenario: Scenario, settings: Vec<Setting>) -> Protocol {
        Protocol {
            robot: Robot::Holonomic,
            scenario: Some(scenario),
            train: 10,
            splits: 7,
            settings,
            iterations: 30,
            lambda: 10.0,
            delta: 0.01,
            margin_scale: 0.5,
            margin_radius: 0.5,
            seed: 0,
        }
    }

    /// Table 4.1: the unicycle with POSQ, RLT* (cache of `vertices`) against RLT*-NC (the same
    /// budget every iteration).
    pub fn unicycle(vertices: usize) -> Protocol {
        let settings = [Method::Rlt, Method::RltNc]
            .map(|method| Setting {
                method,
                budget: vertices as f64,
            })
            .to_vec();
        Protocol {
            robot: Robot::Unicycle { heading_scale: 0.5 },
            ..Protocol::holonomic(Scenario::UnknownWeights, settings)
        }
    }

    /// The planner a setting plans with.
    pub fn planner(&self, s: &Setting) -> Result<PlannerConfig> {
        let mut p = PlannerConfig::new(self.robot);
        match s.method {
            Method::Mmp => p.grid_resolution = s.budget,
            Method::Rlt | Method::RltNc => {
                if !(s.budget >= 1.0 && s.budget.fract() == 0.0) {
                    return Err(ExperimentError::config(format!(
                        "{}: the budget is a vertex count (got {})",
                        s.method.name(),
                        s.budget
                    )));
                }
                p.vertices = s.budget as usize;
            }
        }
        Ok(p)
    }
}

/// One (setting, split): mean cost differences over the test split.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub method: String,
    pub robot: String,
    pub scenario: String,
    pub split: usize,
    pub budget: f64,
    /// Mean over the test demonstrations of Q(ρ, ρ_i, w_gt) (eq 4.15) under the learned w
    /// (None without a ground truth).
    pub cost_diff: Option<f64>,
    /// The same under the initial (shortest-path) w.
    pub initial_cost_diff: Option<f64>,
    /// Means over the test demonstrations of the paths planned under the learned w.
    pub learned: PathScores,
    /// The same under the initial w.
    pub initial: PathScores,
    /// Wall time of learning (caching included), seconds.
    pub learn_seconds: f64,
    pub weights: [f64; K],
}

/// How a planned path compares with its demonstration (means over a split, in a [`Row`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PathScores {
    /// Mean over the demonstration's points of the distance to the planned path (m).
    pub closest_point_distance: f64,
    /// Distance between the two paths' last points (m).
    pub final_point_distance: f64,
    /// wᵀF(demonstration) − wᵀF(planned) under the learned w (S1 features): ≤ 0 when the
    /// learned cost prefers the demonstration to the path.
    pub cost_gap: f64,
}

impl PathScores {
    fn of(demo: &Demo, planned: &[Pose], learned: &[f64; K]) -> PathScores {
        let cost = |path: &[Pose]| dot(learned, &path_features(&demo.scene, Social::S1, path));
        PathScores {
            closest_point_distance: mean_closest_point_distance(&demo.path, planned),
            final_point_distance: final_point_distance(&demo.path, planned),
            cost_gap: cost(&demo.path) - cost(planned),
        }
    }

    fn mean(all: &[PathScores]) -> PathScores {
        PathScores {
            closest_point_distance: mean(all.iter().map(|s| s.closest_point_distance)),
            final_point_distance: mean(all.iter().map(|s| s.final_point_distance)),
            cost_gap: mean(all.iter().map(|s| s.cost_gap)),
        }
    }
}

/// The name of a protocol's ground truth in tables: its scenario, or `recorded` (none).
pub fn scenario_name(s: Option<Scenario>) -> &'static str {
    s.map_or("recorded", |s| s.name())
}

/// The inner product of successive subgradients (thesis Fig 4.3).
#[derive(Debug, Clone, PartialEq)]
pub struct GradientRow {
    pub method: String,
    pub scenario: String,
    pub split: usize,
    pub budget: f64,
    pub iteration: usize,
    pub inner_product: f64,
}

#[derive(Debug, Clone, PartialEq, Default)]
pub struct Results {
    pub rows: Vec<Row>,
    pub gradients: Vec<GradientRow>,
}

pub fn robot_name(r: Robot) -> &'static str {
    match r {
        Robot::Holonomic => "holonomic",
        Robot::Unicycle { .. } => "unicycle",
    }
}

/// The train/test split `split`: a seeded permutation of the demonstrations.
pub fn split_indices(n: usize, train: usize, seed: u64, split: usize) -> (Vec<usize>, Vec<usize>) {
    let mut idx: Vec<usize> = (0..n).collect();
    idx.shuffle(&mut lfdpipe_sim::episode_rng(seed ^ 0x5eed_5911_u64, split as u64));
    let test = idx.split_off(train.min(n));
    (idx, test)
}

/// One test demonstration planned under the learned and the initial weights.
#[derive(Debug, Clone, PartialEq)]
pub struct TestPath {
    /// Index into the demonstrations.
    pub demo: usize,
    pub learned: Vec<Pose>,
    pub initial: Vec<Pose>,
    /// Q(ρ, ρ_i, w_gt) of eq 4.15 for each (None without a ground truth).
    pub cost_diff: Option<f64>,
    pub initial_cost_diff: Option<f64>,
}

/// What one (setting, split) gives: its row, its gradient inner products, its test paths.
#[derive(Debug, Clone, PartialEq)]
pub struct SplitOutcome {
    pub row: Row,
    pub gradients: Vec<GradientRow>,
    pub paths: Vec<TestPath>,
}

/// The seed of the test-time planners.
fn eval_seed(p: &Protocol) -> u64 {
    p.seed ^ 0xe7a1
}

/// Test-time planners for the demonstrations in `which` (None elsewhere), prepared once per
/// demonstration without a margin, so that splits can share them.
pub fn test_planners(demos: &[Demo], p: &Protocol, s: &Setting, which: &[usize]) -> Result<Vec<Option<Prepared>>> {
    let planner = p.planner(s)?;
    let seed = eval_seed(p);
    demos
        .par_iter()
        .enumerate()
        .map(|(i, d)| {
            if !which.contains(&i) {
                return Ok(None);
            }
            Prepared::new(s.method, &planner, &d.scene, Social::S1, None, tree_seed(seed, i, 0))
                .map(Some)
                .map_err(ExperimentError::from)
        })
        .collect()
}

/// Each test demonstration planned under w, with its cost difference under the ground truth
/// (features `gt`), when there is one.
fn plan_tests(
    demos: &[Demo],
    test: &[usize],
    planners: &[Option<Prepared>],
    cfg: &PlannerConfig,
    w: &[f64; K],
    gt: Option<Social>,
    seed: u64,
) -> Result<Vec<(Vec<Pose>, Option<f64>)>> {
    test.par_iter()
        .map(|&i| {
            let d = &demos[i];
            let planner = planners
                .get(i)
                .and_then(Option::as_ref)
                .ok_or_else(|| ExperimentError::input(format!("no test planner for demonstration {i}")))?;
            let planned = planner.plan(cfg, &d.scene, Social::S1, None, tree_seed(seed, i, 0), w, 0.0)?;
            let q = gt.map(|gt| cost_difference(&w_gt(gt), gt, &d.scene, &planned.path, &d.path));
            Ok((planned.path, q))
        })
        .collect()
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    sum / n.max(1) as f64
}

/// Seconds on a clock of the caller's (from any origin). The protocol reads no clock itself:
/// a stage passes the wall clock, for `learn_seconds`, and a test can pass a fixed one.
pub type Clock<'a> = &'a (dyn Fn() -> f64 + Sync);

/// Learns on split `split`'s training demonstrations with setting `s` and scores the test
/// ones; `planners` from [`test_planners`] (at least for the test split). `clock` times the
/// learning.
pub fn run_split(
    demos: &[Demo],
    p: &Protocol,
    s: &Setting,
    split: usize,
    planners: &[Option<Prepared>],
    clock: Clock<'_>,
) -> Result<SplitOutcome> {
    if p.train == 0 || p.train >= demos.len() {
        return Err(ExperimentError::config(format!(
            "RLT protocol: needs 1 ≤ train < {} demonstrations (got train {})",
            demos.len(),
            p.train
        )));
    }
    let gt = p.scenario.map(|s| s.ground_truth_social());
    let planner = p.planner(s)?;
    let mut cfg = Config::new(s.method, planner);
    cfg.iterations = p.iterations;
    cfg.lambda = p.lambda;
    cfg.delta = p.delta;
    cfg.margin_scale = p.margin_scale;
    cfg.margin_radius = p.margin_radius;
    let (train, test) = split_indices(demos.len(), p.train, p.seed, split);
    let train_demos: Vec<Demo> = train.iter().map(|&i| demos[i].clone()).collect();
    cfg.seed = tree_seed(p.seed, split, 1);
    let started = clock();
    let mut previous: Option<[f64; K]> = None;
    let mut inner = Vec::new();
    let learned = learn(&train_demos, Social::S1, &cfg, |it| {
        if let Some(g) = previous {
            inner.push(dot(&g, &it.gradient));
        }
        previous = Some(it.gradient);
    })?;
    let learn_seconds = clock() - started;
    let seed = eval_seed(p);
    let after = plan_tests(demos, &test, planners, &planner, &learned.weights, gt, seed)?;
    let before = plan_tests(demos, &test, planners, &planner, &cfg.initial, gt, seed)?;
    let scores = |planned: &[(Vec<Pose>, Option<f64>)]| {
        let each: Vec<PathScores> = test
            .iter()
            .zip(planned)
            .map(|(&i, (path, _))| PathScores::of(&demos[i], path, &learned.weights))
            .collect();
        PathScores::mean(&each)
    };
    let cost_diff = |planned: &[(Vec<Pose>, Option<f64>)]| -> Option<f64> {
        let qs: Option<Vec<f64>> = planned.iter().map(|(_, q)| *q).collect();
        qs.map(|qs| mean(qs.into_iter()))
    };
    let row = Row {
        method: s.method.name().to_string(),
        robot: robot_name(p.robot).to_string(),
        scenario: scenario_name(p.scenario).to_string(),
        split,
        budget: s.budget,
        cost_diff: cost_diff(&after),
        initial_cost_diff: cost_diff(&before),
        learned: scores(&after),
        initial: scores(&before),
        learn_seconds,
        weights: learned.weights,
    };
    let gradients = inner
        .into_iter()
        .enumerate()
        .map(|(k, g)| GradientRow {
            method: s.method.name().to_string(),
            scenario: scenario_name(p.scenario).to_string(),
            split,
            budget: s.budget,
            iteration: k + 1,
            inner_product: g,
        })
        .collect();
    let paths = test
        .iter()
        .zip(after)
        .zip(before)
        .map(
            |((&demo, (learned, cost_diff)), (initial, initial_cost_diff))| TestPath {
                demo,
                learned,
                initial,
                cost_diff,
                initial_cost_diff,
            },
        )
        .collect();
    Ok(SplitOutcome { row, gradients, paths })
}

/// Runs the protocol on ground-truth demonstrations (from `World::demonstrations` with the
/// protocol's robot and scenario). `progress` is told each finished (setting, split); `clock`
/// times the learning ([`run_split`]).
pub fn run(demos: &[Demo], p: &Protocol, progress: &(dyn Fn(&Row) + Sync), clock: Clock<'_>) -> Result<Results> {
    if p.train == 0 || p.train >= demos.len() || p.splits == 0 {
        return Err(ExperimentError::config(format!(
            "RLT protocol: needs 1 ≤ train < {} demonstrations and splits ≥ 1 (got train {}, splits {})",
            demos.len(),
            p.train,
            p.splits
        )));
    }
    let mut out = Results::default();
    let all: Vec<usize> = (0..demos.len()).collect();
    for s in &p.settings {
        // Test-time planners, one per demonstration, shared by the splits.
        let planners = test_planners(demos, p, s, &all)?;
        for split in 0..p.splits {
            let o = run_split(demos, p, s, split, &planners, clock)?;
            progress(&o.row);
            out.rows.push(o.row);
            out.gradients.extend(o.gradients);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use lfdpipe_sim::socialnav::World;

    /// Spearman's rank correlation (ties get their mean rank).
    fn spearman(a: &[f64], b: &[f64]) -> f64 {
        let ranks = |v: &[f64]| -> Vec<f64> {
            (0..v.len())
                .map(|i| {
                    let less = v.iter().filter(|&&x| x < v[i]).count() as f64;
                    let equal = v.iter().filter(|&&x| x == v[i]).count() as f64;
                    less + (equal - 1.0) / 2.0
                })
                .collect()
        };
        let (ra, rb) = (ranks(a), ranks(b));
        let m = (a.len() as f64 - 1.0) / 2.0;
        let cov: f64 = ra.iter().zip(&rb).map(|(x, y)| (x - m) * (y - m)).sum();
        let var = |r: &[f64]| r.iter().map(|x| (x - m) * (x - m)).sum::<f64>();
        cov / (var(&ra) * var(&rb)).sqrt()
    }

    #[test]
    fn spearman_of_known_orders() {
        assert!((spearman(&[1.0, 2.0, 3.0], &[10.0, 20.0, 30.0]) - 1.0).abs() < 1e-12);
        assert!((spearman(&[1.0, 2.0, 3.0], &[3.0, 2.0, 1.0]) + 1.0).abs() < 1e-12);
    }

    /// A small instance: 6 demonstrations, 4 to learn from; RLT* (600-vertex caches) learns
    /// weights ranked like w_gt, and plans the 2 held-out scenes far closer to the
    /// demonstrations than the shortest-path cost does.
    #[test]
    fn rlt_recovers_the_ground_truth_ranking_on_a_small_instance() {
        let demos = World::default()
            .demonstrations(Robot::Holonomic, Scenario::UnknownWeights, 6, 2000, 3)
            .unwrap();
        let mut p = Protocol::holonomic(
            Scenario::UnknownWeights,
            vec![Setting {
                method: Method::Rlt,
                budget: 600.0,
            }],
        );
        p.train = 4;
        p.splits = 1;
        let r = run(&demos, &p, &|_| {}, &|| 0.0).unwrap();
        let row = &r.rows[0];
        let truth = w_gt(Social::S1);
        let rho = spearman(&row.weights, &truth);
        assert_eq!(r.gradients.len(), p.iterations - 1);
        assert!(rho > 0.5, "Spearman {rho}");
        assert!(row.cost_diff.unwrap() < row.initial_cost_diff.unwrap());
        // It plans closer to the demonstrations, too.
        assert!(row.learned.closest_point_distance < row.initial.closest_point_distance);
    }
}
