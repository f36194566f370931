//! `kind = "gbr"`: the GBR baseline of thesis Table 5.1 on a social task. Dep: one ingested
//! frames directory whose frames carry `observation.people` (what `ingest --map` makes of a
//! `synth social-group|social-follow` recording). Writes into the one out directory:
//! model_v.json and model_w.json (forust's own format, one booster per output),
//! predictions.parquet (split, episode_index, frame_index, v, w, v_pred, w_pred),
//! metrics.parquet (task, method, split, mse, mse_v, mse_w: GBR and the hard-coded controller,
//! train and test) and gbr_features.parquet (the exact matrix fitted and scored, with every
//! param as JSON in the file metadata `gbr.params`).

use super::params::Params;
use crate::experiments::social_gbr::{self, GbrSettings};
use lfdpipe_algo::gbr::GbrParams;
use lfdpipe_algo::social::HardCoded;
use lfdpipe_algo::social::{GBR_PEOPLE, GBR_STEPS};
use lfdpipe_pipeline::{KindDoc, ParamDecl, ParamDefault as D, ParamType as T, StageResultExt};
use lfdpipe_pipeline::{Stage, StageContext, StageError, StageSpec};
use lfdpipe_table::Metrics;

pub struct Gbr;

#[rustfmt::skip]
const PARAMS: &[ParamDecl] = &[
    ParamDecl::new("task", T::Text, D::Required, "the task's name, written into the metrics (e.g. \"group\")"),
    ParamDecl::new("k", T::Int, D::Value("4"), "K: the closest people per step in the eq 5.1 vector, at least 1"),
    ParamDecl::new("t", T::Int, D::Value("5"), "T: the steps stacked into one row, at least 1"),
    ParamDecl::new("test_fraction", T::Number, D::Value("0.2"), "share of the episodes held out for testing, in (0, 1)"),
    ParamDecl::new("split_seed", T::Int, D::Value("0"), "seeds the split by episode (the dbsoc stage's param: the same value gives the same split)"),
    ParamDecl::new("iterations", T::Int, D::Value("100"), "trees per output"),
    ParamDecl::new("learning_rate", T::Number, D::Value("0.1"), "shrinkage of every tree's leaf weights, in (0, 1]"),
    ParamDecl::new("max_depth", T::Int, D::Value("6"), "depth of each tree (1: stumps)"),
    ParamDecl::new("min_leaf_size", T::Int, D::Value("20"), "fewest training rows a leaf may hold"),
    ParamDecl::new("subsample", T::Number, D::Value("1"), "share of the rows drawn (without replacement) to grow each tree, in (0, 1]"),
    ParamDecl::new("l2", T::Number, D::Value("0"), "L2 penalty on the leaf weights"),
    ParamDecl::new("seed", T::Int, D::Value("0"), "seeds the row subsampling"),
];

#[derive(Debug)]
pub(super) struct GbrConfig {
    task: String,
    settings: GbrSettings,
}

impl GbrConfig {
    /// The thesis' representation (K = 4 people, T = 5 steps; eq 5.1 as `algo::social::vector`
    /// builds it) and split (80/20); the boosting defaults of [`GbrParams::default`].
    pub(super) fn from_params(params: &toml::Table) -> Result<Self, StageError> {
        let p = Params::new(params, "gbr", PARAMS)?;
        let d = GbrParams::default();
        let task = p.string("task", None)?;
        let s = GbrSettings {
            k: p.usize("k", GBR_PEOPLE)?,
            t: p.usize("t", GBR_STEPS)?,
            params: GbrParams {
                iterations: p.usize("iterations", d.iterations)?,
                learning_rate: p.f64("learning_rate", d.learning_rate)?,
                max_depth: p.usize("max_depth", d.max_depth)?,
                min_leaf_size: p.usize("min_leaf_size", d.min_leaf_size)?,
                subsample: p.f64("subsample", d.subsample)?,
                l2: p.f64("l2", d.l2)?,
                seed: p.u64("seed", d.seed)?,
            },
            test_fraction: p.f64("test_fraction", 0.2)?,
            split_seed: p.u64("split_seed", 0)?,
            hard_coded: HardCoded::default(),
        };
        if s.k == 0 || s.t == 0 {
            return Err(
                "params `k` (people per step) and `t` (stacked steps) of the gbr stage must be at least 1".into(),
            );
        }
        if !(s.test_fraction > 0.0 && s.test_fraction < 1.0) {
            return Err("param `test_fraction` of the gbr stage must be in (0, 1), e.g. test_fraction = 0.2".into());
        }
        s.params.validate().stage_err()?;
        Ok(GbrConfig { task, settings: s })
    }
}

/// Every setting, as stored with the features (and read by the peer checks).
fn params_json(task: &str, s: &GbrSettings) -> String {
    let p = &s.params;
    serde_json::json!({
        "task": task,
        "k": s.k,
        "t": s.t,
        "test_fraction": s.test_fraction,
        "split_seed": s.split_seed,
        "iterations": p.iterations,
        "learning_rate": p.learning_rate,
        "max_depth": p.max_depth,
        "min_leaf_size": p.min_leaf_size,
        "subsample": p.subsample,
        "l2": p.l2,
        "seed": p.seed,
    })
    .to_string()
}

impl Stage for Gbr {
    fn kind(&self) -> &'static str {
        "gbr"
    }
    fn version(&self) -> u32 {
        1
    }
    fn summary(&self) -> &'static str {
        "GBR baseline on a social task (eq 5.1 vectors, forust-ml, 80/20 split by episode) → models, predictions, metrics with the hard-coded controller, the feature matrix"
    }

    fn params(&self) -> &'static [ParamDecl] {
        PARAMS
    }
    fn doc(&self) -> KindDoc {
        KindDoc {
            deps: "one ingested social dataset directory: frames.parquet with an `observation.people` column and a 2-element action (v, ω)",
            outs: "one directory: model_v.json, model_w.json, predictions.parquet, metrics.parquet (GBR and the hard-coded controller, train and test), gbr_features.parquet",
            other_params: None,
        }
    }

    fn check(&self, spec: &StageSpec) -> Result<(), StageError> {
        GbrConfig::from_params(&spec.params)?;
        if spec.outs.len() != 1 {
            return Err("needs exactly one out: the model directory".into());
        }
        if spec.deps.len() != 1 {
            return Err(
                "needs one dep: an ingested social dataset directory (frames with `observation.people`)".into(),
            );
        }
        Ok(())
    }

    fn run(&self, ctx: &StageContext) -> Result<(), StageError> {
        let GbrConfig { task, settings: s } = GbrConfig::from_params(ctx.params)?;
        let episodes = crate::data::social::read(&ctx.deps[0])?;
        ctx.progress.message(&format!(
            "GBR on {} episodes ({} × {} features, {} trees per output)",
            episodes.len(),
            s.k * 6,
            s.t,
            s.params.iterations
        ));
        let outcome = social_gbr::run(&episodes, &s, params_json(&task, &s))?;
        let out = &ctx.outs[0];
        std::fs::create_dir_all(out).in_file(out)?;
        for (name, model) in [("model_v.json", &outcome.v), ("model_w.json", &outcome.w)] {
            let path = out.join(name);
            lfdpipe_fsx::write_atomic(&path, model.to_json().stage_err()?.as_bytes()).in_file(&path)?;
        }
        outcome
            .predictions
            .write(&out.join("predictions.parquet"), "gbr")
            .stage_err()?;
        outcome.features.write(&out.join("gbr_features.parquet")).stage_err()?;
        let rows = &outcome.scores;
        Metrics::new()
            .text("task", vec![task.clone(); rows.len()])
            .text("method", rows.iter().map(|r| r.method.to_string()).collect())
            .text("split", rows.iter().map(|r| r.split.to_string()).collect())
            .float("mse", rows.iter().map(|r| Some(r.mse)).collect())
            .float("mse_v", rows.iter().map(|r| Some(r.mse_v)).collect())
            .float("mse_w", rows.iter().map(|r| Some(r.mse_w)).collect())
            .meta("gbr.params", params_json(&task, &s))
            .write(&out.join("metrics.parquet"), ctx.name)
            .stage_err()?;
        Ok(())
    }
}
