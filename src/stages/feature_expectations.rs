//! `kind = "feature-expectations"`: the empirical feature expectations (thesis eq 2.7) of the
//! successful and the failed demonstrations, and their initial-state distributions. Deps: the
//! trajectory tables (frames.parquet, episodes.parquet: the label splits them) and an MDP's
//! tables (the `mdp` stage's out directory: its bins map the frames to state and action
//! indices). Writes expectations.parquet and initial.parquet into the one out directory.

use super::mdp::trajectories;
use super::params::Params;
use super::tabular::mdp_from_inputs;
use lfdpipe_algo::estimate::Discretizer;
use lfdpipe_algo::mdp::{empirical_feature_expectations, initial_distribution};
use lfdpipe_pipeline::{Stage, StageContext, StageError, StageSpec};
use lfdpipe_table::mdp::{write_expectations, write_initial, Expectation, MdpInfo};
use lfdpipe_table::{read_episodes, Frames, Label};

pub struct FeatureExpectations;

/// (state, action) index pairs of one demonstration.
type Trajectory = Vec<(usize, usize)>;

const KNOWN: &[&str] = &["discount", "horizon"];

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
    Ok((Discretizer::new(states)?, Discretizer::new(actions)?))
}

impl Stage for FeatureExpectations {
    fn kind(&self) -> &'static str {
        "feature-expectations"
    }
    fn version(&self) -> u32 {
        1
    }
    fn summary(&self) -> &'static str {
        "empirical feature expectations and initial-state distributions of the success and failure demonstrations (frames + episodes + an mdp's tables)"
    }

    fn check(&self, spec: &StageSpec) -> Result<(), String> {
        let p = Params::new(&spec.params, "feature-expectations", KNOWN)?;
        p.f64("discount", 1.0)?;
        p.usize("horizon", 0)?;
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
        let p = Params::new(ctx.params, "feature-expectations", KNOWN)?;
        let discount = p.f64("discount", 1.0)?;
        let horizon = p.usize("horizon", 0)?;
        let (info, mdp) = mdp_from_inputs(ctx.inputs)?;
        let find = |name: &str| {
            ctx.inputs
                .iter()
                .find(|f| f.file_name().is_some_and(|n| n == name))
                .ok_or_else(|| format!("no {name} among the deps (add the trajectory tables' directory)"))
        };
        let frames_path = find("frames.parquet")?;
        let frames = Frames::read(frames_path).map_err(|e| e.to_string())?;
        let episodes = read_episodes(find("episodes.parquet")?).map_err(|e| e.to_string())?;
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
            let mut ts = trajectories(&frames, from..to, &states, &actions)
                .map_err(|err| format!("{}: {err}", frames_path.display()))?;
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
                values: empirical_feature_expectations(&mdp, ts, discount)?,
            });
            let p0 = initial_distribution(info.n_states, ts)?;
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
        std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
        write_expectations(
            &out.join("expectations.parquet"),
            &info.feature_names,
            discount,
            &sets,
            counts.into(),
        )
        .map_err(|e| e.to_string())?;
        write_initial(&out.join("initial.parquet"), &initial).map_err(|e| e.to_string())?;
        Ok(())
    }
}
