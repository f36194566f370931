//! `kind = "irl"`: learn a reward with maximum causal entropy IRL or IRLF (`method = "irl" |
//! "irlf" | "irlf-annealed"`). Deps: an MDP's tables (an `mdp` stage's out, or your own
//! transitions and features tables) and a `feature-expectations` stage's out (the success and
//! failure expectations and initial distributions). Writes into the one out directory:
//! weights.parquet, reward.parquet, policy.parquet, expectations.parquet (the model's μ from
//! each dataset's initial states) and curve.parquet (iteration, grad_norm, lambda, and
//! v_d_test / v_f_test when params `world` and `scenario` give the ground truth).

use super::params::{Params, SetByParam};
use crate::data::tabular::{inputs_of_kind, mdp_from_inputs, one_input, scenario};
use crate::experiments::irl_eval::{demos_of, evaluate, Score};
use crate::experiments::irlf::{method_name, parse_method};
use lfdpipe_algo::irl::{learn, Config, Demos, Learned, Method};
use lfdpipe_algo::mdp::{model_feature_expectations, Mdp, SoftPolicy};
use lfdpipe_pipeline::{KindDoc, ParamDecl, ParamDefault as D, ParamType as T, StageResultExt};
use lfdpipe_pipeline::{Stage, StageContext, StageError, StageSpec};
use lfdpipe_table::Metrics;
use lfdpipe_table::{
    read_expectation_settings, read_expectations, read_initial, read_steps, write_expectations, write_policy,
    write_reward, write_weights, ChainSettings, Expectation, MdpInfo,
};

pub struct Irl;

/// (iteration, gradient norm, λ, ground-truth (V_D,test, V_F,test) if known).
type CurvePoint = (usize, f64, Option<f64>, Option<(f64, f64)>);

#[rustfmt::skip]
const PARAMS: &[ParamDecl] = &[
    ParamDecl::new("method", T::Text, D::Value("\"irl\""), "\"irl\" (successes only), \"irlf\" (failures too, constant λ) or \"irlf-annealed\" (λ annealed); the irlf methods need failed demonstrations"),
    ParamDecl::new("learning_rate", T::Number, D::Value("0.5"), "α: the gradient step on w^D, or its start with step = \"adaptive\" (the thesis' experiments use 0.08, fixed, for 60 iterations)"),
    ParamDecl::new("iterations", T::Int, D::Value("1000"), "gradient iterations at most (see `tolerance`)"),
    ParamDecl::new("seed", T::Int, D::Value("0"), "seeds the initial w^D"),
    ParamDecl::new("horizon", T::Int, D::Value("15"), "the policy's horizon, steps; must be the horizon the feature expectations were summed over (the feature-expectations stage's default is also 15)"),
    ParamDecl::new("discount", T::Number, D::Value("1"), "discount in [0, 1] for planning and feature expectations (1: the thesis' undiscounted horizon); must be the feature expectations' discount"),
    ParamDecl::new("lambda", T::Number, D::Described("1.4285714285714286 (1/0.7) for irlf, else 5"), "λ of irlf, λ_0 of irlf-annealed (irl ignores it)"),
    ParamDecl::new("lambda_decay", T::Number, D::Value("0.96"), "α_λ: the annealed λ's factor per iteration"),
    ParamDecl::new("lambda_min", T::Number, D::Value("1.4285714285714286"), "λ_min (1/0.7): the annealed λ's floor"),
    ParamDecl::new("init_scale", T::Number, D::Value("1"), "w^D starts uniform in [−init_scale, init_scale] (from `seed`); 0 starts at zero"),
    ParamDecl::new("step", T::Text, D::Value("\"adaptive\""), "\"adaptive\": α starts at `learning_rate`, grows ×1.1 while the gradient shrinks and halves when it grows; \"fixed\": α stays `learning_rate` (the thesis' rule)"),
    ParamDecl::new("tolerance", T::Number, D::Value("0.0001"), "stop once ‖μ^π|_D − μ̃^D‖ < tolerance; 0 runs every iteration"),
    ParamDecl::new("heatmap", T::Texts, D::Described("the first two state variables"), "the two state variables (x, then y) of reward_heatmap.png and .svg: the learned reward per pair of their bins, averaged over the actions and the other variables' bins; one name draws one row, [] draws none"),
    ParamDecl::new("world", T::Text, D::Unset, "with `scenario`: the tabular world whose ground truth scores the curve (v_d_test, v_f_test)"),
    ParamDecl::new("scenario", T::Text, D::Unset, "with `world`: the scenario giving that ground truth"),
];

/// The stage's defaults run to convergence on a user's data, where the thesis' (0.08, 60
/// iterations; `irlf-experiment` keeps them) stop at a gradient of about 1 % of its start.
const STAGE_LEARNING_RATE: f64 = 0.5;
const STAGE_ITERATIONS: usize = 1000;
const STAGE_TOLERANCE: f64 = 1e-4;

#[derive(Debug)]
pub(super) struct IrlConfig {
    learn: Config,
    /// Whether `horizon` and `discount` were set by params (else the defaults).
    horizon_set: SetByParam,
    discount_set: SetByParam,
    /// The ground truth (world, scenario) that scores the curve, if given.
    truth: Option<(String, String)>,
    /// The heat map's state variables, by name (None: the first two).
    heatmap: Option<Vec<String>>,
}

impl IrlConfig {
    pub(super) fn from_params(params: &toml::Table) -> Result<Self, StageError> {
        let p = Params::new(params, "irl", PARAMS)?;
        let method = parse_method(&p.string("method", Some("irl"))?)?;
        let d = Config::thesis(method, 0);
        let learn = Config {
            method,
            learning_rate: p.f64("learning_rate", STAGE_LEARNING_RATE)?,
            iterations: p.usize("iterations", STAGE_ITERATIONS)?,
            seed: p.u64("seed", 0)?,
            horizon: p.usize("horizon", d.horizon)?,
            discount: p.f64("discount", d.discount)?,
            lambda: p.f64("lambda", if method == Method::Irlf { d.lambda_min } else { d.lambda })?,
            lambda_decay: p.f64("lambda_decay", d.lambda_decay)?,
            lambda_min: p.f64("lambda_min", d.lambda_min)?,
            init_scale: p.f64("init_scale", d.init_scale)?,
            tolerance: p.f64("tolerance", STAGE_TOLERANCE)?,
            adaptive_step: match p.string("step", Some("adaptive"))?.as_str() {
                "adaptive" => true,
                "fixed" => false,
                other => {
                    return Err(StageError::new(format!(
                        "param `step` of the irl stage must be \"adaptive\" or \"fixed\", not \"{other}\""
                    ))
                    .with_param("step"))
                }
            },
        };
        let truth = match (p.has("world"), p.has("scenario")) {
            (true, true) => {
                let w = p.string("world", None)?;
                let s = p.string("scenario", None)?;
                scenario(&w, &s)?;
                Some((w, s))
            }
            (false, false) => None,
            _ => {
                return Err(
                    "params `world` and `scenario` go together (the ground truth for v_d_test, v_f_test)".into(),
                )
            }
        };
        let heatmap = if p.has("heatmap") {
            let names = p.strings("heatmap", &[])?;
            if names.len() > 2 || (names.len() == 2 && names[0] == names[1]) {
                return Err(StageError::new(format!(
                    "param `heatmap` names the x and y state variables of the reward's heat map, e.g. heatmap = [\"x\", \"y\"]; it is {names:?}"
                ))
                .with_param("heatmap"));
            }
            Some(names)
        } else {
            None
        };
        Ok(IrlConfig {
            learn,
            horizon_set: SetByParam(p.has("horizon")),
            discount_set: SetByParam(p.has("discount")),
            truth,
            heatmap,
        })
    }
}

/// Refuse expectations summed over another horizon or discount than this stage plans with:
/// IRL's gradient is their difference from the policy's expectations, which then never
/// vanishes (on a user's frames: a gradient norm stuck at 634 and weights of 200–900).
fn check_chain(
    chain: &ChainSettings,
    config: &IrlConfig,
    stage: &str,
    path: &std::path::Path,
) -> Result<(), StageError> {
    let from = |name: &str, set: bool| {
        if set {
            format!("param `{name}` of stage `{stage}`")
        } else {
            format!("the default of stage `{stage}` (kind irl)")
        }
    };
    let cfg = &config.learn;
    if chain.horizon != cfg.horizon {
        let theirs = if chain.horizon == 0 {
            "whole demonstrations (horizon = 0)".to_string()
        } else {
            format!("horizon = {}", chain.horizon)
        };
        return Err(StageError::new(format!(
            "the feature expectations in {} were summed over {theirs}, set by {}, but stage `{stage}` plans over horizon = {}, set by {}; IRL matches the two, so they must be equal: give both stages the same `horizon`",
            path.display(),
            chain.horizon_from,
            cfg.horizon,
            from("horizon", config.horizon_set.0),
        ))
        .with_param("horizon")
        .refusal());
    }
    if (chain.discount - cfg.discount).abs() > 1e-12 {
        return Err(StageError::new(format!(
            "the feature expectations in {} were computed with discount = {}, set by {}, but stage `{stage}` plans with discount = {}, set by {}; give both stages the same `discount`",
            path.display(),
            chain.discount,
            chain.discount_from,
            cfg.discount,
            from("discount", config.discount_set.0),
        ))
        .with_param("discount")
        .refusal());
    }
    Ok(())
}

/// The horizon and discount this stage's model expectations were computed with.
fn planned_with(cfg: &Config, stage: &str) -> ChainSettings {
    ChainSettings {
        horizon: cfg.horizon,
        discount: cfg.discount,
        horizon_from: format!("stage `{stage}`"),
        discount_from: format!("stage `{stage}`"),
    }
}

/// The model's feature expectations from each dataset's initial states, next to the empirical
/// ones (success, then failure if there are failed demonstrations).
fn expectation_sets(
    mdp: &Mdp,
    policy: &SoftPolicy,
    d: &Demos,
    f: Option<&Demos>,
    discount: f64,
) -> Result<Vec<Expectation>, String> {
    let mut sets = Vec::new();
    for (set, demos) in [("success", Some(d)), ("failure", f)] {
        if let Some(demos) = demos {
            sets.push(Expectation {
                dataset: set.into(),
                kind: "model".into(),
                values: model_feature_expectations(mdp, policy, &demos.initial, discount).map_err(|e| e.to_string())?,
            });
            sets.push(Expectation {
                dataset: set.into(),
                kind: "empirical".into(),
                values: demos.feature_expectations.clone(),
            });
        }
    }
    Ok(sets)
}

fn evaluation_table(method: &str, n_actions: usize, scores: &[Score]) -> Metrics {
    Metrics::new()
        .text("method", scores.iter().map(|_| method.to_string()).collect())
        .text("split", scores.iter().map(|r| r.split.to_string()).collect())
        .text("dataset", scores.iter().map(|r| r.dataset.clone()).collect())
        .int("steps", scores.iter().map(|r| r.steps as i64).collect())
        .float(
            "log_likelihood",
            scores.iter().map(|r| Some(r.log_likelihood)).collect(),
        )
        .float(
            "uniform_log_likelihood",
            scores.iter().map(|_| Some(-(n_actions as f64).ln())).collect(),
        )
        .float("fe_gap", scores.iter().map(|r| r.fe_gap).collect())
}

/// weights.parquet, reward.parquet and policy.parquet of what was learned.
fn write_learned(
    out: &std::path::Path,
    method: &str,
    info: &MdpInfo,
    mdp: &Mdp,
    learned: &Learned,
    discount: f64,
) -> Result<(), StageError> {
    write_weights(
        &out.join("weights.parquet"),
        method,
        &info.feature_names,
        &learned.w_d,
        &learned.w_f,
    )
    .stage_err()?;
    write_reward(
        &out.join("reward.parquet"),
        info.n_actions,
        &mdp.reward(&learned.weights).stage_err()?,
    )
    .stage_err()?;
    let pol = &learned.policy;
    write_policy(
        &out.join("policy.parquet"),
        pol.horizon(),
        info.n_states,
        info.n_actions,
        discount,
        &|t, s, a| pol.prob(t, s, a),
    )
    .stage_err()
}

/// reward_by_state.parquet: per state, the centre of each state variable's bin (the integer
/// value for a world's variables) and the reward averaged over the actions, so that the learned
/// reward can be read (or plotted) in the state's own units.
fn write_reward_by_state(
    out: &std::path::Path,
    method: &str,
    info: &MdpInfo,
    reward: &[f64],
    stage: &str,
) -> Result<Vec<f64>, StageError> {
    let (states, _) = crate::data::tabular::discretizers(info)?;
    let n_actions = info.n_actions.max(1);
    let names = state_var_names(info, states.edges().len());
    let bins: Vec<Vec<usize>> = (0..info.n_states).map(|s| states.bins(s)).collect();
    let mut table = Metrics::new()
        .text("method", vec![method.to_string(); info.n_states])
        .int("s", (0..info.n_states as i64).collect());
    for (i, name) in names.iter().enumerate() {
        table = table.float(name, bins.iter().map(|b| states.bin_centre(i, b[i])).collect());
    }
    let r_mean: Vec<f64> = (0..info.n_states)
        .map(|s| reward[s * n_actions..(s + 1) * n_actions].iter().sum::<f64>() / n_actions as f64)
        .collect();
    table
        .float("r", r_mean.iter().copied().map(Some).collect())
        .write(&out.join("reward_by_state.parquet"), stage)
        .stage_err()?;
    Ok(r_mean)
}

/// The state variables' names (`x0`, `x1`… where the MDP has none).
fn state_var_names(info: &MdpInfo, n: usize) -> Vec<String> {
    (0..n)
        .map(|i| {
            info.state_vars
                .get(i)
                .map_or_else(|| format!("x{i}"), |(name, _)| name.clone())
        })
        .collect()
}

/// The heat map's axes: the indices and names of param `heatmap`'s state variables (default the
/// first two); None for `heatmap = []`. Checked before learning, so a wrong name costs nothing.
type HeatmapAxes = Option<(usize, Option<usize>, Vec<String>)>;

fn heatmap_axes(info: &MdpInfo, n_vars: usize, chosen: Option<&[String]>) -> Result<HeatmapAxes, StageError> {
    let names = state_var_names(info, n_vars);
    let axes: Vec<String> = match chosen {
        Some(c) => c.to_vec(),
        None => names.iter().take(2).cloned().collect(),
    };
    if axes.is_empty() {
        return Ok(None);
    }
    let index = |n: &String| {
        names.iter().position(|x| x == n).ok_or_else(|| {
            StageError::new(format!(
                "param `heatmap`: the MDP has no state variable `{n}`; its variables are {}",
                names.join(", ")
            ))
            .with_param("heatmap")
            .refusal()
        })
    };
    let x = index(&axes[0])?;
    let y = axes.get(1).map(index).transpose()?;
    Ok(Some((x, y, axes)))
}

/// reward_heatmap.png and .svg: the per-state reward over the two state variables `axes`.
fn write_reward_heatmap(
    out: &std::path::Path,
    method: &str,
    info: &MdpInfo,
    by_state: &[f64],
    axes: &HeatmapAxes,
) -> Result<(), StageError> {
    let Some((x, y, names)) = axes else {
        return Ok(());
    };
    let (states, _) = crate::data::tabular::discretizers(info)?;
    let grid = crate::experiments::reward_grid::reward_grid(&states, by_state, *x, *y)?;
    let map = crate::report::heatmap::HeatMap {
        title: format!("learned reward ({method}), mean over actions and other variables"),
        x_label: names[0].clone(),
        y_label: names.get(1).cloned().unwrap_or_default(),
        value_label: "reward".into(),
        x_edges: grid.x_edges,
        y_edges: grid.y_edges,
        values: grid.values,
    };
    for ext in ["png", "svg"] {
        crate::report::heatmap::write_heatmap(&out.join(format!("reward_heatmap.{ext}")), &map)?;
    }
    Ok(())
}

/// The learning curve: a row per iteration.
fn curve_table(method: &str, curve: &[CurvePoint]) -> Metrics {
    Metrics::new()
        .text("method", curve.iter().map(|_| method.to_string()).collect())
        .int("iteration", curve.iter().map(|c| c.0 as i64).collect())
        .float("grad_norm", curve.iter().map(|c| Some(c.1)).collect())
        .float("lambda", curve.iter().map(|c| c.2).collect())
        .float("v_d_test", curve.iter().map(|c| c.3.map(|v| v.0)).collect())
        .float("v_f_test", curve.iter().map(|c| c.3.map(|v| v.1)).collect())
}

impl Stage for Irl {
    fn kind(&self) -> &'static str {
        "irl"
    }
    fn version(&self) -> u32 {
        // 2: defaults changed (one horizon and discount for the chain; irl runs to convergence).
        // 3: writes mdp.json (for `predict`) and the reward heat map.
        3
    }
    fn summary(&self) -> &'static str {
        "maximum causal entropy IRL or IRLF on an MDP's tables and feature expectations → weights, reward, policy, model expectations, learning curve"
    }

    fn params(&self) -> &'static [ParamDecl] {
        PARAMS
    }
    fn doc(&self) -> KindDoc {
        KindDoc {
            deps: "an MDP's tables (an mdp stage's out, or transitions + features tables) and a feature-expectations stage's out",
            outs: "one directory: weights.parquet, reward.parquet, reward_by_state.parquet (each state's bin centres and its reward averaged over actions), reward_heatmap.png and .svg (that reward over two state variables, param `heatmap`), policy.parquet, mdp.json (the MDP's bins, for `lfdpipe predict`), expectations.parquet, curve.parquet, and evaluation.parquet (log-likelihood per step and feature-expectation gap on the training and held-out demonstrations) when the feature-expectations stage wrote steps.parquet",
            other_params: None,
        }
    }

    fn check(&self, spec: &StageSpec) -> Result<(), StageError> {
        IrlConfig::from_params(&spec.params)?;
        if spec.outs.len() != 1 {
            return Err(
                "needs exactly one out: the directory for weights, reward, policy, expectations and curve".into(),
            );
        }
        if spec.deps.is_empty() {
            return Err("needs deps: an mdp stage's out (or transitions + features tables) and a feature-expectations stage's out".into());
        }
        Ok(())
    }

    fn run(&self, ctx: &StageContext) -> Result<(), StageError> {
        let config = IrlConfig::from_params(ctx.params)?;
        let (info, mdp) = mdp_from_inputs(ctx.inputs)?;
        let fe_path = one_input(
            ctx.inputs,
            "expectations",
            "add a feature-expectations stage's out directory to deps",
        )?;
        if let Some(chain) = read_expectation_settings(&fe_path).stage_err()? {
            check_chain(&chain, &config, ctx.name, &fe_path)?;
        }
        let IrlConfig {
            learn: cfg,
            truth,
            heatmap,
            ..
        } = config;
        let (states, _) = crate::data::tabular::discretizers(&info)?;
        let axes = heatmap_axes(&info, states.edges().len(), heatmap.as_deref())?;
        let expectations = read_expectations(&fe_path).stage_err()?;
        let mut initial = Vec::new();
        for p in inputs_of_kind(ctx.inputs, "initial") {
            initial.extend(read_initial(&p).stage_err()?);
        }
        let n = info.n_states;
        let d = demos_of(&expectations, &initial, n, "success")
            .ok_or("no empirical expectations of `success` demonstrations among the deps")?;
        let f = demos_of(&expectations, &initial, n, "failure");
        if cfg.method != Method::Irl && f.is_none() {
            return Err(StageError::new(format!(
                "method `{}` learns from failed demonstrations too, but {} has none (no episode labelled `failure`): label the failed episodes at ingest ([episode] label in the map), or use method = \"irl\"",
                method_name(cfg.method),
                fe_path.display()
            ))
            .with_param("method")
            .refusal());
        }
        let truth = truth
            .map(|(w, s)| scenario(&w, &s))
            .transpose()?
            .map(|sc| (sc, vec![1.0 / n as f64; n]));
        let mut curve: Vec<CurvePoint> = Vec::new();
        let mut failed = None;
        ctx.progress.set_total(cfg.iterations as u64);
        // Each iteration frees and reallocates its rewards and visitations (6.7 MB per state or
        // 60 MB per pair, and 13 MB, at the thesis' size): keep them in the process instead of
        // faulting them in again.
        crate::memory::keep_freed_memory();
        let learned = learn(&mdp, &d, f.as_ref(), &cfg, |it, policy| {
            let values = truth.as_ref().map(|(sc, test)| {
                let mu = model_feature_expectations(&mdp, policy, test, cfg.discount).map_err(|e| e.to_string())?;
                let dot = |w: &[f64]| w.iter().zip(&mu).map(|(a, b)| a * b).sum::<f64>();
                Ok::<_, String>((dot(&sc.w_success), dot(&sc.w_failure)))
            });
            let values = match values.transpose() {
                Ok(v) => v,
                Err(e) => {
                    failed = Some(e);
                    None
                }
            };
            curve.push((it.iteration, it.grad_norm, it.lambda, values));
            ctx.progress.advance(1);
        })
        .stage_err()?;
        if let Some(e) = failed {
            return Err(e.into());
        }
        let out = &ctx.outs[0];
        std::fs::create_dir_all(out).in_file(out)?;
        let name = method_name(cfg.method);
        write_learned(out, name, &info, &mdp, &learned, cfg.discount)?;
        // The MDP's description with its bins, so that `predict` can bin a dataset's frames.
        let mdp_json = serde_json::to_string_pretty(&info).stage_err()?;
        lfdpipe_fsx::write_atomic(out.join(super::predict_irl::MDP_JSON), mdp_json.as_bytes()).in_file(out)?;
        let reward = mdp.reward(&learned.weights).stage_err()?;
        let by_state = write_reward_by_state(out, name, &info, &reward, ctx.name)?;
        write_reward_heatmap(out, name, &info, &by_state, &axes)?;
        let pol = &learned.policy;
        let sets = expectation_sets(&mdp, pol, &d, f.as_ref(), cfg.discount)?;
        write_expectations(
            &out.join("expectations.parquet"),
            &info.feature_names,
            &planned_with(&cfg, ctx.name),
            &sets,
            serde_json::json!({}),
        )
        .stage_err()?;
        curve_table(name, &curve)
            .write(&out.join("curve.parquet"), ctx.name)
            .stage_err()?;
        if let Some(steps_path) = inputs_of_kind(ctx.inputs, "steps").first() {
            let steps = read_steps(steps_path).stage_err()?;
            let scores = evaluate(&mdp, pol, &steps, &expectations, &initial, cfg.discount)?;
            evaluation_table(name, info.n_actions, &scores)
                .write(&out.join("evaluation.parquet"), ctx.name)
                .stage_err()?;
        }
        Ok(())
    }
}
