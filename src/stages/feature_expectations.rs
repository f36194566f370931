//! `kind = "feature-expectations"`: the empirical feature expectations (thesis eq 2.7) of the
//! successful and the failed demonstrations, and their initial-state distributions. Deps: the
//! trajectory tables (frames.parquet, episodes.parquet: the label splits them) and an MDP's
//! tables (the `mdp` stage's out directory: its bins map the frames to state and action
//! indices). Writes expectations.parquet and initial.parquet into the one out directory.

use super::mdp::trajectories;
use super::params::{Params, SetByParam};
use crate::data::tabular::mdp_from_inputs;
use crate::experiments::social_split::test_episodes;
use lfdpipe_algo::mdp::{empirical_feature_expectations, initial_distribution, Mdp};
use lfdpipe_pipeline::{KindDoc, ParamDecl, ParamDefault as D, ParamType as T, StageResultExt};
use lfdpipe_pipeline::{Stage, StageContext, StageError, StageSpec};
use lfdpipe_table::{read_episodes, Frames, Label};
use lfdpipe_table::{write_expectations, write_initial, write_steps, ChainSettings, Expectation, Step};

pub struct FeatureExpectations;

/// (state, action) index pairs of one demonstration.
type Trajectory = Vec<(usize, usize)>;

#[rustfmt::skip]
const PARAMS: &[ParamDecl] = &[
    ParamDecl::new("discount", T::Number, D::Value("1"), "the discount γ of the expectations (thesis eq 2.7); 1 is undiscounted. The irl stage that reads them must plan with the same (its default is also 1)"),
    ParamDecl::new("test_fraction", T::Number, D::Value("0"), "share of the labelled episodes held out (seeded by `split_seed`): their expectations and initial distribution are written as `success-test`/`failure-test`, and the irl stage scores its policy on them; 0 holds out none"),
    ParamDecl::new("split_seed", T::Int, D::Value("0"), "seeds which episodes `test_fraction` holds out"),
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
    discount_set: SetByParam,
    horizon_set: SetByParam,
    test_fraction: f64,
    split_seed: u64,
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
        let test_fraction = p.f64("test_fraction", 0.0)?;
        if !(0.0..1.0).contains(&test_fraction) {
            return Err(StageError::new(format!(
                "param `test_fraction` of the feature-expectations stage must be in [0, 1), e.g. test_fraction = 0.2; it is {test_fraction}"
            ))
            .with_param("test_fraction"));
        }
        Ok(FeatureExpectationsConfig {
            test_fraction,
            split_seed: p.u64("split_seed", 0)?,
            discount,
            horizon: p.usize("horizon", DEFAULT_HORIZON)?,
            discount_set: SetByParam(p.has("discount")),
            horizon_set: SetByParam(p.has("horizon")),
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
            horizon_from: from("horizon", self.horizon_set.0),
            discount_from: from("discount", self.discount_set.0),
        }
    }
}

/// Expectations, initial distributions (s, p, group) and demonstration counts per group.
type OfGroups = (
    Vec<Expectation>,
    Vec<(usize, f64, String)>,
    serde_json::Map<String, serde_json::Value>,
);

/// The empirical expectations and initial distribution of each group of demonstrations.
fn expectations_of(groups: &[(String, Vec<Trajectory>)], mdp: &Mdp, discount: f64) -> Result<OfGroups, StageError> {
    let mut sets = Vec::new();
    let mut initial = Vec::new();
    let mut counts = serde_json::Map::new();
    for (group, ts) in groups {
        counts.insert(group.clone(), ts.len().into());
        sets.push(Expectation {
            dataset: group.clone(),
            kind: "empirical".into(),
            values: empirical_feature_expectations(mdp, ts, discount).stage_err()?,
        });
        let p0 = initial_distribution(mdp.n_states(), ts).stage_err()?;
        initial.extend(
            p0.iter()
                .enumerate()
                .filter(|(_, p)| **p > 0.0)
                .map(|(s, p)| (s, *p, group.clone())),
        );
    }
    Ok((sets, initial, counts))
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
            outs: "one directory: expectations.parquet and initial.parquet (per label, and per held-out label with `test_fraction`), steps.parquet (every demonstration step as state and action indices, with its split)",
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
        let (states, actions) = crate::data::tabular::discretizers(&info)?;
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
        let labelled: Vec<&lfdpipe_table::Episode> = episodes
            .iter()
            .filter(|e| matches!(e.label, Label::Success | Label::Failure))
            .collect();
        let held_out = if config.test_fraction > 0.0 {
            test_episodes(labelled.len(), config.test_fraction, config.split_seed)?
        } else {
            vec![false; labelled.len()]
        };
        // Trajectories per (label, split) (a frame hole splits one; the pieces keep their
        // episode), and every step for the irl stage's evaluation.
        let mut groups: Vec<(String, Vec<Trajectory>)> = Vec::new();
        let mut steps = Vec::new();
        for (e, &test) in labelled.iter().zip(&held_out) {
            let from = e.dataset_from_index as usize;
            let to = (e.dataset_to_index as usize).min(frames.len());
            if from >= to {
                continue;
            }
            let mut ts = trajectories(&frames, from..to, &states, &actions).in_file(frames_path)?;
            if horizon > 0 {
                ts.iter_mut().for_each(|t| t.truncate(horizon));
            }
            let split = if test { "test" } else { "train" };
            for traj in &ts {
                steps.extend(traj.iter().enumerate().map(|(t, &(s, a))| Step {
                    split: split.into(),
                    dataset: e.label.as_str().into(),
                    episode_index: e.episode_index,
                    t,
                    s,
                    a,
                }));
            }
            let group = if test {
                format!("{}-test", e.label.as_str())
            } else {
                e.label.as_str().to_string()
            };
            match groups.iter_mut().find(|(g, _)| *g == group) {
                Some((_, v)) => v.extend(ts),
                None => groups.push((group, ts)),
            }
        }
        groups.sort_by(|a, b| a.0.cmp(&b.0).reverse());
        let (sets, initial, counts) = expectations_of(&groups, &mdp, discount)?;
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
        write_steps(&out.join("steps.parquet"), &steps).stage_err()?;
        Ok(())
    }
}
