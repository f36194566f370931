//! Which episodes train, validate and test a behaviour-cloning model: by episode, so no held-out
//! frame shares an episode (and so near-identical neighbouring frames) with a training frame.

use std::collections::BTreeSet;

use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::{AlgoError, Result};

/// The part of the data an episode belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Split {
    Train,
    Validation,
    Test,
    /// Listed in none of the explicit lists while `train_episodes` was given: predicted, but
    /// neither trained on nor scored.
    Unused,
}

impl Split {
    /// The name written into the tables: `train`, `validation`, `test`, `unused`.
    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Validation => "validation",
            Split::Test => "test",
            Split::Unused => "unused",
        }
    }
}

/// How to split.
#[derive(Debug, Clone, PartialEq)]
pub enum SplitPlan {
    /// A seeded shuffle of the episodes: the first `round(test · n)` test, the next
    /// `round(validation · n)` validation, the rest train. A positive fraction holds out at
    /// least one episode, and at least one episode is left to train on.
    Fractions { test: f64, validation: f64, seed: u64 },
    /// Episodes by index. `train: None` trains on every episode not listed for validation or
    /// test; with `Some`, episodes in no list are [`Split::Unused`].
    Lists {
        train: Option<Vec<i64>>,
        validation: Vec<i64>,
        test: Vec<i64>,
    },
}

/// The split of each of `episodes` (episode indices, in dataset order) under `plan`.
pub fn split_episodes(episodes: &[i64], plan: &SplitPlan) -> Result<Vec<Split>> {
    let n = episodes.len();
    let out = match plan {
        SplitPlan::Fractions { test, validation, seed } => {
            for (name, f) in [("test_fraction", *test), ("validation_fraction", *validation)] {
                if !(f.is_finite() && (0.0..1.0).contains(&f)) {
                    return Err(AlgoError::config(format!(
                        "param `{name}` = {f} must be in [0, 1), e.g. {name} = 0.2"
                    )));
                }
            }
            let count = |f: f64| {
                if f > 0.0 {
                    ((n as f64 * f).round() as usize).max(1)
                } else {
                    0
                }
            };
            let (n_test, n_val) = (count(*test), count(*validation));
            if n_test + n_val >= n {
                return Err(AlgoError::input(format!(
                    "{n} episodes cannot give {n_test} test and {n_val} validation episodes and still leave one to \
                     train on; lower test_fraction or validation_fraction, or record more episodes"
                )));
            }
            let mut order: Vec<usize> = (0..n).collect();
            order.shuffle(&mut ChaCha8Rng::seed_from_u64(*seed));
            let mut out = vec![Split::Train; n];
            for (k, &e) in order.iter().enumerate().take(n_test + n_val) {
                out[e] = if k < n_test { Split::Test } else { Split::Validation };
            }
            out
        }
        SplitPlan::Lists {
            train,
            validation,
            test,
        } => lists(episodes, train.as_deref(), validation, test)?,
    };
    if !out.contains(&Split::Train) {
        return Err(AlgoError::input("no training episodes: every episode is held out"));
    }
    Ok(out)
}

fn lists(episodes: &[i64], train: Option<&[i64]>, validation: &[i64], test: &[i64]) -> Result<Vec<Split>> {
    let known: BTreeSet<i64> = episodes.iter().copied().collect();
    let mut seen: std::collections::BTreeMap<i64, &str> = std::collections::BTreeMap::new();
    let named = [
        ("train_episodes", train.unwrap_or(&[])),
        ("validation_episodes", validation),
        ("test_episodes", test),
    ];
    for (name, list) in named {
        for &e in list {
            if !known.contains(&e) {
                let first: Vec<String> = known.iter().take(20).map(i64::to_string).collect();
                return Err(AlgoError::input(format!(
                    "param `{name}`: the dataset has no episode {e}; its episodes are {}{}",
                    first.join(", "),
                    if known.len() > 20 { ", …" } else { "" }
                )));
            }
            if let Some(other) = seen.insert(e, name) {
                return Err(AlgoError::input(format!(
                    "episode {e} is in both `{other}` and `{name}`; an episode belongs to one split"
                )));
            }
        }
    }
    let of = |e: i64| match seen.get(&e).copied() {
        Some("train_episodes") => Split::Train,
        Some("validation_episodes") => Split::Validation,
        Some(_) => Split::Test,
        None if train.is_some() => Split::Unused,
        None => Split::Train,
    };
    Ok(episodes.iter().map(|&e| of(e)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fractions(test: f64, validation: f64, seed: u64) -> SplitPlan {
        SplitPlan::Fractions { test, validation, seed }
    }

    #[test]
    fn a_seeded_split_is_deterministic_disjoint_and_of_the_asked_sizes() {
        let eps: Vec<i64> = (100..150).collect();
        let a = split_episodes(&eps, &fractions(0.2, 0.1, 3)).unwrap();
        let count = |s: Split| a.iter().filter(|x| **x == s).count();
        assert_eq!(
            (count(Split::Test), count(Split::Validation), count(Split::Train)),
            (10, 5, 35)
        );
        assert_eq!(a, split_episodes(&eps, &fractions(0.2, 0.1, 3)).unwrap());
        assert_ne!(a, split_episodes(&eps, &fractions(0.2, 0.1, 4)).unwrap());
        // The test episodes do not depend on the validation fraction.
        let b = split_episodes(&eps, &fractions(0.2, 0.0, 3)).unwrap();
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(*x == Split::Test, *y == Split::Test);
        }
        // Small fractions still hold out one episode; none at 0.
        let c = split_episodes(&eps[..3], &fractions(0.01, 0.0, 0)).unwrap();
        assert_eq!(c.iter().filter(|s| **s == Split::Test).count(), 1);
        assert!(split_episodes(&eps[..2], &fractions(0.5, 0.5, 0)).is_err());
        assert!(split_episodes(&eps, &fractions(1.0, 0.0, 0))
            .unwrap_err()
            .to_string()
            .contains("test_fraction"));
    }

    #[test]
    fn lists_name_episodes_and_refuse_unknown_or_repeated_ones() {
        let eps = [3i64, 5, 7, 9];
        let plan = |train: Option<Vec<i64>>, validation: Vec<i64>, test: Vec<i64>| SplitPlan::Lists {
            train,
            validation,
            test,
        };
        let s = split_episodes(&eps, &plan(None, vec![5], vec![9])).unwrap();
        assert_eq!(s, [Split::Train, Split::Validation, Split::Train, Split::Test]);
        let s = split_episodes(&eps, &plan(Some(vec![3]), vec![], vec![9])).unwrap();
        assert_eq!(s, [Split::Train, Split::Unused, Split::Unused, Split::Test]);
        let e = split_episodes(&eps, &plan(None, vec![4], vec![]))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("`validation_episodes`") && e.contains("no episode 4") && e.contains("3, 5, 7, 9"),
            "{e}"
        );
        let e = split_episodes(&eps, &plan(None, vec![5], vec![5]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("both `validation_episodes` and `test_episodes`"), "{e}");
        assert!(
            split_episodes(&eps, &plan(None, vec![3, 5], vec![7, 9])).is_err(),
            "nothing to train on"
        );
    }
}
