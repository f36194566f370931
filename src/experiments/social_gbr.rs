//! The GBR baseline of thesis Table 5.1 as a protocol: eq 5.1's fixed-length vectors (the K
//! closest people × 6 features, T stacked steps) for every frame, an 80/20 split by episode, one
//! boosted ensemble per output (v, ω) fitted on the training frames, and the MSE of it and of the
//! thesis' hard-coded controller on both splits.

use super::error::{ExperimentError, Result};
use lfdpipe_algo::gbr::mse;
use lfdpipe_algo::gbr::{Features, GbrParams, Regressor};
use lfdpipe_algo::social::Episode;
use lfdpipe_algo::social::HardCoded;
use lfdpipe_algo::social::{stacked, FEATURES};
use lfdpipe_table::GbrFeatures;
use lfdpipe_table::Predictions;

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
pub fn run(episodes: &[Episode], s: &GbrSettings, params_json: String) -> Result<GbrOutcome> {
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
        if e.actions.len() != n {
            return Err(ExperimentError::input(format!(
                "episode {}: {n} perception steps but {} actions",
                e.episode_index,
                e.actions.len()
            )));
        }
        let split = SPLITS[*is_test as usize];
        let width = s.t * FEATURES * s.k;
        for (i, row) in stacked(&e.people, s.k, s.t)?.chunks(width).enumerate() {
            let [v, w] = e.actions[i].map(f64::from);
            features.split.push(split.to_string());
            features.x.push(row.to_vec());
            features.y_v.push(v);
            features.y_w.push(w);
            predictions.split.push(split.to_string());
            predictions.episode_index.push(e.episode_index);
            // The reader keeps each episode's frames in order, from its first: the position is
            // the frame index.
            predictions.frame_index.push(i as i64);
            predictions.v.push(v);
            predictions.w.push(w);
            let [hv, hw] = s.hard_coded.command(&e.people[i])?;
            hard[0].push(hv as f64);
            hard[1].push(hw as f64);
        }
    }
    let rows_of = |split: &str| -> Vec<usize> {
        (0..features.split.len())
            .filter(|&i| features.split[i] == split)
            .collect()
    };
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

#[cfg(test)]
mod tests {
    use super::*;
    use lfdpipe_algo::social::Person;

    fn person(rho: f32, phi: f32) -> Person {
        Person {
            rho,
            phi,
            rho_dot: 0.0,
            phi_dot: 0.0,
            primary: true,
        }
    }

    /// Episodes whose pilot steers towards one person: (v, ω) a smooth function of (ρ, φ).
    fn episodes(n: usize, steps: usize) -> Vec<Episode> {
        (0..n)
            .map(|e| {
                let people: Vec<Vec<Person>> = (0..steps)
                    .map(|j| {
                        let a = (e * steps + j) as f32 * 0.37;
                        vec![person(1.0 + 2.0 * a.sin().abs(), a.cos()), person(4.0, -1.0)]
                    })
                    .collect();
                let actions = people
                    .iter()
                    .map(|p| [0.5 * (p[0].rho - 1.2), 0.8 * p[0].phi])
                    .collect();
                Episode {
                    episode_index: e as i64,
                    people,
                    actions,
                }
            })
            .collect()
    }

    fn settings() -> GbrSettings {
        GbrSettings {
            k: 2,
            t: 2,
            params: GbrParams {
                iterations: 40,
                max_depth: 3,
                min_leaf_size: 5,
                ..GbrParams::default()
            },
            test_fraction: 0.2,
            split_seed: 3,
            hard_coded: HardCoded::default(),
        }
    }

    #[test]
    fn scores_both_methods_on_the_split_by_episode() {
        let eps = episodes(10, 30);
        let out = run(&eps, &settings(), "{}".into()).unwrap();
        let n = out.features.x.len();
        assert_eq!(n, 300);
        assert_eq!(out.predictions.v_pred.len(), n);
        assert_eq!(out.features.x[0].len(), 2 * 2 * 6);
        // Whole episodes are held out: 2 of 10.
        let test_eps: std::collections::BTreeSet<i64> = (0..n)
            .filter(|&i| out.predictions.split[i] == "test")
            .map(|i| out.predictions.episode_index[i])
            .collect();
        assert_eq!(test_eps.len(), 2);
        let names: Vec<(&str, &str)> = out.scores.iter().map(|s| (s.method, s.split)).collect();
        assert_eq!(
            names,
            [
                ("gbr", "train"),
                ("gbr", "test"),
                ("hard-coded", "train"),
                ("hard-coded", "test")
            ]
        );
        // The hard-coded rows by brute force: the controller on every test frame.
        let c = HardCoded::default();
        let (mut sv, mut sw, mut m) = (0.0, 0.0, 0.0);
        for e in eps.iter().filter(|e| test_eps.contains(&e.episode_index)) {
            for (p, a) in e.people.iter().zip(&e.actions) {
                let [v, w] = c.command(p).unwrap();
                sv += (v as f64 - a[0] as f64).powi(2);
                sw += (w as f64 - a[1] as f64).powi(2);
                m += 1.0;
            }
        }
        let hard = &out.scores[3];
        assert!((hard.mse_v - sv / m).abs() < 1e-12 && (hard.mse_w - sw / m).abs() < 1e-12);
        assert!((hard.mse - (hard.mse_v + hard.mse_w) / 2.0).abs() < 1e-15);
        // GBR learns the pilot's rule far better than the constant guess.
        let var_w = {
            let ys = &out.features.y_w;
            let mean = ys.iter().sum::<f64>() / ys.len() as f64;
            ys.iter().map(|y| (y - mean).powi(2)).sum::<f64>() / ys.len() as f64
        };
        assert!(out.scores[0].mse_w < 0.1 * var_w, "{:?} vs {var_w}", out.scores[0]);
    }

    #[test]
    fn refuses_inconsistent_episodes() {
        let mut eps = episodes(4, 10);
        eps[2].actions.pop();
        assert!(run(&eps, &settings(), "{}".into())
            .unwrap_err()
            .to_string()
            .contains("episode 2"));
        assert!(run(&episodes(1, 10), &settings(), "{}".into())
            .unwrap_err()
            .to_string()
            .contains("2 episodes"));
    }
}
