//! `kind = "feature-expectations"`: the empirical feature expectations (thesis eq 2.7) of the
//! successful and the failed demonstrations, and their initial-state distributions. Deps: the
//! trajectory tables (frames.parquet, episodes.parquet: the label splits them) and an MDP's
//! tables (the `mdp` stage's out directory: its bins map the frames to state and action
//! indices). Writes expectations.parquet and initial.parquet into the one out directory.

use super::mdp::trajectories;
use super::params::Params;
use crate::data::tabular::mdp_from_inputs;
use lfdpipe_algo::estimate::Discretizer;
use lfdpipe_algo::mdp::{empirical_feature_expectations, initial_distribution};
use lfdpipe_pipeline::{KindDoc, ParamDecl, ParamDefault as D, ParamType as T, StageResultExt};
use lfdpipe_pipeline::{Stage, StageContext, StageError, StageSpec};
use lfdpipe_table::{read_episodes, Frames, Label};
use lfdpipe_table::{write_expectations, write_initial, ChainSettings, Expectation, MdpInfo};

pub struct FeatureExpectations;

/// (state, action) index pairs of one demonstration.
type Trajectory = Vec<(usize, usize)>;

#[rustfmt::skip]
const PARAMS: &[ParamDecl] = &[
    ParamDecl::new("discount", T::Number, D::Value("1"), "the discount γ of the expectations (thesis eq 2.7); 1 is undiscounted. The irl stage that reads them must plan with the same (its default is also 1)"),
    ParamDecl::new("horizon", T::Int, D::Value("15"), "sum each demonstration's first this many steps; 0 keeps them whole. The irl stage that reads them must plan over the same horizon (its default is also 15)"),
];

/// The irl stage's defaults, so that the chain agrees when neither stage sets them.
const DEFAULT_HORIZON: usize = 15;
const DEFAULT_DISCOUNT: f64 = 1.0;

#[derive(Debug)]
pub(super) struct FeatureExpectationsConfig {
    discount: f64,
    horizon: usize,
    /// Whether each was set by a param (else the default).
    discount_set: bool,
    horizon_set: bool,
}

impl FeatureExpectationsConfig {
    pub(super) fn from_params(params: &toml::Table) -> Result<Self, StageError> {
        let p = Params::new(params, "feature-expectations", PARAMS)?;
        let discount = p.f64("discount", DEFAULT_DISCOUNT)?;
        if !(0.0..=1.0).contains(&discount) {
            return Err(StageError::new(format!(
                "param `discount` of the feature-expectations stage must be in [0, 1], e.g. discount = 0.9; it is {discount}"
            ))
            .with_param("discount"));
        }
        Ok(FeatureExpectationsConfig {
            discount,
            horizon: p.usize("horizon", DEFAULT_HORIZON)?,
            discount_set: p.has("discount"),
            horizon_set: p.has("horizon"),
        })
    }

    /// The settings as written with the expectations, each with where it was set.
    fn chain(&self, stage: &str) -> ChainSettings {
        let from = |name: &str, set: bool| {
            if set {
                format!("param `{name}` of stage `{stage}`")
            } else {
                format!("the default of stage `{stage}` (kind feature-expectations)")
            }
        };
        ChainSettings {
            horizon: self.horizon,
            discount: self.discount,
            horizon_from: from("horizon", self.horizon_set),
            discount_from: from("discount", self.discount_set),
        }
    }
}

/// Integer-valued variables with `n` values: edges between them.
fn integer_bins(n: usize) -> Vec<f64> {
    (1..n).map(|v| v as f64 - 0.5).collect()
}

/// The discretizers of an MDP: its own bins, or integer bins over its state variables and
/// action indices (MDPs of worlds).
pub fn discretizers(info: &MdpInfo) -> Result<(Discretizer, Discretizer), String> {
    let states = match &info.state_edges {
        Some(e) => e.clone(),
        None => info.state_vars.iter().map(|(_, n)| integer_bins(*n)).collect(),
    };
    let actions = match &info.action_edges {
        Some(e) => e.clone(),
        None => vec![integer_bins(info.n_actions)],
    };
    Ok((
        Discretizer::new(states).map_err(|e| e.to_string())?,
        Discretizer::new(actions).map_err(|e| e.to_string())?,
    ))
}

impl Stage for FeatureExpectations {
    fn kind(&self) -> &'static str {
        "feature-expectations"
    }
    fn version(&self) -> u32 {
        // 2: defaults changed (one horizon and discount for the chain; irl runs to convergence).
        2
    }
    fn summary(&self) -> &'static str {
        "empirical feature expectations and initial-state distributions of the success and failure demonstrations (frames + episodes + an mdp's tables)"
    }

    fn params(&self) -> &'static [ParamDecl] {
        PARAMS
    }
    fn doc(&self) -> KindDoc {
        KindDoc {
            deps: "the trajectory tables (frames.parquet, episodes.parquet: the label splits them) and an mdp stage's out directory (its bins map frames to states and actions)",
            outs: "one directory: expectations.parquet and initial.parquet (per label)",
            other_params: None,
        }
    }

    fn check(&self, spec: &StageSpec) -> Result<(), StageError> {
        FeatureExpectationsConfig::from_params(&spec.params)?;
        if spec.outs.len() != 1 {
            return Err("needs exactly one out: the directory for expectations.parquet and initial.parquet".into());
        }
        if spec.deps.len() < 2 {
            return Err(
                "needs deps: the trajectory tables (frames.parquet, episodes.parquet) and an mdp stage's out directory"
                    .into(),
            );
        }
        Ok(())
    }

    fn run(&self, ctx: &StageContext) -> Result<(), StageError> {
        let config = FeatureExpectationsConfig::from_params(ctx.params)?;
        let (discount, horizon) = (config.discount, config.horizon);
        let (info, mdp) = mdp_from_inputs(ctx.inputs)?;
        let find = |name: &str| {
            ctx.inputs
                .iter()
                .find(|f| f.file_name().is_some_and(|n| n == name))
                .ok_or_else(|| format!("no {name} among the deps (add the trajectory tables' directory)"))
        };
        let frames_path = find("frames.parquet")?;
        let frames = Frames::read(frames_path).stage_err()?;
        let episodes = read_episodes(find("episodes.parquet")?).stage_err()?;
        let (states, actions) = discretizers(&info)?;
        if states.size() != info.n_states || actions.size() != info.n_actions {
            return Err(format!(
                "the MDP's bins give {} states × {} actions but it has {} × {}",
                states.size(),
                actions.size(),
                info.n_states,
                info.n_actions
            )
            .into());
        }
        // Trajectories per episode (a frame hole splits one; the pieces keep their episode).
        let mut by_label: Vec<(Label, Vec<Trajectory>)> =
            vec![(Label::Success, Vec::new()), (Label::Failure, Vec::new())];
        for e in &episodes {
            let from = e.dataset_from_index as usize;
            let to = (e.dataset_to_index as usize).min(frames.len());
            if from >= to {
                continue;
            }
            let mut ts = trajectories(&frames, from..to, &states, &actions).in_file(frames_path)?;
            if horizon > 0 {
                ts.iter_mut().for_each(|t| t.truncate(horizon));
            }
            if let Some((_, v)) = by_label.iter_mut().find(|(l, _)| *l == e.label) {
                v.extend(ts);
            }
        }
        let mut sets = Vec::new();
        let mut initial = Vec::new();
        let mut counts = serde_json::Map::new();
        for (label, ts) in &by_label {
            counts.insert(label.as_str().into(), ts.len().into());
            if ts.is_empty() {
                continue;
            }
            sets.push(Expectation {
                dataset: label.as_str().into(),
                kind: "empirical".into(),
                values: empirical_feature_expectations(&mdp, ts, discount).stage_err()?,
            });
            let p0 = initial_distribution(info.n_states, ts).stage_err()?;
            initial.extend(
                p0.iter()
                    .enumerate()
                    .filter(|(_, p)| **p > 0.0)
                    .map(|(s, p)| (s, *p, label.as_str().to_string())),
            );
        }
        if sets.is_empty() {
            return Err(
                "no episode is labelled success or failure; label them at ingest ([episode] label in the map)".into(),
            );
        }
        let out = &ctx.outs[0];
        std::fs::create_dir_all(out).in_file(out)?;
        write_expectations(
            &out.join("expectations.parquet"),
            &info.feature_names,
            &config.chain(ctx.name),
            &sets,
            counts.into(),
        )
        .stage_err()?;
        write_initial(&out.join("initial.parquet"), &initial).stage_err()?;
        Ok(())
    }
}
