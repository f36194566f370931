//! Shared by the tabular stages (demos, mdp, feature-expectations, irl): worlds by name, and
//! the MDP tables found among a stage's inputs by their table kind.

use lfdpipe_algo::estimate::Discretizer;
use lfdpipe_algo::mdp::{Features, Mdp, Transition};
use lfdpipe_pipeline::StageError;
use lfdpipe_pipeline::StageResultExt;
use lfdpipe_sim::tabular::{Scenario, TabularWorld};
use lfdpipe_sim::{factory, gridworld};
use lfdpipe_table::{read_features, read_transitions, MdpInfo};
use std::path::{Path, PathBuf};

pub const WORLDS: &str = "irlf-gridworld, factory";

pub fn world(name: &str) -> Result<TabularWorld, String> {
    match name {
        "irlf-gridworld" => Ok(gridworld::world()),
        "factory" => Ok(factory::world()),
        other => Err(format!("param `world` = \"{other}\": the tabular worlds are {WORLDS}")),
    }
}

pub fn scenario(world: &str, name: &str) -> Result<Scenario, String> {
    match world {
        "factory" if name == "factory" => Ok(factory::scenario()),
        "factory" => Err(format!(
            "scenario `{name}`: the factory world has the one scenario `factory`"
        )),
        _ => gridworld::scenario(name).map_err(|e| e.to_string()),
    }
}

/// The `lfdpipe.table` kind of a Parquet file, if it has one.
pub fn table_kind(path: &Path) -> Option<String> {
    let file = std::fs::File::open(path).ok()?;
    let reader = parquet::file::serialized_reader::SerializedFileReader::new(file).ok()?;
    use parquet::file::reader::FileReader;
    let kv = reader.metadata().file_metadata().key_value_metadata()?.clone();
    kv.into_iter()
        .find(|k| k.key == "lfdpipe.table")
        .and_then(|k| k.value)
        .map(|v| v.trim_matches('"').to_string())
}

/// The inputs that are tables of `kind`.
pub fn inputs_of_kind(inputs: &[PathBuf], kind: &str) -> Vec<PathBuf> {
    inputs
        .iter()
        .filter(|p| p.extension().is_some_and(|e| e == "parquet") && table_kind(p).as_deref() == Some(kind))
        .cloned()
        .collect()
}

/// Exactly one input table of `kind`, or an error saying which stage output to add to deps.
pub fn one_input(inputs: &[PathBuf], kind: &str, hint: &str) -> Result<PathBuf, String> {
    let found = inputs_of_kind(inputs, kind);
    match found.as_slice() {
        [one] => Ok(one.clone()),
        [] => Err(format!("no `{kind}` table among the deps; {hint}")),
        many => Err(format!(
            "{} `{kind}` tables among the deps ({}); keep one",
            many.len(),
            many.iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )),
    }
}

/// The MDP of the transitions and features tables among `inputs`.
pub fn mdp_from_inputs(inputs: &[PathBuf]) -> Result<(MdpInfo, Mdp), StageError> {
    let hint = "add the out directory of an `mdp` stage (or your own transitions and features tables) to deps";
    let t = one_input(inputs, "transitions", hint)?;
    let f = one_input(inputs, "features", hint)?;
    let (mut info, rows) = read_transitions(&t).stage_err()?;
    let feats = read_features(&f).stage_err()?;
    if info.n_features == 0 {
        // Tables written by other tools: the features table says how many there are.
        info.n_features = feats.iter().map(|r| r.2 + 1).max().unwrap_or(0);
        info.feature_names = (0..info.n_features).map(|k| format!("f{k}")).collect();
    }
    let per_pair = feats.iter().any(|r| r.1.is_some());
    let n_rows = if per_pair {
        info.n_states * info.n_actions
    } else {
        info.n_states
    };
    let mut sparse: Vec<Vec<(u32, f64)>> = vec![Vec::new(); n_rows];
    for &(s, a, k, v) in &feats {
        if s >= info.n_states || k >= info.n_features || a.is_some_and(|a| a >= info.n_actions) {
            return Err(format!(
                "{}: feature row (s {s}, a {a:?}, k {k}) is outside the MDP's {} states, {} actions, {} features",
                f.display(),
                info.n_states,
                info.n_actions,
                info.n_features
            )
            .into());
        }
        let row = match a {
            Some(a) if per_pair => s * info.n_actions + a,
            None if per_pair => {
                return Err(format!(
                    "{}: mixes state features (a null) and state-action features",
                    f.display()
                )
                .into())
            }
            _ => s,
        };
        sparse[row].push((k as u32, v));
    }
    let features = if per_pair {
        Features::StateActionSparse {
            k: info.n_features,
            rows: sparse,
        }
    } else {
        Features::StateSparse {
            k: info.n_features,
            rows: sparse,
        }
    };
    let transitions = rows.iter().map(|&(s, a, next, p)| Transition { s, a, next, p });
    let mdp = Mdp::new(info.n_states, info.n_actions, transitions, features).in_file(&t)?;
    Ok((info, mdp))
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
