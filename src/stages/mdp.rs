//! `kind = "mdp"`: a tabular MDP as tables (transitions.parquet, features.parquet,
//! initial.parquet) in the one out directory — from a world's model (param `world`), or
//! estimated from trajectory tables (deps: frames.parquet; params `state_edges`,
//! `action_edges`): states and actions binned per element, transitions from the counts of
//! observed steps (a pair never seen keeps its state; `prior` adds pseudo-counts of staying),
//! features as param `features` lists them (one-hot over the state bins by default; bins of
//! chosen elements, bin centres, or a recorded column's mean per state).

use super::params::Params;
use crate::data::tabular::world;
use lfdpipe_algo::estimate::{
    per_state_means, state_features, transitions_from_counts, Discretizer, StateFeature, StateFeatures,
};
use lfdpipe_pipeline::{KindDoc, ParamDecl, ParamDefault as D, ParamType as T, StageResultExt};
use lfdpipe_pipeline::{Stage, StageContext, StageError, StageSpec};
use lfdpipe_table::Frames;
use lfdpipe_table::{write_features, write_initial, write_transitions, MdpInfo};
use std::path::Path;

pub struct MdpStage;

#[rustfmt::skip]
const PARAMS: &[ParamDecl] = &[
    ParamDecl::new("world", T::Text, D::Unset, "a world's model: irlf-gridworld or factory (instead of `state_edges` + `action_edges`)"),
    ParamDecl::new("state_edges", T::NumberLists, D::Unset, "bin edges per element of observation.state, e.g. [[0.5, 1.5], [0.0]]: estimate from frames.parquet"),
    ParamDecl::new("action_edges", T::NumberLists, D::Unset, "bin edges per element of the action (with `state_edges`)"),
    ParamDecl::new("prior", T::Number, D::Value("0"), "estimating: pseudo-counts of staying added to every (state, action)"),
    ParamDecl::new("state_names", T::Texts, D::Described("the frames' state names"), "estimating: the state elements' names, for the features"),
    ParamDecl::new("features", T::Texts, D::Value("[\"onehot\"]"), "estimating: the state features, in order: \"onehot\" (one indicator per bin of every element), \"onehot:x,y\" (one per joint bin of the named elements), \"centre:x\" (the centre of x's bin), \"column:NAME\" or \"column:NAME[i]\" (a numeric frames column's mean over the frames in each state; [i] an element by index or name). Centres and columns are standardised over the frames (mean 0, sd 1)"),
];

/// One entry of param `features`, its names resolved to state elements.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum FeatureSpec {
    /// An indicator per bin of each element separately (the default: every element).
    OnehotEach(Vec<usize>),
    /// An indicator per joint bin of the elements.
    OnehotJoint(Vec<usize>),
    Centre(usize),
    /// A frames column, all its elements or one (by index or name).
    Column {
        name: String,
        element: Option<String>,
    },
}

/// Parses param `features` against the state elements' `names`.
fn feature_specs(texts: &[String], names: &[String]) -> Result<Vec<FeatureSpec>, String> {
    let element = |n: &str, text: &str| {
        names.iter().position(|x| x == n).ok_or_else(|| {
            format!(
                "param `features`: \"{text}\" names state element `{n}`, but the state's elements are {} (set `state_names` to rename them)",
                names.join(", ")
            )
        })
    };
    let mut out = Vec::new();
    for text in texts {
        let (kind, arg) = text
            .split_once(':')
            .map_or((text.as_str(), None), |(k, a)| (k, Some(a.trim())));
        let spec = match (kind.trim(), arg) {
            ("onehot", None) => FeatureSpec::OnehotEach((0..names.len()).collect()),
            ("onehot", Some(list)) => {
                let elements = list
                    .split(',')
                    .map(|n| element(n.trim(), text))
                    .collect::<Result<Vec<_>, _>>()?;
                if elements.len() == 1 {
                    FeatureSpec::OnehotEach(elements)
                } else {
                    FeatureSpec::OnehotJoint(elements)
                }
            }
            ("centre" | "center", Some(n)) => FeatureSpec::Centre(element(n, text)?),
            ("column", Some(c)) if !c.is_empty() => match c.strip_suffix(']').and_then(|c| c.split_once('[')) {
                Some((name, el)) => FeatureSpec::Column {
                    name: name.to_string(),
                    element: Some(el.to_string()),
                },
                None => FeatureSpec::Column {
                    name: c.to_string(),
                    element: None,
                },
            },
            _ => {
                return Err(format!(
                    "param `features`: \"{text}\" is not a feature; write \"onehot\", \"onehot:x,y\", \"centre:x\" or \"column:observation.NAME\""
                ))
            }
        };
        if out.contains(&spec) {
            return Err(format!("param `features`: \"{text}\" is listed twice"));
        }
        out.push(spec);
    }
    if out.is_empty() {
        return Err(
            "param `features` is empty; the MDP needs at least one feature, e.g. features = [\"onehot\"]".into(),
        );
    }
    Ok(out)
}

fn edges(params: &toml::Table, name: &str) -> Result<Vec<Vec<f64>>, String> {
    let bad =
        || format!("param `{name}` must be a list of bin-edge lists, one per vector element, e.g. [[0.5, 1.5], [0.0]]");
    let list = params.get(name).and_then(|v| v.as_array()).ok_or_else(bad)?;
    list.iter()
        .map(|e| {
            e.as_array()
                .ok_or_else(bad)?
                .iter()
                .map(|x| {
                    x.as_float()
                        .or_else(|| x.as_integer().map(|i| i as f64))
                        .ok_or_else(bad)
                })
                .collect()
        })
        .collect()
}

/// Where the MDP comes from.
#[derive(Debug)]
pub(super) enum MdpConfig {
    World(String),
    Frames {
        states: Discretizer,
        actions: Discretizer,
        prior: f64,
        names: Vec<String>,
        /// Param `features` as written (resolved once the state's names are known).
        features: Vec<String>,
    },
}

impl MdpConfig {
    pub(super) fn from_params(params: &toml::Table) -> Result<Self, StageError> {
        let p = Params::new(params, "mdp", PARAMS)?;
        if p.has("world") {
            if p.has("state_edges") || p.has("action_edges") || p.has("features") {
                return Err("give either `world` (a world's model, with its own features) or `state_edges` + `action_edges` (estimated from frames, with `features`), not both".into());
            }
            let name = p.string("world", None)?;
            world(&name)?;
            return Ok(MdpConfig::World(name));
        }
        if !p.has("state_edges") || !p.has("action_edges") {
            return Err("needs `world` (e.g. world = \"irlf-gridworld\"), or `state_edges` and `action_edges` to estimate the MDP from frames.parquet in deps".into());
        }
        let states =
            Discretizer::new(edges(params, "state_edges")?).map_err(|e| format!("param `state_edges`: {e}"))?;
        let actions =
            Discretizer::new(edges(params, "action_edges")?).map_err(|e| format!("param `action_edges`: {e}"))?;
        let names = p.strings("state_names", &[])?;
        if !names.is_empty() && names.len() != states.edges().len() {
            return Err(format!(
                "param `state_names` names {} element(s) but `state_edges` bins {}",
                names.len(),
                states.edges().len()
            )
            .into());
        }
        let features = p.strings("features", &["onehot"])?;
        if !names.is_empty() {
            feature_specs(&features, &names)?;
        }
        Ok(MdpConfig::Frames {
            states,
            actions,
            prior: p.f64("prior", 0.0)?,
            names,
            features,
        })
    }
}

fn write_all(
    out: &Path,
    info: &MdpInfo,
    transitions: &[(usize, usize, usize, f64)],
    features: &[(usize, Option<usize>, usize, f64)],
    initial: &[(usize, f64, String)],
) -> Result<(), StageError> {
    std::fs::create_dir_all(out).in_file(out)?;
    write_transitions(&out.join("transitions.parquet"), info, transitions).stage_err()?;
    write_features(&out.join("features.parquet"), info, features).stage_err()?;
    write_initial(&out.join("initial.parquet"), initial).stage_err()
}

impl Stage for MdpStage {
    fn kind(&self) -> &'static str {
        "mdp"
    }
    fn version(&self) -> u32 {
        1
    }
    fn summary(&self) -> &'static str {
        "a tabular MDP (transitions, features, initial tables) from a world, or estimated from frames.parquet with bins per element"
    }

    fn params(&self) -> &'static [ParamDecl] {
        PARAMS
    }
    fn doc(&self) -> KindDoc {
        KindDoc {
            deps: "with `world`: none; estimating: a frames.parquet (or the directory holding it)",
            outs: "one directory: transitions.parquet, features.parquet, initial.parquet",
            other_params: None,
        }
    }

    fn check(&self, spec: &StageSpec) -> Result<(), StageError> {
        let s = MdpConfig::from_params(&spec.params)?;
        if spec.outs.len() != 1 {
            return Err("needs exactly one out: the directory for the MDP tables".into());
        }
        if matches!(s, MdpConfig::Frames { .. }) && spec.deps.is_empty() {
            return Err(
                "estimating from demonstrations needs deps: a frames.parquet (or the directory holding it)".into(),
            );
        }
        Ok(())
    }

    fn run(&self, ctx: &StageContext) -> Result<(), StageError> {
        let out = &ctx.outs[0];
        match MdpConfig::from_params(ctx.params)? {
            MdpConfig::World(name) => {
                let w = world(&name)?;
                w.check().stage_err()?;
                let info = MdpInfo {
                    n_states: w.n_states,
                    n_actions: w.n_actions,
                    n_features: w.n_features(),
                    source: name,
                    feature_names: w.feature_names.clone(),
                    action_names: w.action_names.iter().map(|a| a.to_string()).collect(),
                    state_vars: w.state_vars.iter().map(|(n, c)| (n.to_string(), *c)).collect(),
                    state_edges: None,
                    action_edges: None,
                };
                let mut features = Vec::new();
                for st in 0..w.n_states {
                    for (j, &v) in w.features_of(st).iter().enumerate().filter(|(_, v)| **v != 0.0) {
                        features.push((st, None, j, v));
                    }
                }
                let uniform = 1.0 / w.n_states as f64;
                let initial: Vec<_> = (0..w.n_states).map(|s| (s, uniform, "uniform".to_string())).collect();
                write_all(out, &info, &w.transitions, &features, &initial)?;
            }
            MdpConfig::Frames {
                states,
                actions,
                prior,
                names,
                features,
            } => {
                let path = ctx
                    .inputs
                    .iter()
                    .find(|p| p.file_name().is_some_and(|n| n == "frames.parquet"))
                    .ok_or("no frames.parquet among the deps")?;
                let frames = Frames::read(path).stage_err()?;
                let names = if names.is_empty() {
                    frames.state_names.clone()
                } else {
                    names
                };
                let trajectories = trajectories(&frames, 0..frames.len(), &states, &actions).in_file(path)?;
                let transitions =
                    transitions_from_counts(states.size(), actions.size(), &trajectories, prior).stage_err()?;
                let specs = feature_specs(&features, &names).map_err(|e| StageError::new(e).refusal())?;
                let StateFeatures {
                    rows,
                    names: feature_names,
                } = {
                    // The trajectories hold every frame, in order: their states are the frames'.
                    let state_of: Vec<usize> = trajectories.iter().flatten().map(|&(s, _)| s).collect();
                    features_of(&frames, &states, &state_of, &names, &specs).in_file(path)?
                };
                let features: Vec<_> = rows
                    .iter()
                    .enumerate()
                    .flat_map(|(s, r)| r.iter().map(move |&(k, v)| (s, None, k as usize, v)))
                    .collect();
                let mut counts = vec![0.0; states.size()];
                for t in &trajectories {
                    counts[t[0].0] += 1.0;
                }
                let initial: Vec<_> = counts
                    .iter()
                    .enumerate()
                    .filter(|(_, c)| **c > 0.0)
                    .map(|(s, c)| (s, c / trajectories.len() as f64, "all".to_string()))
                    .collect();
                let info = MdpInfo {
                    n_states: states.size(),
                    n_actions: actions.size(),
                    n_features: feature_names.len(),
                    source: "frames".into(),
                    feature_names,
                    action_names: (0..actions.size()).map(|a| format!("a{a}")).collect(),
                    state_vars: names.iter().cloned().zip(states.cardinalities()).collect(),
                    state_edges: Some(states.edges().to_vec()),
                    action_edges: Some(actions.edges().to_vec()),
                };
                write_all(out, &info, &transitions, &features, &initial)?;
            }
        }
        Ok(())
    }
}

/// The state features `specs` ask for. Columns are read
/// from the frames and averaged per state; every frame's state weighs the standardisation.
/// `state_of` is every frame's state index, in frame order.
fn features_of(
    frames: &Frames,
    states: &Discretizer,
    state_of: &[usize],
    names: &[String],
    specs: &[FeatureSpec],
) -> Result<StateFeatures, StageError> {
    let mut visits = vec![0.0; states.size()];
    for &s in state_of {
        visits[s] += 1.0;
    }
    let mut groups = Vec::new();
    for spec in specs {
        match spec {
            FeatureSpec::OnehotEach(elements) => {
                groups.extend(elements.iter().map(|&i| StateFeature::Onehot(vec![i])));
            }
            FeatureSpec::OnehotJoint(elements) => groups.push(StateFeature::Onehot(elements.clone())),
            FeatureSpec::Centre(i) => groups.push(StateFeature::Centre(*i)),
            FeatureSpec::Column { name, element } => {
                let column = crate::data::columns::numeric_column(frames, name, "feature column", "column features")
                    .map_err(|e| StageError::new(e).refusal())?;
                let width = column.width();
                let element_names = column.names.clone().unwrap_or_else(|| vec![name.clone()]);
                let chosen: Vec<usize> = match element {
                    None => (0..width).collect(),
                    Some(e) => vec![e
                        .parse::<usize>()
                        .ok()
                        .filter(|&i| i < width)
                        .or_else(|| element_names.iter().position(|n| n == e))
                        .ok_or_else(|| {
                            StageError::new(format!(
                                "param `features`: column `{name}` has no element `{e}`; its elements are {} (or 0..{width})",
                                element_names.join(", ")
                            ))
                            .refusal()
                        })?],
                };
                let values: Vec<f64> = column.values.iter().map(|&v| v as f64).collect();
                let means = per_state_means(states.size(), state_of, &values, width).stage_err()?;
                for j in chosen {
                    let label = if width == 1 {
                        name.clone()
                    } else {
                        format!("{name}[{}]", element_names[j])
                    };
                    groups.push(StateFeature::Values {
                        name: format!("mean({label})"),
                        values: means[j].clone(),
                    });
                }
            }
        }
    }
    state_features(states, names, &groups, &visits)
        .map_err(|e| StageError::new(format!("param `features`: {e}")).refusal())
}

/// Each episode's frames as (state index, action index) steps. A hole in `frame_index` (a
/// frame dropped at ingest) ends a trajectory, so no step is invented across it.
pub fn trajectories(
    frames: &Frames,
    rows: std::ops::Range<usize>,
    states: &Discretizer,
    actions: &Discretizer,
) -> Result<Vec<Vec<(usize, usize)>>, String> {
    let mut out: Vec<Vec<(usize, usize)>> = Vec::new();
    let mut current: Option<(i64, i64)> = None;
    for row in rows.start..rows.end.min(frames.len()) {
        let to_f64 = |v: &[f32]| v.iter().map(|&x| x as f64).collect::<Vec<_>>();
        let s = states
            .index(&to_f64(frames.state_of(row)))
            .map_err(|e| format!("frame {row}: observation.state: {e}"))?;
        let a = actions
            .index(&to_f64(frames.action_of(row)))
            .map_err(|e| format!("frame {row}: action: {e}"))?;
        let (episode, frame) = (frames.episode_index[row], frames.frame_index[row]);
        if current != Some((episode, frame - 1)) {
            out.push(Vec::new());
        }
        current = Some((episode, frame));
        out.last_mut().expect("pushed").push((s, a));
    }
    if out.is_empty() {
        return Err("no frames".into());
    }
    Ok(out)
}
