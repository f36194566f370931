//! The tabular-MDP tables (transitions, features, initial, reward, policy, weights,
//! expectations) as plain Rust rows, so that stages never assemble Arrow arrays by hand. The
//! MDP's description (sizes, names, discretizer) travels as JSON in the `mdp` file metadata.

use super::parquet_io::{read_validated, write_parquet};
use super::{tables, TableError, TableSpec};
use arrow::array::{Array, ArrayRef, AsArray, Float64Array, Int64Array, RecordBatch, StringArray};
use arrow::datatypes::{Float64Type, Int64Type, Schema};
use std::path::Path;
use std::sync::Arc;

/// What a set of MDP tables describes.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MdpInfo {
    pub n_states: usize,
    pub n_actions: usize,
    pub n_features: usize,
    /// Where it came from: a world's name, or `frames` (estimated from demonstrations).
    pub source: String,
    pub feature_names: Vec<String>,
    pub action_names: Vec<String>,
    /// State variables and their number of values, first varying fastest:
    /// s = v_0 + n_0·(v_1 + n_1·(v_2 + …)).
    pub state_vars: Vec<(String, usize)>,
    /// For MDPs estimated from trajectory tables: the bin edges that map state and action
    /// vectors to indices (see `algo::discretize`).
    pub state_edges: Option<Vec<Vec<f64>>>,
    pub action_edges: Option<Vec<Vec<f64>>>,
}

fn spec_fields(spec: &TableSpec) -> Arc<Schema> {
    Arc::new(Schema::new(
        spec.columns
            .iter()
            .map(|c| spec.field(c.name, None).expect("declared"))
            .collect::<Vec<_>>(),
    ))
}

fn ints(v: impl Iterator<Item = usize>) -> ArrayRef {
    Arc::new(v.map(|x| x as i64).collect::<Int64Array>())
}

fn floats(v: impl Iterator<Item = f64>) -> ArrayRef {
    Arc::new(v.collect::<Float64Array>())
}

fn write(path: &Path, spec: TableSpec, columns: Vec<ArrayRef>, meta: Vec<(String, String)>) -> Result<(), TableError> {
    let schema = spec_fields(&spec);
    let batch = RecordBatch::try_new(schema.clone(), columns).map_err(|e| TableError::Invalid {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let mut all = vec![("lfdpipe.table".to_string(), format!("\"{}\"", spec.name))];
    all.extend(meta);
    write_parquet(path, schema, &[batch], &all)
}

fn info_meta(info: &MdpInfo) -> Vec<(String, String)> {
    vec![("mdp".into(), serde_json::to_string(info).unwrap_or_default())]
}

pub fn write_transitions(path: &Path, info: &MdpInfo, rows: &[(usize, usize, usize, f64)]) -> Result<(), TableError> {
    let cols = vec![
        ints(rows.iter().map(|r| r.0)),
        ints(rows.iter().map(|r| r.1)),
        ints(rows.iter().map(|r| r.2)),
        floats(rows.iter().map(|r| r.3)),
    ];
    write(path, tables::transitions(), cols, info_meta(info))
}

/// Features as (s, a or None for φ(s), k, value).
pub fn write_features(
    path: &Path,
    info: &MdpInfo,
    rows: &[(usize, Option<usize>, usize, f64)],
) -> Result<(), TableError> {
    let cols = vec![
        ints(rows.iter().map(|r| r.0)),
        Arc::new(rows.iter().map(|r| r.1.map(|a| a as i64)).collect::<Int64Array>()) as ArrayRef,
        ints(rows.iter().map(|r| r.2)),
        floats(rows.iter().map(|r| r.3)),
    ];
    write(path, tables::features_table(), cols, info_meta(info))
}

/// Initial distributions as (s, p, dataset).
pub fn write_initial(path: &Path, rows: &[(usize, f64, String)]) -> Result<(), TableError> {
    let cols = vec![
        ints(rows.iter().map(|r| r.0)),
        floats(rows.iter().map(|r| r.1)),
        Arc::new(rows.iter().map(|r| Some(r.2.as_str())).collect::<StringArray>()) as ArrayRef,
    ];
    write(path, tables::initial(), cols, vec![])
}

pub fn write_reward(path: &Path, n_actions: usize, r: &[f64]) -> Result<(), TableError> {
    let cols = vec![
        ints((0..r.len()).map(|i| i / n_actions.max(1))),
        ints((0..r.len()).map(|i| i % n_actions.max(1))),
        floats(r.iter().copied()),
    ];
    write(path, tables::reward(), cols, vec![])
}

/// One step of a demonstration, as the steps table holds it.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    pub split: String,
    pub dataset: String,
    pub episode_index: i64,
    pub t: usize,
    pub s: usize,
    pub a: usize,
}

pub fn write_steps(path: &Path, rows: &[Step]) -> Result<(), TableError> {
    let strs =
        |f: &dyn Fn(&Step) -> &str| -> ArrayRef { Arc::new(rows.iter().map(|r| Some(f(r))).collect::<StringArray>()) };
    let cols = vec![
        strs(&|r| r.split.as_str()),
        strs(&|r| r.dataset.as_str()),
        Arc::new(rows.iter().map(|r| r.episode_index).collect::<Int64Array>()) as ArrayRef,
        ints(rows.iter().map(|r| r.t)),
        ints(rows.iter().map(|r| r.s)),
        ints(rows.iter().map(|r| r.a)),
    ];
    write(path, tables::steps(), cols, vec![])
}

pub fn read_steps(path: &Path) -> Result<Vec<Step>, TableError> {
    let r = read(path, &tables::steps())?;
    let mut rows = Vec::new();
    for b in &r.batches {
        let text = |name: &str| b.column_by_name(name).expect("validated").as_string::<i32>().clone();
        let (split, dataset) = (text("split"), text("dataset"));
        let episode = b
            .column_by_name("episode_index")
            .expect("validated")
            .as_primitive::<Int64Type>()
            .clone();
        let t = required(index_col(b, "t", path)?, "t", path)?;
        let s = required(index_col(b, "s", path)?, "s", path)?;
        let a = required(index_col(b, "a", path)?, "a", path)?;
        rows.extend((0..b.num_rows()).map(|i| Step {
            split: split.value(i).to_string(),
            dataset: dataset.value(i).to_string(),
            episode_index: episode.value(i),
            t: t[i],
            s: s[i],
            a: a[i],
        }));
    }
    Ok(rows)
}

/// A policy as `prob(t, s, a)`; rows with p = 0 are left out.
pub fn write_policy(
    path: &Path,
    horizon: usize,
    n_states: usize,
    n_actions: usize,
    discount: f64,
    prob: &dyn Fn(usize, usize, usize) -> f64,
) -> Result<(), TableError> {
    let (mut t, mut s, mut a, mut p) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for ti in 0..horizon {
        for si in 0..n_states {
            for ai in 0..n_actions {
                let q = prob(ti, si, ai);
                if q > 0.0 {
                    t.push(ti);
                    s.push(si);
                    a.push(ai);
                    p.push(q);
                }
            }
        }
    }
    let cols = vec![
        ints(t.into_iter()),
        ints(s.into_iter()),
        ints(a.into_iter()),
        floats(p.into_iter()),
    ];
    let meta = vec![
        ("horizon".into(), horizon.to_string()),
        ("discount".into(), discount.to_string()),
    ];
    write(path, tables::policy(), cols, meta)
}

pub fn write_weights(path: &Path, method: &str, names: &[String], w_d: &[f64], w_f: &[f64]) -> Result<(), TableError> {
    let n = w_d.len();
    let cols = vec![
        ints(0..n),
        Arc::new(
            (0..n)
                .map(|k| Some(names.get(k).cloned().unwrap_or_else(|| format!("f{k}"))))
                .collect::<StringArray>(),
        ) as ArrayRef,
        floats((0..n).map(|k| w_d[k] + w_f.get(k).copied().unwrap_or(0.0))),
        floats(w_d.iter().copied()),
        floats((0..n).map(|k| w_f.get(k).copied().unwrap_or(0.0))),
    ];
    write(
        path,
        tables::weights(),
        cols,
        vec![("method".into(), method.to_string())],
    )
}

/// One feature-expectation vector of the expectations table.
#[derive(Debug, Clone, PartialEq)]
pub struct Expectation {
    pub dataset: String,
    pub kind: String,
    pub values: Vec<f64>,
}

/// The horizon and discount that feature expectations were computed with, and where each was
/// set (e.g. "param `horizon` of stage `fe`"). IRL's gradient compares them with expectations
/// of a policy planned over its own horizon and discount; when the two differ the gradient
/// never vanishes and the weights grow without meaning, so a stage that plans refuses them.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ChainSettings {
    /// Steps summed per demonstration; 0: whole demonstrations.
    pub horizon: usize,
    pub discount: f64,
    pub horizon_from: String,
    pub discount_from: String,
}

pub fn write_expectations(
    path: &Path,
    names: &[String],
    chain: &ChainSettings,
    sets: &[Expectation],
    demonstrations: serde_json::Value,
) -> Result<(), TableError> {
    let rows: Vec<(&Expectation, usize)> = sets
        .iter()
        .flat_map(|e| (0..e.values.len()).map(move |k| (e, k)))
        .collect();
    let strs = |f: &dyn Fn(&(&Expectation, usize)) -> String| -> ArrayRef {
        Arc::new(rows.iter().map(|r| Some(f(r))).collect::<StringArray>())
    };
    let cols = vec![
        strs(&|(e, _)| e.dataset.clone()),
        strs(&|(e, _)| e.kind.clone()),
        ints(rows.iter().map(|(_, k)| *k)),
        strs(&|(_, k)| names.get(*k).cloned().unwrap_or_else(|| format!("f{k}"))),
        floats(rows.iter().map(|(e, k)| e.values[*k])),
    ];
    let chain_json = serde_json::to_string(chain).map_err(|e| invalid(path, format!("the chain settings: {e}")))?;
    let meta = vec![
        ("discount".into(), chain.discount.to_string()),
        ("horizon".into(), chain.horizon.to_string()),
        ("chain".into(), chain_json),
        ("demonstrations".into(), demonstrations.to_string()),
    ];
    write(path, tables::expectations(), cols, meta)
}

// ---------------------------------------------------------------------------------------------
// Reading
// ---------------------------------------------------------------------------------------------

struct Read {
    batches: Vec<RecordBatch>,
    metadata: std::collections::BTreeMap<String, String>,
}

fn read(path: &Path, spec: &TableSpec) -> Result<Read, TableError> {
    let t = read_validated(path, spec)?;
    Ok(Read {
        batches: t.batches,
        metadata: t.metadata,
    })
}

fn invalid(path: &Path, message: String) -> TableError {
    TableError::Invalid {
        path: path.to_path_buf(),
        message,
    }
}

/// Non-negative indices of an Int64 column (nulls become None).
fn index_col(b: &RecordBatch, name: &str, path: &Path) -> Result<Vec<Option<usize>>, TableError> {
    let a = b.column_by_name(name).expect("validated").as_primitive::<Int64Type>();
    (0..a.len())
        .map(|i| {
            if a.is_null(i) {
                return Ok(None);
            }
            let v = a.value(i);
            usize::try_from(v)
                .map(Some)
                .map_err(|_| invalid(path, format!("column `{name}` has the negative index {v}")))
        })
        .collect()
}

fn required(v: Vec<Option<usize>>, name: &str, path: &Path) -> Result<Vec<usize>, TableError> {
    v.into_iter()
        .map(|x| x.ok_or_else(|| invalid(path, format!("column `{name}` has nulls"))))
        .collect()
}

fn float_col(b: &RecordBatch, name: &str) -> Vec<f64> {
    let a = b.column_by_name(name).expect("validated").as_primitive::<Float64Type>();
    (0..a.len())
        .map(|i| if a.is_null(i) { f64::NAN } else { a.value(i) })
        .collect()
}

/// The MDP description in the file metadata; a table written by other tools may lack it, and
/// then sizes are inferred from the largest indices (the caller completes the features).
fn info_of(r: &Read, path: &Path, rows: &[(usize, usize, usize, f64)]) -> Result<MdpInfo, TableError> {
    match r.metadata.get("mdp") {
        Some(text) => {
            serde_json::from_str(text).map_err(|e| invalid(path, format!("the `mdp` file metadata is not valid: {e}")))
        }
        None => {
            let n_states = rows.iter().map(|r| r.0.max(r.2) + 1).max().unwrap_or(0);
            let n_actions = rows.iter().map(|r| r.1 + 1).max().unwrap_or(0);
            Ok(MdpInfo {
                n_states,
                n_actions,
                n_features: 0,
                source: path.display().to_string(),
                feature_names: Vec::new(),
                action_names: (0..n_actions).map(|a| format!("a{a}")).collect(),
                state_vars: vec![("s".into(), n_states)],
                state_edges: None,
                action_edges: None,
            })
        }
    }
}

pub type TransitionRows = Vec<(usize, usize, usize, f64)>;

pub fn read_transitions(path: &Path) -> Result<(MdpInfo, TransitionRows), TableError> {
    let r = read(path, &tables::transitions())?;
    let mut rows = Vec::new();
    for b in &r.batches {
        let s = required(index_col(b, "s", path)?, "s", path)?;
        let a = required(index_col(b, "a", path)?, "a", path)?;
        let n = required(index_col(b, "s_next", path)?, "s_next", path)?;
        let p = float_col(b, "p");
        rows.extend((0..b.num_rows()).map(|i| (s[i], a[i], n[i], p[i])));
    }
    let info = info_of(&r, path, &rows)?;
    Ok((info, rows))
}

/// (t, s, a, p) rows of a policy table.
pub type PolicyRows = Vec<(usize, usize, usize, f64)>;

/// A policy table: its horizon and its rows.
pub fn read_policy(path: &Path) -> Result<(usize, PolicyRows), TableError> {
    let r = read(path, &tables::policy())?;
    let horizon = r
        .metadata
        .get("horizon")
        .and_then(|h| h.trim_matches('"').parse::<usize>().ok())
        .ok_or_else(|| TableError::Invalid {
            path: path.to_path_buf(),
            message: "no `horizon` in the file metadata; write it with the irl stage".into(),
        })?;
    let mut rows = Vec::new();
    for b in &r.batches {
        let t = required(index_col(b, "t", path)?, "t", path)?;
        let s = required(index_col(b, "s", path)?, "s", path)?;
        let a = required(index_col(b, "a", path)?, "a", path)?;
        let p = float_col(b, "p");
        rows.extend((0..b.num_rows()).map(|i| (t[i], s[i], a[i], p[i])));
    }
    Ok((horizon, rows))
}

pub type FeatureRows = Vec<(usize, Option<usize>, usize, f64)>;

pub fn read_features(path: &Path) -> Result<FeatureRows, TableError> {
    let r = read(path, &tables::features_table())?;
    let mut rows = Vec::new();
    for b in &r.batches {
        let s = required(index_col(b, "s", path)?, "s", path)?;
        let a = index_col(b, "a", path)?;
        let k = required(index_col(b, "k", path)?, "k", path)?;
        let v = float_col(b, "value");
        rows.extend((0..b.num_rows()).map(|i| (s[i], a[i], k[i], v[i])));
    }
    Ok(rows)
}

/// Initial distributions: (s, p, dataset; empty when the table has no dataset column value).
pub fn read_initial(path: &Path) -> Result<Vec<(usize, f64, String)>, TableError> {
    let r = read(path, &tables::initial())?;
    let mut rows = Vec::new();
    for b in &r.batches {
        let s = required(index_col(b, "s", path)?, "s", path)?;
        let p = float_col(b, "p");
        let d = b.column_by_name("dataset").map(|c| c.as_string::<i32>().clone());
        rows.extend((0..b.num_rows()).map(|i| {
            let ds = d
                .as_ref()
                .filter(|c| c.is_valid(i))
                .map(|c| c.value(i).to_string())
                .unwrap_or_default();
            (s[i], p[i], ds)
        }));
    }
    Ok(rows)
}

/// The horizon and discount an expectations table was computed with (its `chain` metadata);
/// None for a table written by another tool without it.
pub fn read_expectation_settings(path: &Path) -> Result<Option<ChainSettings>, TableError> {
    let r = read(path, &tables::expectations())?;
    r.metadata
        .get("chain")
        .map(|text| {
            serde_json::from_str(text)
                .map_err(|e| invalid(path, format!("the `chain` file metadata is not valid: {e}")))
        })
        .transpose()
}

pub fn read_expectations(path: &Path) -> Result<Vec<Expectation>, TableError> {
    let r = read(path, &tables::expectations())?;
    let mut out: Vec<Expectation> = Vec::new();
    for b in &r.batches {
        let ds = b
            .column_by_name("dataset")
            .expect("validated")
            .as_string::<i32>()
            .clone();
        let kind = b.column_by_name("kind").expect("validated").as_string::<i32>().clone();
        let k = required(index_col(b, "k", path)?, "k", path)?;
        let v = float_col(b, "value");
        for i in 0..b.num_rows() {
            let (d, kd) = (ds.value(i).to_string(), kind.value(i).to_string());
            let e = match out.iter_mut().position(|e| e.dataset == d && e.kind == kd) {
                Some(j) => &mut out[j],
                None => {
                    out.push(Expectation {
                        dataset: d,
                        kind: kd,
                        values: Vec::new(),
                    });
                    out.last_mut().expect("just pushed")
                }
            };
            if e.values.len() <= k[i] {
                e.values.resize(k[i] + 1, 0.0);
            }
            e.values[k[i]] = v[i];
        }
    }
    Ok(out)
}
