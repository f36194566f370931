//! `kind = "irlf-experiment"`: the thesis' IRL/IRLF experiments on a tabular world
//! (`experiments::irlf`), written as a metrics table (scenario, method, run, iteration,
//! train_states_d, v_d_test, v_f_test, v_d_gap, grad_norm, lambda) and a claims file saying
//! whether the thesis' claims hold on these runs.

use super::params::Params;
use crate::experiments::irlf::{self, claims, parse_method, Protocol, Row};
use lfdpipe_pipeline::{KindDoc, ParamDecl, ParamDefault as D, ParamType as T, StageResultExt};
use lfdpipe_pipeline::{Stage, StageContext, StageError, StageSpec};
use lfdpipe_sim::{factory, gridworld};
use lfdpipe_table::Metrics;

pub struct IrlfExperiment;

#[rustfmt::skip]
const PARAMS: &[ParamDecl] = &[
    ParamDecl::new("world", T::Text, D::Required, "the tabular world: irlf-gridworld or factory"),
    ParamDecl::new("scenarios", T::Texts, D::Described("the world's: contrasting, overlapping, complementary (irlf-gridworld); factory"), "the scenarios to run"),
    ParamDecl::new("methods", T::Texts, D::Value("[\"irl\", \"irlf\", \"irlf-annealed\"]"), "the methods to compare: irl, irlf, irlf-annealed"),
    ParamDecl::new("runs", T::Int, D::Value("20"), "runs per scenario, size and method, at least 1"),
    ParamDecl::new("iterations", T::Int, D::Value("60"), "gradient iterations per run, at least 1"),
    ParamDecl::new("train_states_d", T::Ints, D::Value("5"), "training initial states of the successful demonstrations; a list runs each size"),
    ParamDecl::new("train_states_f", T::Int, D::Value("5"), "training initial states of the failed demonstrations"),
    ParamDecl::new("demos_per_state", T::Int, D::Value("0"), "demonstrations sampled from each training state; 0 takes the experts' exact feature expectations (the thesis)"),
    ParamDecl::new("horizon", T::Int, D::Value("15"), "the policies' horizon, steps"),
    ParamDecl::new("discount", T::Number, D::Value("1"), "discount in [0, 1] (1: the thesis' undiscounted horizon)"),
    ParamDecl::new("learning_rate", T::Number, D::Value("0.08"), "α: the gradient step on w^D"),
    ParamDecl::new("lambda0", T::Number, D::Value("5"), "λ_0 of irlf-annealed"),
    ParamDecl::new("lambda_decay", T::Number, D::Value("0.96"), "α_λ: the annealed λ's factor per iteration"),
    ParamDecl::new("lambda_min", T::Number, D::Value("1.4285714285714286"), "λ_min (1/0.7): the annealed λ's floor"),
    ParamDecl::new("lambda_fixed", T::Number, D::Value("1.4285714285714286"), "λ of irlf, constant (the thesis gives none: λ_min)"),
    ParamDecl::new("init_scale", T::Number, D::Value("1"), "w^D starts uniform in ±init_scale"),
    ParamDecl::new("seed", T::Int, D::Value("0"), "seeds each run's training states, sampled demonstrations and initial weights"),
];

#[derive(Debug)]
pub(super) struct IrlfExperimentConfig {
    world: String,
    scenarios: Vec<String>,
    methods: Vec<lfdpipe_algo::irl::Method>,
    sizes: Vec<usize>,
    protocol: Protocol,
}

impl IrlfExperimentConfig {
    pub(super) fn from_params(params: &toml::Table) -> Result<Self, StageError> {
        let p = Params::new(params, "irlf-experiment", PARAMS)?;
        let d = Protocol::default();
        let world = p.string("world", None)?;
        let default_scenarios: &[&str] = match world.as_str() {
            "irlf-gridworld" => &gridworld::SCENARIOS,
            "factory" => &["factory"],
            other => {
                return Err(
                    format!("param `world` = \"{other}\": the IRLF worlds are irlf-gridworld and factory").into(),
                )
            }
        };
        let scenarios = p.strings("scenarios", default_scenarios)?;
        for s in &scenarios {
            if world == "factory" && s != "factory" {
                return Err(format!("scenario `{s}`: the factory world has the one scenario `factory`").into());
            }
            if world == "irlf-gridworld" {
                gridworld::scenario(s).stage_err()?;
            }
        }
        let methods = p
            .strings("methods", &["irl", "irlf", "irlf-annealed"])?
            .iter()
            .map(|m| parse_method(m))
            .collect::<Result<Vec<_>, _>>()?;
        let sizes = p.usizes("train_states_d", &[d.train_states_d])?;
        if sizes.is_empty() || sizes.contains(&0) {
            return Err("param `train_states_d` must be positive (or a list of positive sizes)".into());
        }
        let protocol = Protocol {
            runs: p.usize("runs", d.runs)?,
            iterations: p.usize("iterations", d.iterations)?,
            train_states_d: sizes[0],
            train_states_f: p.usize("train_states_f", d.train_states_f)?,
            demos_per_state: p.usize("demos_per_state", d.demos_per_state)?,
            horizon: p.usize("horizon", d.horizon)?,
            discount: p.f64("discount", d.discount)?,
            learning_rate: p.f64("learning_rate", d.learning_rate)?,
            lambda0: p.f64("lambda0", d.lambda0)?,
            lambda_decay: p.f64("lambda_decay", d.lambda_decay)?,
            lambda_min: p.f64("lambda_min", d.lambda_min)?,
            lambda_fixed: p.f64("lambda_fixed", d.lambda_fixed)?,
            init_scale: p.f64("init_scale", d.init_scale)?,
            seed: p.u64("seed", d.seed)?,
        };
        if protocol.runs == 0 || protocol.iterations == 0 {
            return Err("params `runs` and `iterations` must be at least 1".into());
        }
        Ok(IrlfExperimentConfig {
            world,
            scenarios,
            methods,
            sizes,
            protocol,
        })
    }
}

fn metrics(rows: &[Row], world: &str, protocol: &Protocol) -> Metrics {
    // The experts' V_D: what a learner would reach by copying the successful expert.
    let expert_v_d = |s: &str| {
        rows.iter()
            .find(|r| r.method == "expert-d" && r.scenario == s)
            .map(|r| r.v_d_test)
            .unwrap_or(f64::NAN)
    };
    Metrics::new()
        .text("method", rows.iter().map(|r| r.method.clone()).collect())
        .text("task", rows.iter().map(|_| world.to_string()).collect())
        .text("scenario", rows.iter().map(|r| r.scenario.clone()).collect())
        .int("run", rows.iter().map(|r| r.run as i64).collect())
        .int("iteration", rows.iter().map(|r| r.iteration as i64).collect())
        .int("train_states_d", rows.iter().map(|r| r.train_states_d as i64).collect())
        .float("v_d_test", rows.iter().map(|r| Some(r.v_d_test)).collect())
        .float("v_f_test", rows.iter().map(|r| Some(r.v_f_test)).collect())
        .float(
            "v_d_gap",
            rows.iter().map(|r| Some(expert_v_d(&r.scenario) - r.v_d_test)).collect(),
        )
        .float("grad_norm", rows.iter().map(|r| Some(r.grad_norm)).collect())
        .float("lambda", rows.iter().map(|r| r.lambda).collect())
        .meta(
            "protocol",
            serde_json::json!({
                "runs": protocol.runs, "iterations": protocol.iterations, "train_states_f": protocol.train_states_f,
                "demos_per_state": protocol.demos_per_state, "horizon": protocol.horizon, "discount": protocol.discount,
                "learning_rate": protocol.learning_rate, "lambda0": protocol.lambda0, "lambda_decay": protocol.lambda_decay,
                "lambda_min": protocol.lambda_min, "lambda_fixed": protocol.lambda_fixed, "seed": protocol.seed,
                "test_states": "all states, uniform",
            })
            .to_string(),
        )
}

impl Stage for IrlfExperiment {
    fn kind(&self) -> &'static str {
        "irlf-experiment"
    }
    fn version(&self) -> u32 {
        1
    }
    fn summary(&self) -> &'static str {
        "the thesis' IRL/IRLF experiments on irlf-gridworld or factory → metrics.parquet (per scenario, method, run, iteration) + claims.json"
    }

    fn params(&self) -> &'static [ParamDecl] {
        PARAMS
    }
    fn doc(&self) -> KindDoc {
        KindDoc {
            deps: "none: the demonstrations come from the world's experts",
            outs: "two: the metrics table (.parquet; per scenario, method, run, iteration) and the claims (.json)",
            other_params: None,
        }
    }

    fn check(&self, spec: &StageSpec) -> Result<(), StageError> {
        IrlfExperimentConfig::from_params(&spec.params)?;
        let outs: Vec<&str> = spec.outs.iter().map(|o| o.value.as_str()).collect();
        if outs.len() != 2 || !outs[0].ends_with(".parquet") || !outs[1].ends_with(".json") {
            return Err("needs two outs: the metrics table (.parquet) and the claims (.json)".into());
        }
        Ok(())
    }

    fn run(&self, ctx: &StageContext) -> Result<(), StageError> {
        let s = IrlfExperimentConfig::from_params(ctx.params)?;
        let world = match s.world.as_str() {
            "factory" => factory::world(),
            _ => gridworld::world(),
        };
        let mdp = lfdpipe_sim::tabular::mdp_of(&world).stage_err()?;
        let jobs = s.scenarios.len() * s.sizes.len() * s.methods.len() * s.protocol.runs;
        ctx.progress.set_total(jobs as u64);
        let mut rows = Vec::new();
        for name in &s.scenarios {
            let scenario = match s.world.as_str() {
                "factory" => factory::scenario(),
                _ => gridworld::scenario(name).stage_err()?,
            };
            for &n in &s.sizes {
                let protocol = Protocol {
                    train_states_d: n,
                    ..s.protocol.clone()
                };
                ctx.progress
                    .message(&format!("{name}, {n} training states, {} runs", protocol.runs));
                rows.extend(irlf::run(&mdp, &scenario, &s.methods, &protocol, &|_| {
                    ctx.progress.advance(1)
                })?);
            }
        }
        metrics(&rows, &s.world, &s.protocol)
            .write(&ctx.outs[0], ctx.name)
            .stage_err()?;
        let claims = claims(&rows, &s.world);
        let text = serde_json::to_string_pretty(&claims).stage_err()?;
        lfdpipe_fsx::write_atomic(&ctx.outs[1], text.as_bytes()).in_file(&ctx.outs[1])?;
        Ok(())
    }
}
