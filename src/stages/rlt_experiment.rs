//! `kind = "rlt-experiment"`: the thesis' RLT* experiments on the simulated social-navigation
//! world (`experiments::rlt`): ground-truth demonstrations, random train/test splits, each
//! method at each planning budget. Writes a metrics table (method, robot, task, scenario,
//! split = "test", run = the random partition, budget, cost_diff, initial_cost_diff,
//! learn_seconds, the learned weights w_*) and a table of the inner products of successive
//! subgradients (thesis Fig 4.3).

use super::params::Params;
use crate::experiments::rlt::{self, Protocol, Results, Setting};
use lfdpipe_algo::plan::Robot;
use lfdpipe_algo::rlt::{feature_names, Method, Social, K};
use lfdpipe_pipeline::{KindDoc, ParamDecl, ParamDefault as D, ParamType as T, StageResultExt};
use lfdpipe_pipeline::{Stage, StageContext, StageError, StageSpec};
use lfdpipe_sim::socialnav::{Scenario, World};
use lfdpipe_table::Metrics;

pub struct RltExperiment;

#[rustfmt::skip]
const PARAMS: &[ParamDecl] = &[
    ParamDecl::new("robot", T::Text, D::Value("\"holonomic\""), "holonomic or unicycle"),
    ParamDecl::new("scenarios", T::Texts, D::Value("[\"unknown-weights\"]"), "unknown-weights and/or unknown-weights-and-features"),
    ParamDecl::new("methods", T::Texts, D::Described("[\"rlt\", \"rlt-nc\", \"mmp\",
]; unicycle: [\"rlt\", \"rlt-nc\"]"),
        "the methods: rlt, rlt-nc, mmp (holonomic only)",
    ),
    ParamDecl::new(
        "rrt_vertices",
        T::Ints,
        D::Value("1000"),
        "the budgets of rlt and rlt-nc, RRT* vertices: a setting each",
    ),
    ParamDecl::new(
        "grid_resolutions",
        T::Numbers,
        D::Value("[0.2]"),
        "the budgets of mmp, grid resolutions in m: a setting each",
    ),
    ParamDecl::new(
        "demos",
        T::Int,
        D::Value("20"),
        "ground-truth demonstrations per scenario",
    ),
    ParamDecl::new(
        "demo_vertices",
        T::Int,
        D::Value("8000"),
        "RRT* vertices of the demonstrator's planner",
    ),
    ParamDecl::new(
        "train",
        T::Int,
        D::Value("10"),
        "demonstrations learnt from per split (1 ≤ train < demos); the rest are tested on",
    ),
    ParamDecl::new(
        "splits",
        T::Int,
        D::Value("7"),
        "random train/test partitions, at least 1",
    ),
    ITERATIONS,
    LAMBDA,
    DELTA,
    MARGIN_SCALE,
    MARGIN_RADIUS,
    ParamDecl::new(
        "seed",
        T::Int,
        D::Value("0"),
        "seeds the demonstrations, the splits and the planners' trees",
    ),
];

/// The learner's params that `rlt` shares.
pub(super) const ITERATIONS: ParamDecl = ParamDecl::new(
    "iterations",
    T::Int,
    D::Value("30"),
    "subgradient iterations, at least 1",
);
pub(super) const LAMBDA: ParamDecl = ParamDecl::new(
    "lambda",
    T::Number,
    D::Value("10"),
    "λ of eq 4.11: the data term's weight against ½‖w‖², > 0",
);
pub(super) const DELTA: ParamDecl =
    ParamDecl::new("delta", T::Number, D::Value("0.01"), "δ: the subgradient step, > 0");
pub(super) const MARGIN_SCALE: ParamDecl = ParamDecl::new(
    "margin_scale",
    T::Number,
    D::Value("0.5"),
    "μ: the margin's scale (0: no loss augmentation)",
);
pub(super) const MARGIN_RADIUS: ParamDecl = ParamDecl::new(
    "margin_radius",
    T::Number,
    D::Value("0.5"),
    "r: the radius of the margin's loss, m",
);

/// The learner's params shared by `rlt` and `rlt-experiment` (iterations, λ, δ, the margin's
/// scale and radius, seed), each defaulting to `base`'s value.
pub(super) fn learner_params(p: &Params, base: Protocol) -> Result<Protocol, StageError> {
    Ok(Protocol {
        iterations: p.usize("iterations", base.iterations)?,
        lambda: p.f64("lambda", base.lambda)?,
        delta: p.f64("delta", base.delta)?,
        margin_scale: p.f64("margin_scale", base.margin_scale)?,
        margin_radius: p.f64("margin_radius", base.margin_radius)?,
        seed: p.u64("seed", base.seed)?,
        ..base
    })
}

#[derive(Debug)]
pub(super) struct RltExperimentConfig {
    scenarios: Vec<Scenario>,
    demos: usize,
    demo_vertices: usize,
    protocol: Protocol,
}

impl RltExperimentConfig {
    pub(super) fn from_params(params: &toml::Table) -> Result<Self, StageError> {
        let p = Params::new(params, "rlt-experiment", PARAMS)?;
        let robot = match p.string("robot", Some("holonomic"))?.as_str() {
            "holonomic" => Robot::Holonomic,
            "unicycle" => Robot::Unicycle { heading_scale: 0.5 },
            other => return Err(format!("param `robot` = \"{other}\": the robots are holonomic and unicycle").into()),
        };
        let scenarios = p
            .strings("scenarios", &["unknown-weights"])?
            .iter()
            .map(|s| Scenario::parse(s))
            .collect::<Result<Vec<_>, _>>()
            .stage_err()?;
        let default_methods: &[&str] = match robot {
            Robot::Holonomic => &["rlt", "rlt-nc", "mmp"],
            Robot::Unicycle { .. } => &["rlt", "rlt-nc"],
        };
        let methods = p
            .strings("methods", default_methods)?
            .iter()
            .map(|m| Method::parse(m))
            .collect::<Result<Vec<_>, _>>()
            .stage_err()?;
        let vertices = p.usizes("rrt_vertices", &[1000])?;
        let resolutions = match p.raw("grid_resolutions") {
            None => vec![0.2],
            Some(toml::Value::Array(a)) => a
                .iter()
                .map(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)))
                .collect::<Option<Vec<f64>>>()
                .ok_or("param `grid_resolutions` must be a list of numbers (metres), e.g. [0.4, 0.2]")?,
            Some(_) => {
                return Err("param `grid_resolutions` must be a list of numbers (metres), e.g. [0.4, 0.2]".into())
            }
        };
        let mut settings = Vec::new();
        for &method in &methods {
            match method {
                Method::Mmp if robot != Robot::Holonomic => {
                    return Err(
                        "method `mmp` plans on a grid without motion constraints: it needs robot = \"holonomic\""
                            .into(),
                    )
                }
                Method::Mmp => settings.extend(resolutions.iter().map(|&budget| Setting { method, budget })),
                _ => settings.extend(vertices.iter().map(|&v| Setting {
                    method,
                    budget: v as f64,
                })),
            }
        }
        let d = match robot {
            Robot::Holonomic => Protocol::holonomic(Scenario::UnknownWeights, settings),
            Robot::Unicycle { .. } => Protocol {
                settings,
                ..Protocol::unicycle(1000)
            },
        };
        let protocol = Protocol {
            train: p.usize("train", d.train)?,
            splits: p.usize("splits", d.splits)?,
            ..learner_params(&p, d)?
        };
        let demos = p.usize("demos", 20)?;
        if protocol.train == 0 || protocol.train >= demos || protocol.splits == 0 || protocol.iterations == 0 {
            return Err(format!(
                "params: needs 1 ≤ train < demos ({} and {}), splits ≥ 1 and iterations ≥ 1",
                protocol.train, demos
            )
            .into());
        }
        Ok(RltExperimentConfig {
            scenarios,
            demos,
            demo_vertices: p.usize("demo_vertices", 8000)?,
            protocol,
        })
    }
}

fn tables(results: &Results, p: &Protocol) -> (Metrics, Metrics) {
    let rows = &results.rows;
    let mut m = Metrics::new()
        .text("method", rows.iter().map(|r| r.method.clone()).collect())
        .text("robot", rows.iter().map(|r| r.robot.clone()).collect())
        .text("task", rows.iter().map(|_| "socialnav".to_string()).collect())
        .text("scenario", rows.iter().map(|r| r.scenario.clone()).collect())
        // The cost differences are measured on the test split; `run` is which random
        // train/test partition.
        .text("split", rows.iter().map(|_| "test".to_string()).collect())
        .int("run", rows.iter().map(|r| r.split as i64).collect())
        .float("budget", rows.iter().map(|r| Some(r.budget)).collect())
        .float("cost_diff", rows.iter().map(|r| r.cost_diff).collect())
        .float("initial_cost_diff", rows.iter().map(|r| r.initial_cost_diff).collect())
        .float("learn_seconds", rows.iter().map(|r| Some(r.learn_seconds)).collect());
    for (k, name) in feature_names(Social::S1).iter().enumerate().take(K) {
        m = m.float(&format!("w_{name}"), rows.iter().map(|r| Some(r.weights[k])).collect());
    }
    let meta = serde_json::json!({
        "train": p.train, "splits": p.splits, "iterations": p.iterations, "lambda": p.lambda,
        "delta": p.delta, "margin_scale": p.margin_scale, "margin_radius": p.margin_radius, "seed": p.seed,
        "budget": "RRT* vertices (rlt, rlt-nc) or grid resolution in metres (mmp)",
        "cost_diff": "mean over the test split of w_gtᵀ(F_gt(planned) − F_gt(demonstrated)), thesis eq 4.15",
    })
    .to_string();
    let g = &results.gradients;
    let grads = Metrics::new()
        .text("method", g.iter().map(|r| r.method.clone()).collect())
        .text("scenario", g.iter().map(|r| r.scenario.clone()).collect())
        .int("run", g.iter().map(|r| r.split as i64).collect())
        .float("budget", g.iter().map(|r| Some(r.budget)).collect())
        .int("iteration", g.iter().map(|r| r.iteration as i64).collect())
        .float("inner_product", g.iter().map(|r| Some(r.inner_product)).collect());
    (m.meta("protocol", meta), grads)
}

impl Stage for RltExperiment {
    fn kind(&self) -> &'static str {
        "rlt-experiment"
    }
    fn version(&self) -> u32 {
        1
    }
    fn summary(&self) -> &'static str {
        "the thesis' RLT* experiments (RLT*, RLT*-NC, MMP) on the simulated social-navigation world → metrics.parquet + gradients.parquet"
    }

    fn params(&self) -> &'static [ParamDecl] {
        PARAMS
    }
    fn doc(&self) -> KindDoc {
        KindDoc {
            deps: "none: the demonstrations come from the simulated world's ground truth",
            outs: "two .parquet: the metrics table and the table of successive subgradients' inner products (Fig 4.3)",
            other_params: None,
        }
    }

    fn check(&self, spec: &StageSpec) -> Result<(), StageError> {
        RltExperimentConfig::from_params(&spec.params)?;
        let outs: Vec<&str> = spec.outs.iter().map(|o| o.value.as_str()).collect();
        if outs.len() != 2 || !outs.iter().all(|o| o.ends_with(".parquet")) {
            return Err("needs two outs: the metrics table and the gradient table (.parquet)".into());
        }
        Ok(())
    }

    fn run(&self, ctx: &StageContext) -> Result<(), StageError> {
        let s = RltExperimentConfig::from_params(ctx.params)?;
        let p = &s.protocol;
        ctx.progress
            .set_total((s.scenarios.len() * p.settings.len() * p.splits) as u64);
        let mut all = Results::default();
        for &scenario in &s.scenarios {
            ctx.progress
                .message(&format!("{}: ground-truth demonstrations", scenario.name()));
            let demos = World::default()
                .demonstrations(p.robot, scenario, s.demos, s.demo_vertices, p.seed)
                .stage_err()?;
            let protocol = Protocol {
                scenario: Some(scenario),
                ..p.clone()
            };
            ctx.progress.message(scenario.name());
            let r = rlt::run(
                &demos,
                &protocol,
                &|_| ctx.progress.advance(1),
                &crate::clock::wall_seconds(),
            )?;
            all.rows.extend(r.rows);
            all.gradients.extend(r.gradients);
        }
        let (metrics, gradients) = tables(&all, p);
        metrics.write(&ctx.outs[0], ctx.name).stage_err()?;
        gradients.write(&ctx.outs[1], ctx.name).stage_err()?;
        Ok(())
    }
}
