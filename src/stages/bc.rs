//! `kind = "bc"`: behaviour cloning on any trajectory dataset (what `ingest --map` writes):
//! the action regressed on the inputs the user names (`observation.state` and other numeric
//! frame columns) over a window of the last `history` frames, with `model = "gbr" | "mlp" |
//! "lstm"` ([`lfdpipe_algo::cloning`]), split by episode. Dep: the dataset directory. Writes
//! into the one out directory: model.json (+ weights.safetensors or gbr_<j>.json),
//! predictions.parquet, metrics.parquet, curve.parquet and features.parquet (README "Behaviour
//! cloning" has the columns).

use super::params::Params;
use crate::experiments::bc::{inputs_json, train, Settings};
use lfdpipe_algo::cloning::{window_names, FitConfig, ModelKind, Split, SplitPlan};
use lfdpipe_algo::gbr::GbrParams;
use lfdpipe_algo::nn::Nonlinearity;
use lfdpipe_pipeline::{KindDoc, ParamDecl, ParamDefault as D, ParamType as T};
use lfdpipe_pipeline::{Stage, StageContext, StageError, StageSpec};
use lfdpipe_table::Metrics;
use serde_json::json;

pub struct Bc;

const GBR_ONLY: &[&str] = &["iterations", "max_depth", "min_leaf_size", "subsample", "l2"];
const NN_ONLY: &[&str] = &["hidden", "epochs", "batch_size", "weight_decay"];
const MLP_ONLY: &[&str] = &["activation"];
const LSTM_ONLY: &[&str] = &["bptt"];

#[rustfmt::skip]
const PARAMS: &[ParamDecl] = &[
    ParamDecl::new("model", T::Text, D::Required, "the regressor: \"gbr\" (boosted trees, one ensemble per action element), \"mlp\" or \"lstm\" (along each episode, truncated BPTT)"),
    ParamDecl::new("inputs", T::Texts, D::Value("[\"observation.state\"]"), "frame columns the action is regressed on: observation.state and any float scalar or fixed-size float list column"),
    ParamDecl::new("history", T::Int, D::Value("1"), "T: frames per input window (the current one and T − 1 before it; before an episode's first frame, its first frame repeats)"),
    ParamDecl::new("test_fraction", T::Number, D::Value("0.2"), "share of the episodes held out for testing, in [0, 1) (a seeded shuffle by episode)"),
    ParamDecl::new("validation_fraction", T::Number, D::Value("0.1"), "share of the episodes held out for validation (the learning curve, early stopping), in [0, 1)"),
    ParamDecl::new("split_seed", T::Int, D::Value("0"), "seeds the shuffle of the episodes that test_fraction and validation_fraction cut"),
    ParamDecl::new("train_episodes", T::Ints, D::Unset, "episode indices to train on, instead of the fractions (with it, episodes in no list are \"unused\": predicted, not scored)"),
    ParamDecl::new("validation_episodes", T::Ints, D::Unset, "episode indices to validate on, instead of the fractions"),
    ParamDecl::new("test_episodes", T::Ints, D::Unset, "episode indices to test on, instead of the fractions (without train_episodes, every other episode trains)"),
    ParamDecl::new("early_stopping_patience", T::Int, D::Value("0"), "epochs (gbr: iterations) without a better validation loss before training stops, keeping the best-validation weights; 0: off"),
    ParamDecl::new("seed", T::Int, D::Value("0"), "seeds the initial weights and shuffles (mlp, lstm) or the row subsampling (gbr)"),
    ParamDecl::new("learning_rate", T::Number, D::Described("0.1 (gbr), 0.001 (mlp, lstm)"), "gbr: shrinkage of every tree, in (0, 1]; mlp, lstm: Adam's learning rate"),
    ParamDecl::new("iterations", T::Int, D::Value("100"), "gbr: trees per action element"),
    ParamDecl::new("max_depth", T::Int, D::Value("6"), "gbr: depth of each tree (1: stumps)"),
    ParamDecl::new("min_leaf_size", T::Int, D::Value("20"), "gbr: fewest training rows a leaf may hold"),
    ParamDecl::new("subsample", T::Number, D::Value("1"), "gbr: share of the rows drawn to grow each tree, in (0, 1]"),
    ParamDecl::new("l2", T::Number, D::Value("0"), "gbr: L2 penalty on the leaf weights"),
    ParamDecl::new("hidden", T::Ints, D::Described("[64, 64] (mlp), [64] (lstm)"), "mlp: hidden layer sizes; lstm: LSTM layer sizes"),
    ParamDecl::new("activation", T::Text, D::Value("\"relu\""), "mlp: the hidden layers' nonlinearity, \"relu\" or \"tanh\""),
    ParamDecl::new("epochs", T::Int, D::Value("100"), "mlp, lstm: training epochs (at most; early stopping may end sooner)"),
    ParamDecl::new("batch_size", T::Int, D::Described("64 (mlp), 8 (lstm)"), "mlp: rows per gradient step; lstm: episodes trained side by side"),
    ParamDecl::new("weight_decay", T::Number, D::Value("0"), "mlp, lstm: decoupled weight decay; > 0 trains with AdamW"),
    ParamDecl::new("bptt", T::Int, D::Value("20"), "lstm: steps per chunk of truncated back-propagation through time (the state carries across an episode's chunks)"),
];

#[derive(Debug)]
pub(super) struct BcConfig {
    inputs: Vec<String>,
    settings: Settings,
    /// Every param, with the defaults taken (`bc.params`, model.json's `params`).
    params_json: serde_json::Value,
}

impl BcConfig {
    // One param after another, each a line or two.
    #[allow(clippy::too_many_lines)]
    pub(super) fn from_params(params: &toml::Table) -> Result<Self, StageError> {
        let p = Params::new(params, "bc", PARAMS)?;
        let kind = ModelKind::parse(&p.string("model", None)?)
            .map_err(|e| StageError::new(e.to_string()).with_param("model"))?;
        let foreign: Vec<&str> = match kind {
            ModelKind::Gbr => [NN_ONLY, MLP_ONLY, LSTM_ONLY].concat(),
            ModelKind::Mlp => [GBR_ONLY, LSTM_ONLY].concat(),
            ModelKind::Lstm => [GBR_ONLY, MLP_ONLY].concat(),
        };
        if let Some(name) = foreign.iter().find(|n| p.has(n)) {
            return Err(StageError::new(format!(
                "param `{name}` does not apply to model = \"{}\"; remove it (`lfdpipe kinds bc` says which model takes it)",
                kind.name()
            ))
            .with_param(*name));
        }
        let inputs = p.strings("inputs", &["observation.state"])?;
        if inputs.is_empty() {
            return Err(StageError::new(
                "param `inputs` must name at least one column, e.g. inputs = [\"observation.state\"]",
            )
            .with_param("inputs"));
        }
        if let Some(key) = inputs
            .iter()
            .find(|c| crate::data::bc::NOT_INPUTS.contains(&c.as_str()))
        {
            return Err(StageError::new(format!(
                "param `inputs`: `{key}` is a key or the target, not an input; name observation columns, e.g. inputs = [\"observation.state\"]"
            ))
            .with_param("inputs"));
        }
        if let Some(dup) = inputs.iter().enumerate().find(|(i, c)| inputs[..*i].contains(c)) {
            return Err(StageError::new(format!("param `inputs` names `{}` twice", dup.1)).with_param("inputs"));
        }
        let history = p.usize("history", 1)?;
        if history == 0 {
            return Err(
                StageError::new("param `history` must be at least 1 (1: the current frame only)").with_param("history"),
            );
        }
        let lists = ["train_episodes", "validation_episodes", "test_episodes"];
        let episodes = |name: &str| -> Result<Vec<i64>, StageError> {
            Ok(p.usizes(name, &[])?.into_iter().map(|e| e as i64).collect())
        };
        let split = if lists.iter().any(|n| p.has(n)) {
            if let Some(f) = ["test_fraction", "validation_fraction", "split_seed"]
                .iter()
                .find(|n| p.has(n))
            {
                return Err(StageError::new(format!(
                    "param `{f}` cannot be given with explicit episode lists ({}); use one or the other",
                    lists.join(", ")
                ))
                .with_param(*f));
            }
            SplitPlan::Lists {
                train: p
                    .has("train_episodes")
                    .then(|| episodes("train_episodes"))
                    .transpose()?,
                validation: episodes("validation_episodes")?,
                test: episodes("test_episodes")?,
            }
        } else {
            SplitPlan::Fractions {
                test: p.f64("test_fraction", 0.2)?,
                validation: p.f64("validation_fraction", 0.1)?,
                seed: p.u64("split_seed", 0)?,
            }
        };
        if let SplitPlan::Fractions { test, validation, .. } = split {
            for (name, f) in [("test_fraction", test), ("validation_fraction", validation)] {
                if !(0.0..1.0).contains(&f) {
                    return Err(
                        StageError::new(format!("param `{name}` = {f} must be in [0, 1), e.g. {name} = 0.2"))
                            .with_param(name),
                    );
                }
            }
        }
        let g = GbrParams::default();
        let nn = kind != ModelKind::Gbr;
        let activation = match p.string("activation", Some("relu"))?.as_str() {
            "relu" => Nonlinearity::Relu,
            "tanh" => Nonlinearity::Tanh,
            other => {
                return Err(StageError::new(format!(
                    "param `activation` must be \"relu\" or \"tanh\", got {other:?}"
                ))
                .with_param("activation"))
            }
        };
        let fit = FitConfig {
            kind,
            gbr: GbrParams {
                iterations: p.usize("iterations", g.iterations)?,
                learning_rate: if nn {
                    g.learning_rate
                } else {
                    p.f64("learning_rate", g.learning_rate)?
                },
                max_depth: p.usize("max_depth", g.max_depth)?,
                min_leaf_size: p.usize("min_leaf_size", g.min_leaf_size)?,
                subsample: p.f64("subsample", g.subsample)?,
                l2: p.f64("l2", g.l2)?,
                seed: p.u64("seed", 0)?,
            },
            hidden: p.usizes("hidden", if kind == ModelKind::Lstm { &[64] } else { &[64, 64] })?,
            activation,
            epochs: p.usize("epochs", 100)?,
            batch_size: p.usize("batch_size", if kind == ModelKind::Lstm { 8 } else { 64 })?,
            learning_rate: if nn { p.f64("learning_rate", 1e-3)? } else { 1e-3 },
            weight_decay: p.f64("weight_decay", 0.0)?,
            bptt: p.usize("bptt", 20)?,
            seed: p.u64("seed", 0)?,
            patience: p.usize("early_stopping_patience", 0)?,
        };
        fit.validate().map_err(|e| StageError::new(e.to_string()))?;
        let params_json = params_json(&inputs, history, &split, &fit);
        Ok(BcConfig {
            inputs,
            settings: Settings { fit, history, split },
            params_json,
        })
    }
}

/// Every param of the run, the defaults filled in (only the model's own ones).
fn params_json(inputs: &[String], history: usize, split: &SplitPlan, f: &FitConfig) -> serde_json::Value {
    let mut j = json!({
        "model": f.kind.name(),
        "inputs": inputs,
        "history": history,
        "early_stopping_patience": f.patience,
        "seed": f.seed,
    });
    match split {
        SplitPlan::Fractions { test, validation, seed } => {
            j["test_fraction"] = json!(test);
            j["validation_fraction"] = json!(validation);
            j["split_seed"] = json!(seed);
        }
        SplitPlan::Lists {
            train,
            validation,
            test,
        } => {
            if let Some(t) = train {
                j["train_episodes"] = json!(t);
            }
            j["validation_episodes"] = json!(validation);
            j["test_episodes"] = json!(test);
        }
    }
    match f.kind {
        ModelKind::Gbr => {
            let g = &f.gbr;
            j["learning_rate"] = json!(g.learning_rate);
            j["iterations"] = json!(g.iterations);
            j["max_depth"] = json!(g.max_depth);
            j["min_leaf_size"] = json!(g.min_leaf_size);
            j["subsample"] = json!(g.subsample);
            j["l2"] = json!(g.l2);
        }
        ModelKind::Mlp | ModelKind::Lstm => {
            j["learning_rate"] = json!(f.learning_rate);
            j["hidden"] = json!(f.hidden);
            j["epochs"] = json!(f.epochs);
            j["batch_size"] = json!(f.batch_size);
            j["weight_decay"] = json!(f.weight_decay);
            if f.kind == ModelKind::Mlp {
                j["activation"] = json!(match f.activation {
                    Nonlinearity::Relu => "relu",
                    Nonlinearity::Tanh => "tanh",
                });
            } else {
                j["bptt"] = json!(f.bptt);
            }
        }
    }
    j
}

/// metrics.parquet rows: `method` ("bc"), `model`, `split`, `element` ("all" or the action
/// element's name), `mse`, `mae`, `r2` (null where the target is constant), `frames`.
pub(super) fn write_metrics(
    path: &std::path::Path,
    stage: &str,
    model: &str,
    rows: &[crate::experiments::bc::ScoreRow],
    action_names: &[String],
) -> Result<(), StageError> {
    use lfdpipe_pipeline::StageResultExt;
    let element = |e: &str| -> String {
        e.parse::<usize>()
            .ok()
            .and_then(|j| action_names.get(j).cloned())
            .unwrap_or_else(|| e.to_string())
    };
    Metrics::new()
        .text("method", vec!["bc".into(); rows.len()])
        .text("model", vec![model.to_string(); rows.len()])
        .text("split", rows.iter().map(|r| r.split.clone()).collect())
        .text("element", rows.iter().map(|r| element(&r.element)).collect())
        .float("mse", rows.iter().map(|r| Some(r.score.mse)).collect())
        .float("mae", rows.iter().map(|r| Some(r.score.mae)).collect())
        .float("r2", rows.iter().map(|r| r.score.r2).collect())
        .int("frames", rows.iter().map(|r| r.score.rows as i64).collect())
        .write(path, stage)
        .stage_err()
}

/// model.json: what the model is (format, version, kind), what it was trained on (fps, state
/// and action names, input columns, history, x column names, split), its normalisation, every
/// param, the epoch kept, and the regressor's own header (`network`).
fn model_json(
    c: &BcConfig,
    shape: &crate::experiments::bc::Shape,
    data: &crate::experiments::bc::Frames,
    outcome: &crate::experiments::bc::Outcome,
    x_names: &[String],
) -> serde_json::Value {
    let split_list = |which: Split| -> Vec<i64> {
        data.episodes
            .iter()
            .zip(&outcome.splits)
            .filter(|(_, s)| **s == which)
            .map(|(e, _)| *e)
            .collect()
    };
    json!({
        "format": crate::data::bc::FORMAT,
        "version": crate::data::bc::VERSION,
        "model": c.settings.fit.kind.name(),
        "fps": shape.fps,
        "state_names": shape.state_names,
        "action_names": shape.action_names,
        "inputs": inputs_json(&shape.inputs),
        "history": c.settings.history,
        "x_names": x_names,
        "normalisation": outcome.header["normalisation"],
        "params": c.params_json,
        "split": {
            "train": split_list(Split::Train),
            "validation": split_list(Split::Validation),
            "test": split_list(Split::Test),
            "unused": split_list(Split::Unused),
        },
        "kept_epoch": outcome.kept,
        "network": outcome.header,
    })
}

/// curve.parquet: `method` ("bc"), `model`, `epoch` (the boosting iteration for gbr; from 1),
/// `train_loss`, `validation_loss` (MSE over all rows and action elements; null without
/// validation episodes); file metadata `bc.kept_epoch`.
fn write_curve(
    path: &std::path::Path,
    stage: &str,
    kind: &str,
    outcome: &crate::experiments::bc::Outcome,
) -> Result<(), StageError> {
    use lfdpipe_pipeline::StageResultExt;
    let n = outcome.curve.len();
    Metrics::new()
        .text("method", vec!["bc".into(); n])
        .text("model", vec![kind.into(); n])
        .int("epoch", outcome.curve.iter().map(|p| p.epoch as i64).collect())
        .float("train_loss", outcome.curve.iter().map(|p| Some(p.train_loss)).collect())
        .float(
            "validation_loss",
            outcome.curve.iter().map(|p| p.validation_loss).collect(),
        )
        .meta("bc.kept_epoch", outcome.kept.to_string())
        .write(path, stage)
        .stage_err()
}

impl Stage for Bc {
    fn kind(&self) -> &'static str {
        "bc"
    }
    fn version(&self) -> u32 {
        1
    }
    fn summary(&self) -> &'static str {
        "behaviour cloning on any trajectory dataset (gbr, mlp or lstm on windows of observation columns, split by episode) → model dir, predictions, metrics, learning curve, the feature matrix"
    }
    fn params(&self) -> &'static [ParamDecl] {
        PARAMS
    }
    fn doc(&self) -> KindDoc {
        KindDoc {
            deps: "one trajectory dataset directory (frames.parquet + episodes.parquet, what `lfdpipe ingest --map` writes)",
            outs: "one directory: model.json + weights.safetensors (mlp, lstm) or gbr_<j>.json (gbr), predictions.parquet, metrics.parquet, curve.parquet, features.parquet; `lfdpipe predict` applies it to other datasets",
            other_params: None,
        }
    }

    fn check(&self, spec: &StageSpec) -> Result<(), StageError> {
        BcConfig::from_params(&spec.params)?;
        if spec.outs.len() != 1 {
            return Err("needs exactly one out: the model directory".into());
        }
        if spec.deps.len() != 1 {
            return Err("needs one dep: a trajectory dataset directory (what `lfdpipe ingest --map` writes)".into());
        }
        Ok(())
    }

    fn run(&self, ctx: &StageContext) -> Result<(), StageError> {
        crate::memory::keep_freed_memory();
        let c = BcConfig::from_params(ctx.params)?;
        let s = &c.settings;
        let (shape, data) = crate::data::bc::read(&ctx.deps[0], &c.inputs)?;
        let kind = s.fit.kind.name();
        ctx.progress.message(&format!(
            "bc ({kind}) on {} episodes, {} frames: {} inputs × {} frames of history → {} action elements",
            data.lengths.len(),
            data.y.len() / data.outputs.max(1),
            data.width,
            s.history,
            data.outputs
        ));
        let steps = if s.fit.kind == ModelKind::Gbr {
            s.fit.gbr.iterations
        } else {
            s.fit.epochs
        };
        ctx.progress.set_total(steps as u64);
        let unit = if s.fit.kind == ModelKind::Gbr {
            "iteration"
        } else {
            "epoch"
        };
        let outcome = train(&data, s, &mut |pt| {
            if s.fit.kind != ModelKind::Gbr || pt.epoch % 10 == 0 {
                let val = pt
                    .validation_loss
                    .map(|v| format!(", validation {v:.5}"))
                    .unwrap_or_default();
                ctx.progress
                    .message(&format!("{unit} {}: train MSE {:.5}{val}", pt.epoch, pt.train_loss));
            }
            ctx.progress.advance(1);
        })?;
        let out = &ctx.outs[0];
        let keys: Vec<String> = shape.inputs.iter().flat_map(|i| i.element_keys()).collect();
        let x_names = window_names(&keys, s.history);
        let header = model_json(&c, &shape, &data, &outcome, &x_names);
        crate::data::bc::write_model(out, &header, &outcome.files)?;
        let split: Vec<&str> = outcome.row_split.iter().map(|s| s.name()).collect();
        let meta = vec![
            ("bc.model".to_string(), kind.to_string()),
            ("stage".to_string(), ctx.name.to_string()),
        ];
        crate::data::bc::write_predictions(
            &out.join("predictions.parquet"),
            &split,
            &data,
            &shape.action_names,
            &outcome.predictions,
            &meta,
        )?;
        write_metrics(
            &out.join("metrics.parquet"),
            ctx.name,
            kind,
            &outcome.scores,
            &shape.action_names,
        )?;
        write_curve(&out.join("curve.parquet"), ctx.name, kind, &outcome)?;
        crate::data::bc::write_features(
            &out.join("features.parquet"),
            &split,
            &data,
            &outcome.x,
            &x_names,
            &shape.action_names,
            &c.params_json.to_string(),
        )?;
        Ok(())
    }
}
