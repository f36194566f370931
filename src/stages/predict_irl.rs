//! `predict` with an IRL policy (an `irl` stage's out: policy.parquet and mdp.json, the MDP's
//! description with its bins): every frame of a dataset binned as the MDP bins it, with the
//! policy's probability of each action there. Writes predictions.parquet (method, episode_index,
//! frame_index, t, s, a, action_pred — the most probable action —, p_action, log_p and one
//! `p_<action>` column per action) and metrics.parquet (frames, mean ln π_t(a | s) per frame
//! next to a uniform policy's, and how often the most probable action is the one taken).

use crate::data::tabular::discretizers;
use crate::experiments::irl_predict::{predict, Policy};
use lfdpipe_pipeline::{StageError, StageResultExt};
use lfdpipe_table::{read_policy, Dataset, MdpInfo, Metrics};
use std::path::{Path, PathBuf};

/// The MDP's description the irl stage writes beside its policy.
pub const MDP_JSON: &str = "mdp.json";

/// Whether `dir` is an irl stage's out.
pub fn is_irl_dir(dir: &Path) -> bool {
    dir.join("policy.parquet").is_file() && dir.join(MDP_JSON).is_file()
}

/// What an IRL prediction run did.
#[derive(Debug)]
pub struct IrlSummary {
    pub frames: usize,
    pub episodes: usize,
    pub horizon: usize,
    pub mean_log_likelihood: Option<f64>,
    pub uniform_log_likelihood: f64,
    pub accuracy: f64,
    /// Frames whose action the policy gives probability 0.
    pub impossible: usize,
    pub out: PathBuf,
}

fn refused(e: impl std::fmt::Display) -> StageError {
    StageError::new(e.to_string()).refusal()
}

pub fn predict_irl(model_dir: &Path, dataset: &Path, out: &Path, stage: &str) -> Result<IrlSummary, StageError> {
    let mdp_path = model_dir.join(MDP_JSON);
    let text = std::fs::read_to_string(&mdp_path).in_file(&mdp_path)?;
    let info: MdpInfo = serde_json::from_str(&text).map_err(|e| refused(format!("{}: {e}", mdp_path.display())))?;
    let (horizon, rows) = read_policy(&model_dir.join("policy.parquet")).stage_err()?;
    let policy = Policy::from_rows(horizon, info.n_states, info.n_actions, &rows).map_err(refused)?;
    let (states, actions) = discretizers(&info)?;
    let ds = Dataset::open(dataset).stage_err().map_err(StageError::refusal)?;
    let f = &ds.frames;
    if f.state_names.len() != states.edges().len() || f.action_names.len() != actions.edges().len() {
        return Err(refused(format!(
            "{} does not fit the policy in {}: its frames have {} state and {} action element(s), the MDP bins {} and {}",
            dataset.display(),
            model_dir.display(),
            f.state_names.len(),
            f.action_names.len(),
            states.edges().len(),
            actions.edges().len()
        )));
    }
    let preds = predict(f, &states, &actions, &policy).map_err(|e| refused(format!("{}: {e}", dataset.display())))?;
    let n = preds.len();
    // The method that learned the policy (weights.parquet says), for the tables' `method`.
    let method = lfdpipe_table::read_parquet(&model_dir.join("weights.parquet"))
        .ok()
        .and_then(|t| t.metadata.get("method").map(|m| m.trim_matches('"').to_string()))
        .unwrap_or_else(|| "irl".into());
    let p_action: Vec<f64> = preds.iter().map(|p| p.probabilities[p.a]).collect();
    let mut table = Metrics::new()
        .text("method", vec![method.clone(); n])
        .int("episode_index", preds.iter().map(|p| p.episode_index).collect())
        .int("frame_index", preds.iter().map(|p| p.frame_index).collect())
        .int("t", preds.iter().map(|p| p.t as i64).collect())
        .int("s", preds.iter().map(|p| p.s as i64).collect())
        .int("a", preds.iter().map(|p| p.a as i64).collect())
        .int("action_pred", preds.iter().map(|p| p.argmax() as i64).collect())
        .float("p_action", p_action.iter().map(|&p| Some(p)).collect())
        .float("log_p", p_action.iter().map(|&p| (p > 0.0).then(|| p.ln())).collect());
    for a in 0..info.n_actions {
        let name = info.action_names.get(a).cloned().unwrap_or_else(|| format!("a{a}"));
        table = table.float(
            &format!("p_{name}"),
            preds.iter().map(|p| Some(p.probabilities[a])).collect(),
        );
    }
    std::fs::create_dir_all(out).in_file(out)?;
    table.write(&out.join("predictions.parquet"), stage).stage_err()?;
    let possible: Vec<f64> = p_action.iter().filter(|&&p| p > 0.0).map(|p| p.ln()).collect();
    let mean = (!possible.is_empty()).then(|| possible.iter().sum::<f64>() / possible.len() as f64);
    let accuracy = preds.iter().filter(|p| p.argmax() == p.a).count() as f64 / n.max(1) as f64;
    let uniform = -(info.n_actions as f64).ln();
    Metrics::new()
        .text("method", vec![method])
        .int("frames", vec![n as i64])
        .int("episodes", vec![ds.episodes.len() as i64])
        .float("log_likelihood", vec![mean])
        .float("uniform_log_likelihood", vec![Some(uniform)])
        .float("accuracy", vec![Some(accuracy)])
        .int("impossible_frames", vec![(n - possible.len()) as i64])
        .write(&out.join("metrics.parquet"), stage)
        .stage_err()?;
    Ok(IrlSummary {
        frames: n,
        episodes: ds.episodes.len(),
        horizon,
        mean_log_likelihood: mean,
        uniform_log_likelihood: uniform,
        accuracy,
        impossible: n - possible.len(),
        out: out.to_path_buf(),
    })
}
