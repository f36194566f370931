//! The GBR baseline of thesis Table 5.1 as a protocol: eq 5.1's fixed-length vectors (the K
//! closest people × 6 features, T stacked steps) for every frame, an 80/20 split by episode, one
//! boosted ensemble per output (v, ω) fitted on the training frames, and the MSE of it and of the
//! thesis' hard-coded controller on both splits.

use crate::algo::gbr::regressor::mse;
use crate::algo::gbr::{Features, GbrParams, Regressor};
use crate::algo::social::hardcoded::HardCoded;
use crate::algo::social::Person;
use crate::table::gbr_features::GbrFeatures;
use crate::table::predictions::Predictions;

/// One demonstration of a social task, step by step.
#[derive(Debug, Clone, PartialEq)]
pub struct SocialEpisode {
    pub episode_index: i64,
    pub frame_index: Vec<i64>,
    /// The people tracked at each step.
    pub people: Vec<Vec<Person>>,
    /// The pilot's command (v, ω) at each step.
    pub actions: Vec<[f64; 2]>,
}

/// What the protocol is run with.
#[derive(Debug, Clone, PartialEq)]
pub struct GbrSettings {
    /// People per step in the vector (thesis: 4).
    pub k: usize,
    /// Stacked steps (thesis: 5).
    pub t: usize,
    pub params: GbrParams,
    /// Share of the episodes held out (thesis: 0.2).
    pub test_fraction: f64,
    pub split_seed: u64,
    pub hard_coded: HardCoded,
}

/// One row of Table 5.1: a method's mean squared errors on one split. `mse` is the mean over
/// both outputs, (mse_v + mse_w) / 2.
#[derive(Debug, Clone, PartialEq)]
pub struct Score {
    pub method: &'static str,
    pub split: &'static str,
    pub mse: f64,
    pub mse_v: f64,
    pub mse_w: f64,
}

/// Everything the protocol produces.
#[derive(Debug)]
pub struct GbrOutcome {
    /// The matrix GBR was fitted and scored on, every frame of every episode.
    pub features: GbrFeatures,
    pub predictions: Predictions,
    /// GBR then hard-coded, train then test.
    pub scores: Vec<Score>,
    pub v: Regressor,
    pub w: Regressor,
}

const SPLITS: [&str; 2] = ["train", "test"];

/// Run the protocol on `episodes`; `params_json` is stored with the features (the stage's
/// record of every setting).
pub fn run(episodes: &[SocialEpisode], s: &GbrSettings, params_json: String) -> Result<GbrOutcome, String> {
    s.params.validate()?;
    s.hard_coded.validate()?;
    let test = super::social_split::test_episodes(episodes.len(), s.test_fraction, s.split_seed)?;
    let mut features = GbrFeatures {
        params_json,
        ..Default::default()
    };
    let mut predictions = Predictions::default();
    let mut hard = [Vec::new(), Vec::new()];
    for (e, is_test) in episodes.iter().zip(&test) {
        let n = e.people.len();
        if e.actions.len() != n || e.frame_index.len() != n {
            return Err(format!(
                "episode {}: {n} perception steps, {} actions, {} frame indices",
                e.episode_index,
                e.actions.len(),
                e.frame_index.len()
            ));
        }
        let split = SPLITS[*is_test as usize];
        for (i, row) in super::social_vector_rows(&e.people, s.k, s.t)?.into_iter().enumerate() {
            let [v, w] = e.actions[i];
            features.split.push(split.to_string());
            features.x.push(row);
            features.y_v.push(v);
            features.y_w.push(w);
            predictions.split.push(split.to_string());
            predictions.episode_index.push(e.episode_index);
            predictions.frame_index.push(e.frame_index[i]);
            predictions.v.push(v);
            predictions.w.push(w);
            let [hv, hw] = s.hard_coded.command(&e.people[i])?;
            hard[0].push(hv as f64);
            hard[1].push(hw as f64);
        }
    }
    let rows_of = |split: &str| -> Vec<usize> { (0..features.split.len()).filter(|&i| features.split[i] == split).collect() };
    let train_rows = rows_of("train");
    let pick = |values: &[f64], rows: &[usize]| -> Vec<f64> { rows.iter().map(|&i| values[i]).collect() };
    let x_train = Features::from_rows(&train_rows.iter().map(|&i| &features.x[i][..]).collect::<Vec<_>>())?;
    let v = Regressor::fit(&x_train, &pick(&features.y_v, &train_rows), &s.params)?;
    let w = Regressor::fit(&x_train, &pick(&features.y_w, &train_rows), &s.params)?;
    let x_all = Features::from_rows(&features.x)?;
    predictions.v_pred = v.predict(&x_all);
    predictions.w_pred = w.predict(&x_all);
    let mut scores = Vec::new();
    for (method, pv, pw) in [
        ("gbr", &predictions.v_pred, &predictions.w_pred),
        ("hard-coded", &hard[0], &hard[1]),
    ] {
        for split in SPLITS {
            let rows = rows_of(split);
            let mse_v = mse(&pick(pv, &rows), &pick(&features.y_v, &rows));
            let mse_w = mse(&pick(pw, &rows), &pick(&features.y_w, &rows));
            scores.push(Score {
                method,
                split,
                mse: (mse_v + mse_w) / 2.0,
                mse_v,
                mse_w,
            });
        }
    }
    Ok(GbrOutcome {
        features,
        predictions,
        scores,
        v,
        w,
    })
}
