//! `kind = "rlt"`: learns a planner's cost function from an ingested social-navigation
//! dataset (the dep: frames.parquet + episodes.parquet, of `lfdpipe synth socialnav-*`
//! recordings or of a robot's own) with one method at one planning budget, over `splits`
//! random train/test partitions (`experiments::rlt::run_split`). Outs, in order:
//! 1. weights: method, run, feature, weight (the learned w over the learner's features S1);
//! 2. paths: the test split's demonstrated, learned and initial (shortest-path) paths —
//!    method, run, episode_index, path, step, x, y, theta;
//! 3. metrics: method, robot, task, scenario, split = "test", run, budget, cost_diff,
//!    initial_cost_diff (cost differences of eq 4.15; null without a scenario),
//!    closest_point_distance, final_point_distance, cost_gap and their initial_* twins (the
//!    paths planned under the learned and the initial weights against the demonstrations),
//!    learn_seconds; means over the test split.
//!
//! `scenario` says which ground truth scores the paths (w_gt and the features the
//! demonstrator used); it must be the one the recordings were made under. Recorded data has
//! none: leave it out, and the path distances are the scores. The scene's columns are params
//! (`data::rlt::SceneColumns`); their defaults are the synth recordings'.

use super::params::Params;
use super::rlt_experiment::{DELTA, ITERATIONS, LAMBDA, MARGIN_RADIUS, MARGIN_SCALE};
use crate::data::rlt::{self as rlt_data, ObstacleColumns, SceneColumns};
use crate::experiments::rlt::{robot_name, run_split, scenario_name, split_indices, test_planners};
use crate::experiments::rlt::{Protocol, Setting, SplitOutcome};
use lfdpipe_algo::plan::{Pose, Unknown};
use lfdpipe_algo::rlt::{feature_names, Method, Social};
use lfdpipe_pipeline::{KindDoc, ParamDecl, ParamDefault as D, ParamType as T, StageResultExt};
use lfdpipe_pipeline::{Stage, StageContext, StageError, StageSpec};
use lfdpipe_sim::socialnav::Scenario;
use lfdpipe_sim::synth::socialnav::UNICYCLE;
use lfdpipe_table::Metrics;

pub struct Rlt;

#[rustfmt::skip]
const PARAMS: &[ParamDecl] = &[
    ParamDecl::new("method", T::Text, D::Required, "rlt (RLT*), rlt-nc (RLT*-NC) or mmp"),
    ParamDecl::new("robot", T::Text, D::Value("\"holonomic\""), "holonomic or unicycle (mmp needs holonomic)"),
    ParamDecl::new("scenario", T::Text, D::Unset, "the ground truth that scores the paths (cost_diff), the synth recordings': unknown-weights or unknown-weights-and-features; unset for recorded data (scored by path distances only)"),
    ParamDecl::new("budget", T::Number, D::Described("1000; mmp: 0.2"), "RRT* vertices (a whole number ≥ 1) for rlt and rlt-nc; the grid resolution in m (> 0) for mmp"),
    ParamDecl::new("train", T::Int, D::Value("10"), "demonstrations learnt from per split; the rest are tested on"),
    ParamDecl::new("splits", T::Int, D::Value("1"), "random train/test partitions, at least 1"),
    ITERATIONS,
    LAMBDA,
    DELTA,
    MARGIN_SCALE,
    MARGIN_RADIUS,
    ParamDecl::new("seed", T::Int, D::Value("0"), "seeds the splits and the planners' trees"),
    ParamDecl::new("people_column", T::Text, D::Value("\"observation.people_poses\""), "frame column of the people: a list of poses (a PoseArray's `poses`) or of tracked people (elements with a `pose`, or a `position` and a `velocity`)"),
    ParamDecl::new("goal_column", T::Text, D::Value("\"observation.goal\""), "frame column of the goal: a pose, or a message with one (a PoseStamped)"),
    ParamDecl::new("grid_column", T::Text, D::Unset, "frame column of a nav_msgs/OccupancyGrid's `data` (ingest it with once = true): the obstacles are its occupied cells (≥ 50), the room its extent; unset: the synth recordings' room and discs"),
    ParamDecl::new("grid_info_column", T::Text, D::Unset, "frame column of the same grid's `info` (resolution, width, height, origin); needed with grid_column"),
    ParamDecl::new("grid_unknown", T::Text, D::Value("\"occupied\""), "how the grid's unknown cells (−1) count: occupied or free"),
    ParamDecl::new("clearance", T::Number, D::Described("the observation.clearance column"), "the robot's radius (m, ≥ 0): a pose collides when it is closer than this to an obstacle or the room's edge"),
];

#[derive(Debug)]
pub(super) struct RltConfig {
    protocol: Protocol,
    setting: Setting,
    scene: SceneColumns,
}

/// The scene columns the params name.
fn scene_columns(p: &Params) -> Result<SceneColumns, StageError> {
    let d = SceneColumns::default();
    let grid = p
        .has("grid_column")
        .then(|| p.string("grid_column", None))
        .transpose()?;
    let info = p
        .has("grid_info_column")
        .then(|| p.string("grid_info_column", None))
        .transpose()?;
    let unknown = match p.string("grid_unknown", Some("occupied"))?.as_str() {
        "occupied" => Unknown::Occupied,
        "free" => Unknown::Free,
        other => {
            return Err(format!("param `grid_unknown` = \"{other}\": unknown cells count as occupied or free").into())
        }
    };
    let obstacles = match (grid, info) {
        (None, None) => ObstacleColumns::Discs,
        (Some(data), Some(info)) => ObstacleColumns::Grid { info, data, unknown },
        (Some(_), None) => return Err(
            "param `grid_column` needs `grid_info_column` too: the column of the same OccupancyGrid's `info` (its resolution, size and origin)".into(),
        ),
        (None, Some(_)) => return Err("param `grid_info_column` needs `grid_column` too: the column of the OccupancyGrid's `data`".into()),
    };
    let clearance = p.has("clearance").then(|| p.f64("clearance", 0.0)).transpose()?;
    if clearance.is_some_and(|c| !(c >= 0.0 && c.is_finite())) {
        return Err(format!(
            "param `clearance` = {}: the robot's radius in metres, ≥ 0",
            clearance.unwrap_or_default()
        )
        .into());
    }
    Ok(SceneColumns {
        people: p.string("people_column", Some(&d.people))?,
        goal: p.string("goal_column", Some(&d.goal))?,
        obstacles,
        clearance,
    })
}

impl RltConfig {
    pub(super) fn from_params(params: &toml::Table) -> Result<Self, StageError> {
        let p = Params::new(params, "rlt", PARAMS)?;
        let method = Method::parse(&p.string("method", None)?).map_err(|e| format!("param `method`: {e}"))?;
        let robot = match p.string("robot", Some("holonomic"))?.as_str() {
            "holonomic" => lfdpipe_algo::plan::Robot::Holonomic,
            "unicycle" => UNICYCLE,
            other => return Err(format!("param `robot` = \"{other}\": the robots are holonomic and unicycle").into()),
        };
        if method == Method::Mmp && robot != lfdpipe_algo::plan::Robot::Holonomic {
            return Err(
                "method `mmp` plans on a grid without motion constraints: it needs robot = \"holonomic\"".into(),
            );
        }
        let scenario = if p.has("scenario") {
            Some(Scenario::parse(&p.string("scenario", None)?).map_err(|e| format!("param `scenario`: {e}"))?)
        } else {
            None
        };
        let default_budget = if method == Method::Mmp { 0.2 } else { 1000.0 };
        let budget = p.f64("budget", default_budget)?;
        let budget_ok = match method {
            Method::Mmp => budget > 0.0 && budget.is_finite(),
            _ => budget >= 1.0 && budget.fract() == 0.0 && budget <= 1e7,
        };
        if !budget_ok {
            return Err(format!(
            "param `budget` = {budget}: RRT* vertices (a whole number ≥ 1) for rlt and rlt-nc, the grid resolution in metres (> 0) for mmp"
        )
        .into());
        }
        let d = Protocol::holonomic(Scenario::UnknownWeights, Vec::new());
        let protocol = Protocol {
            robot,
            scenario,
            train: p.usize("train", d.train)?,
            splits: p.usize("splits", 1)?,
            settings: vec![Setting { method, budget }],
            ..super::rlt_experiment::learner_params(&p, d)?
        };
        let q = &protocol;
        if q.train == 0 || q.splits == 0 || q.iterations == 0 || !(q.lambda > 0.0 && q.delta > 0.0) {
            return Err(format!(
            "params: needs train ≥ 1, splits ≥ 1, iterations ≥ 1, lambda > 0 and delta > 0 (got {}, {}, {}, {}, {})",
            q.train, q.splits, q.iterations, q.lambda, q.delta
        )
            .into());
        }
        Ok(RltConfig {
            setting: Setting { method, budget },
            protocol,
            scene: scene_columns(&p)?,
        })
    }
}

fn weights_table(outcomes: &[SplitOutcome]) -> Metrics {
    let names = feature_names(Social::S1);
    let rows: Vec<(&SplitOutcome, usize)> = outcomes
        .iter()
        .flat_map(|o| (0..names.len()).map(move |k| (o, k)))
        .collect();
    Metrics::new()
        .text("method", rows.iter().map(|(o, _)| o.row.method.clone()).collect())
        .int("run", rows.iter().map(|(o, _)| o.row.split as i64).collect())
        .text("feature", rows.iter().map(|(_, k)| names[*k].to_string()).collect())
        .float("weight", rows.iter().map(|(o, k)| Some(o.row.weights[*k])).collect())
}

fn paths_table(outcomes: &[SplitOutcome], data: &rlt_data::Dataset) -> Metrics {
    // (method, run, episode, which path, step, pose)
    let mut rows: Vec<(&str, i64, i64, &str, i64, Pose)> = Vec::new();
    for o in outcomes {
        for t in &o.paths {
            let episode = data.episode_index[t.demo];
            let kinds: [(&str, &[Pose]); 3] = [
                ("demonstrated", &data.demos[t.demo].path),
                ("learned", &t.learned),
                ("initial", &t.initial),
            ];
            for (kind, path) in kinds {
                for (j, pose) in path.iter().enumerate() {
                    rows.push((&o.row.method, o.row.split as i64, episode, kind, j as i64, *pose));
                }
            }
        }
    }
    Metrics::new()
        .text("method", rows.iter().map(|r| r.0.to_string()).collect())
        .int("run", rows.iter().map(|r| r.1).collect())
        .int("episode_index", rows.iter().map(|r| r.2).collect())
        .text("path", rows.iter().map(|r| r.3.to_string()).collect())
        .int("step", rows.iter().map(|r| r.4).collect())
        .float("x", rows.iter().map(|r| Some(r.5.x)).collect())
        .float("y", rows.iter().map(|r| Some(r.5.y)).collect())
        .float("theta", rows.iter().map(|r| Some(r.5.theta)).collect())
}

fn metrics_table(outcomes: &[SplitOutcome], p: &Protocol, skipped: usize) -> Metrics {
    let rows: Vec<_> = outcomes.iter().map(|o| &o.row).collect();
    let meta = serde_json::json!({
        "train": p.train, "iterations": p.iterations, "lambda": p.lambda, "delta": p.delta,
        "margin_scale": p.margin_scale, "margin_radius": p.margin_radius, "seed": p.seed,
        "skipped_episodes": skipped,
        "budget": "RRT* vertices (rlt, rlt-nc) or grid resolution in metres (mmp)",
        "cost_diff": "mean over the test split of w_gtᵀ(F_gt(planned) − F_gt(demonstrated)), thesis eq 4.15 (null without a scenario)",
        "closest_point_distance": "mean over the test split of the mean distance (m) from the demonstration's points to the planned path",
        "final_point_distance": "mean over the test split of the distance (m) between the demonstration's and the planned path's last points",
        "cost_gap": "mean over the test split of w_learnedᵀ(F(demonstrated) − F(planned))",
        "initial_": "the same for the path planned under the initial (shortest-path) weights",
    })
    .to_string();
    let scores = |name: &str, f: fn(&crate::experiments::rlt::PathScores) -> f64, initial: bool| {
        let v = rows
            .iter()
            .map(|r| Some(f(if initial { &r.initial } else { &r.learned })))
            .collect();
        (name.to_string(), v)
    };
    let path_columns = [
        scores("closest_point_distance", |s| s.closest_point_distance, false),
        scores("initial_closest_point_distance", |s| s.closest_point_distance, true),
        scores("final_point_distance", |s| s.final_point_distance, false),
        scores("initial_final_point_distance", |s| s.final_point_distance, true),
        scores("cost_gap", |s| s.cost_gap, false),
        scores("initial_cost_gap", |s| s.cost_gap, true),
    ];
    let table = Metrics::new()
        .text("method", rows.iter().map(|r| r.method.clone()).collect())
        .text("robot", rows.iter().map(|r| r.robot.clone()).collect())
        .text("task", rows.iter().map(|_| "socialnav".to_string()).collect())
        .text("scenario", rows.iter().map(|r| r.scenario.clone()).collect())
        .text("split", rows.iter().map(|_| "test".to_string()).collect())
        .int("run", rows.iter().map(|r| r.split as i64).collect())
        .float("budget", rows.iter().map(|r| Some(r.budget)).collect())
        .float("cost_diff", rows.iter().map(|r| r.cost_diff).collect())
        .float("initial_cost_diff", rows.iter().map(|r| r.initial_cost_diff).collect());
    let table = path_columns
        .into_iter()
        .fold(table, |t, (name, values)| t.float(&name, values));
    table
        .float("learn_seconds", rows.iter().map(|r| Some(r.learn_seconds)).collect())
        .meta("protocol", meta)
}

impl Stage for Rlt {
    fn kind(&self) -> &'static str {
        "rlt"
    }
    fn version(&self) -> u32 {
        // 2: the path distance and cost gap columns; the scene's columns as params.
        2
    }
    fn summary(&self) -> &'static str {
        "RLT* / RLT*-NC / MMP on an ingested social-navigation dataset (params method, robot, scenario, budget, train, splits, …) → weights, test paths and metrics (.parquet)"
    }

    fn params(&self) -> &'static [ParamDecl] {
        PARAMS
    }
    fn doc(&self) -> KindDoc {
        KindDoc {
            deps: "one ingested social-navigation dataset directory (frames.parquet + episodes.parquet: `lfdpipe synth socialnav-*` recordings, or recorded ones with the scene in the columns the params name)",
            outs: "three .parquet, in order: the learned weights, the test paths (demonstrated, learned, initial) and the metrics",
            other_params: None,
        }
    }

    fn check(&self, spec: &StageSpec) -> Result<(), StageError> {
        RltConfig::from_params(&spec.params)?;
        if spec.deps.len() != 1 {
            return Err("needs one dep: the ingested dataset directory (frames.parquet, episodes.parquet)".into());
        }
        let outs: Vec<&str> = spec.outs.iter().map(|o| o.value.as_str()).collect();
        if outs.len() != 3 || !outs.iter().all(|o| o.ends_with(".parquet")) {
            return Err("needs three outs (.parquet): the learned weights, the test paths and the metrics".into());
        }
        Ok(())
    }

    fn run(&self, ctx: &StageContext) -> Result<(), StageError> {
        let s = RltConfig::from_params(ctx.params)?;
        let p = &s.protocol;
        let data = rlt_data::load(&ctx.deps[0], &s.scene)?;
        let n = data.demos.len();
        if p.train >= n {
            return Err(format!(
                "param `train` = {}: {} has {n} successful demonstrations; train must leave some to test on",
                p.train,
                ctx.deps[0].display()
            )
            .into());
        }
        ctx.progress.set_total(p.splits as u64);
        ctx.progress.message(&format!(
            "{} {} on {n} demonstrations ({})",
            s.setting.method.name(),
            robot_name(p.robot),
            scenario_name(p.scenario)
        ));
        // Test planners only for the demonstrations some split tests on.
        let mut tested: Vec<usize> = (0..p.splits)
            .flat_map(|k| split_indices(n, p.train, p.seed, k).1)
            .collect();
        tested.sort_unstable();
        tested.dedup();
        let planners = test_planners(&data.demos, p, &s.setting, &tested)?;
        let mut outcomes = Vec::with_capacity(p.splits);
        for split in 0..p.splits {
            outcomes.push(run_split(
                &data.demos,
                p,
                &s.setting,
                split,
                &planners,
                &crate::clock::wall_seconds(),
            )?);
            ctx.progress.advance(1);
        }
        weights_table(&outcomes).write(&ctx.outs[0], ctx.name).stage_err()?;
        paths_table(&outcomes, &data)
            .write(&ctx.outs[1], ctx.name)
            .stage_err()?;
        metrics_table(&outcomes, p, data.skipped)
            .write(&ctx.outs[2], ctx.name)
            .stage_err()?;
        Ok(())
    }
}
