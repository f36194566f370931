//! A learned IRL policy scored on demonstrations: the training ones and those held out by the
//! feature-expectations stage (its steps table), per label.

use super::error::Result;
use lfdpipe_algo::irl::Demos;
use lfdpipe_algo::mdp::{model_feature_expectations, Mdp, SoftPolicy};
use lfdpipe_table::{Expectation, Step};

/// The empirical feature expectations and initial distribution of one set of demonstrations
/// (`success`, `failure`, `success-test`, …) among what a feature-expectations stage wrote.
pub fn demos_of(expectations: &[Expectation], initial: &[(usize, f64, String)], n: usize, set: &str) -> Option<Demos> {
    let mu = expectations
        .iter()
        .find(|e| e.dataset == set && e.kind == "empirical")?;
    let mut p = vec![0.0; n];
    for (s, q, d) in initial {
        if d == set && *s < n {
            p[*s] += q;
        }
    }
    Some(Demos {
        feature_expectations: mu.values.clone(),
        initial: p,
    })
}

/// One row of evaluation.parquet: the learned policy on one split of one label's steps.
pub struct Score {
    pub split: &'static str,
    pub dataset: String,
    pub steps: usize,
    pub log_likelihood: f64,
    pub fe_gap: Option<f64>,
}

/// The learned policy scored on the demonstrations' steps (steps.parquet of the
/// feature-expectations stage): mean log-likelihood per step on the training and the held-out
/// episodes, and the distance between the model's feature expectations from each set's
/// initial states and the set's own (`success-test` for the held-out successes).
pub fn evaluate(
    mdp: &Mdp,
    policy: &SoftPolicy,
    steps: &[Step],
    expectations: &[Expectation],
    initial: &[(usize, f64, String)],
    discount: f64,
) -> Result<Vec<Score>> {
    let mut scores = Vec::new();
    for split in ["train", "test"] {
        for label in ["success", "failure"] {
            let of_set = steps.iter().filter(|x| x.split == split && x.dataset == label);
            let Some((log_likelihood, n)) = policy.mean_log_likelihood(of_set.map(|x| (x.t, x.s, x.a))) else {
                continue;
            };
            let set = if split == "test" {
                format!("{label}-test")
            } else {
                label.to_string()
            };
            let fe_gap = match demos_of(expectations, initial, mdp.n_states(), &set) {
                Some(d) => {
                    let mu = model_feature_expectations(mdp, policy, &d.initial, discount)?;
                    let gap = mu.iter().zip(&d.feature_expectations).map(|(m, e)| (m - e) * (m - e));
                    Some(gap.sum::<f64>().sqrt())
                }
                None => None,
            };
            scores.push(Score {
                split,
                dataset: label.to_string(),
                steps: n,
                log_likelihood,
                fe_gap,
            });
        }
    }
    Ok(scores)
}
