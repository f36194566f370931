//! The train/test split of the social tasks (thesis Table 5.1: 80/20): by episode, so no test
//! frame shares an episode (and so near-identical neighbouring frames) with a training frame.
//! Every method of the table must use this one split for its rows to compare.

use super::error::{ExperimentError, Result};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Which of `episodes` episodes are held out for testing: a seeded shuffle, the first
/// `round(test_fraction · episodes)` of it (at least one, and at least one left to train on).
pub fn test_episodes(episodes: usize, test_fraction: f64, seed: u64) -> Result<Vec<bool>> {
    if !(test_fraction > 0.0 && test_fraction < 1.0) {
        return Err(ExperimentError::config(format!(
            "param `test_fraction` = {test_fraction} must be in (0, 1), e.g. test_fraction = 0.2"
        )));
    }
    if episodes < 2 {
        return Err(ExperimentError::input(format!(
            "a train/test split by episode needs at least 2 episodes, the dataset has {episodes}"
        )));
    }
    let n_test = ((episodes as f64 * test_fraction).round() as usize).clamp(1, episodes - 1);
    let mut order: Vec<usize> = (0..episodes).collect();
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
    let mut test = vec![false; episodes];
    for &e in &order[..n_test] {
        test[e] = true;
    }
    Ok(test)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn holds_out_a_fifth_deterministically() {
        let a = test_episodes(50, 0.2, 3).unwrap();
        assert_eq!(a.iter().filter(|t| **t).count(), 10);
        assert_eq!(a, test_episodes(50, 0.2, 3).unwrap());
        assert_ne!(a, test_episodes(50, 0.2, 4).unwrap());
        assert_eq!(test_episodes(2, 0.2, 0).unwrap().iter().filter(|t| **t).count(), 1);
    }

    #[test]
    fn refuses_what_cannot_be_split() {
        assert!(test_episodes(1, 0.2, 0).unwrap_err().to_string().contains("2 episodes"));
        assert!(test_episodes(10, 1.0, 0)
            .unwrap_err()
            .to_string()
            .contains("test_fraction"));
    }
}
