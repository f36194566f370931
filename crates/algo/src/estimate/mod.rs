//! Tabular MDPs estimated from demonstrations: a discretizer maps state and action vectors to
//! indices (bins per element, mixed radix), transitions come from counts of observed steps,
//! and features (see [`features`]) come from the bins, their centres or recorded columns.

use crate::{AlgoError, Result};

pub mod features;
pub use features::{per_state_means, state_features, StateFeature, StateFeatures};

/// Bins per vector element; element i has `edges[i].len() + 1` bins, bin b holding values in
/// \[edges\[b−1\], edges\[b\]). The index of a vector is `b_0 + n_0·(b_1 + n_1·(b_2 + …))`, first
/// element fastest (the IRLF gridworld's convention).
#[derive(Debug, Clone, PartialEq)]
pub struct Discretizer {
    edges: Vec<Vec<f64>>,
    size: usize,
}

impl Discretizer {
    pub fn new(edges: Vec<Vec<f64>>) -> Result<Discretizer> {
        if edges.is_empty() {
            return Err(AlgoError::config(
                "a discretizer needs at least one element (a list of bin edges per element)",
            ));
        }
        let mut size: usize = 1;
        for (i, e) in edges.iter().enumerate() {
            if e.iter().any(|x| !x.is_finite()) || e.windows(2).any(|w| w[0] >= w[1]) {
                return Err(AlgoError::config(format!(
                    "bin edges of element {i} must be finite and strictly increasing, got {e:?}"
                )));
            }
            size = size
                .checked_mul(e.len() + 1)
                .filter(|&n| n <= u32::MAX as usize)
                .ok_or_else(|| AlgoError::too_large("the bins give more than 2³² states; use fewer edges"))?;
        }
        Ok(Discretizer { edges, size })
    }

    pub fn edges(&self) -> &[Vec<f64>] {
        &self.edges
    }

    /// Number of indices (states or actions).
    pub fn size(&self) -> usize {
        self.size
    }

    pub fn cardinalities(&self) -> Vec<usize> {
        self.edges.iter().map(|e| e.len() + 1).collect()
    }

    /// The index of a vector.
    pub fn index(&self, values: &[f64]) -> Result<usize> {
        if values.len() != self.edges.len() {
            return Err(AlgoError::input(format!(
                "a vector of {} element(s), but the bins are for {}",
                values.len(),
                self.edges.len()
            )));
        }
        let mut index = 0;
        for (v, e) in values.iter().zip(&self.edges).rev() {
            if v.is_nan() {
                return Err(AlgoError::input("NaN cannot be binned"));
            }
            let bin = e.partition_point(|edge| *edge <= *v);
            index = index * (e.len() + 1) + bin;
        }
        Ok(index)
    }

    /// The bin of each element of an index.
    pub fn bins(&self, mut index: usize) -> Vec<usize> {
        self.edges
            .iter()
            .map(|e| {
                let n = e.len() + 1;
                let b = index % n;
                index /= n;
                b
            })
            .collect()
    }
}

impl Discretizer {
    /// The interval of bin `bin` of element `element`, [lo, hi). The two outer bins are open
    /// (−∞ and +∞) in the binning; here they get the width of their inner neighbour (1 when
    /// the element has a single edge), so that a plot or a table of bin centres has somewhere
    /// finite to put them. None when the element or bin does not exist.
    pub fn bin_bounds(&self, element: usize, bin: usize) -> Option<(f64, f64)> {
        let e = self.edges.get(element)?;
        if bin > e.len() {
            return None;
        }
        let width = |i: usize| if e.len() >= 2 { e[i + 1] - e[i] } else { 1.0 };
        Some(match bin {
            0 => (e[0] - width(0), e[0]),
            b if b == e.len() => (e[b - 1], e[b - 1] + width(e.len().saturating_sub(2))),
            b => (e[b - 1], e[b]),
        })
    }

    /// The middle of [`Discretizer::bin_bounds`].
    pub fn bin_centre(&self, element: usize, bin: usize) -> Option<f64> {
        self.bin_bounds(element, bin).map(|(lo, hi)| 0.5 * (lo + hi))
    }
}

/// P(s' | s, a) from the steps of `trajectories` (consecutive (s, a) pairs). A pair never
/// seen keeps its state (P(s | s, a) = 1): the documented prior. With `prior > 0`, seen pairs
/// also get `prior` pseudo-counts of staying.
pub fn transitions_from_counts(
    n_states: usize,
    n_actions: usize,
    trajectories: &[Vec<(usize, usize)>],
    prior: f64,
) -> Result<Vec<(usize, usize, usize, f64)>> {
    if !(prior.is_finite() && prior >= 0.0) {
        return Err(AlgoError::config(format!(
            "the self-transition prior must be ≥ 0, got {prior}"
        )));
    }
    let mut counts: std::collections::BTreeMap<(usize, usize, usize), f64> = Default::default();
    for t in trajectories {
        for w in t.windows(2) {
            let ((s, a), (n, _)) = (w[0], w[1]);
            if s >= n_states || n >= n_states || a >= n_actions {
                return Err(AlgoError::input(format!(
                    "step ({s}, {a}) → {n} is outside {n_states} states × {n_actions} actions"
                )));
            }
            *counts.entry((s, a, n)).or_default() += 1.0;
        }
    }
    let mut totals = vec![0.0; n_states * n_actions];
    for (&(s, a, _), c) in &counts {
        totals[s * n_actions + a] += c;
    }
    let mut out = Vec::with_capacity(counts.len() + n_states * n_actions);
    for s in 0..n_states {
        for a in 0..n_actions {
            let total = totals[s * n_actions + a];
            if total == 0.0 {
                out.push((s, a, s, 1.0));
                continue;
            }
            let denom = total + prior;
            let mut stay = prior / denom;
            for (&(_, _, n), c) in counts.range((s, a, 0)..(s, a, usize::MAX)) {
                if n == s {
                    stay += c / denom;
                } else {
                    out.push((s, a, n, c / denom));
                }
            }
            if stay > 0.0 {
                out.push((s, a, s, stay));
            }
        }
    }
    Ok(out)
}

/// One-hot features of the state bins: feature `offset_i + b` is 1 when element i is in bin b.
/// Returns per-state sparse rows and the feature names (`name=bin`).
pub fn onehot_state_features(d: &Discretizer, names: &[String]) -> (Vec<Vec<(u32, f64)>>, Vec<String>) {
    let cards = d.cardinalities();
    let mut offsets = Vec::with_capacity(cards.len());
    let mut k = 0;
    for c in &cards {
        offsets.push(k);
        k += c;
    }
    let feature_names = cards
        .iter()
        .enumerate()
        .flat_map(|(i, &c)| {
            let name = names.get(i).cloned().unwrap_or_else(|| format!("x{i}"));
            (0..c).map(move |b| format!("{name}=bin{b}"))
        })
        .collect();
    let rows = (0..d.size())
        .map(|s| {
            d.bins(s)
                .iter()
                .enumerate()
                .map(|(i, &b)| ((offsets[i] + b) as u32, 1.0))
                .collect()
        })
        .collect();
    (rows, feature_names)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bin_bounds_and_centres_with_open_outer_bins_given_their_neighbours_width() {
        let d = Discretizer::new(vec![vec![0.0, 1.0, 3.0], vec![5.0]]).unwrap();
        assert_eq!(d.bin_bounds(0, 0), Some((-1.0, 0.0)));
        assert_eq!(d.bin_bounds(0, 1), Some((0.0, 1.0)));
        assert_eq!(d.bin_bounds(0, 2), Some((1.0, 3.0)));
        assert_eq!(d.bin_bounds(0, 3), Some((3.0, 5.0)));
        assert_eq!(d.bin_centre(0, 2), Some(2.0));
        assert_eq!(d.bin_bounds(1, 0), Some((4.0, 5.0)));
        assert_eq!(d.bin_bounds(1, 1), Some((5.0, 6.0)));
        assert_eq!(d.bin_bounds(0, 4), None);
        assert_eq!(d.bin_bounds(2, 0), None);
        // Every value binned by `index` lies in its bin's bounds (the outer ones, near the edges).
        for v in [-0.5, 0.0, 0.5, 1.0, 2.9, 3.0, 4.5] {
            let b = d.bins(d.index(&[v, 5.5]).unwrap())[0];
            let (lo, hi) = d.bin_bounds(0, b).unwrap();
            assert!(lo <= v && v < hi, "{v} in bin {b} = [{lo}, {hi})");
        }
    }

    #[test]
    fn bins_follow_the_mixed_radix_convention() {
        let grid: Vec<Vec<f64>> = (0..5).map(|_| vec![0.5, 1.5, 2.5, 3.5]).collect();
        let d = Discretizer::new(grid).unwrap();
        assert_eq!(d.size(), 3125);
        // The gridworld's own index: rx + 5ry + 25ox + 125oy + 625dir.
        assert_eq!(d.index(&[1.0, 2.0, 3.0, 4.0, 0.0]).unwrap(), 1 + 10 + 75 + 500);
        assert_eq!(d.bins(586), vec![1, 2, 3, 4, 0]);
        assert_eq!(
            d.index(&[-9.0, 9.0, 0.5, 1.49, 2.5]).unwrap(),
            d.index(&[0.0, 4.0, 1.0, 1.0, 3.0]).unwrap()
        );
        assert!(Discretizer::new(vec![vec![1.0, 1.0]]).is_err());
        assert!(d.index(&[0.0]).is_err());
        assert!(d.index(&[f64::NAN, 0.0, 0.0, 0.0, 0.0]).is_err());
    }

    #[test]
    fn counts_become_distributions_and_unseen_pairs_stay() {
        let t = vec![vec![(0, 1), (1, 1), (0, 1), (2, 0)], vec![(0, 1), (1, 0)]];
        let rows = transitions_from_counts(3, 2, &t, 0.0).unwrap();
        let p = |s, a, n| {
            rows.iter()
                .find(|r| (r.0, r.1, r.2) == (s, a, n))
                .map(|r| r.3)
                .unwrap_or(0.0)
        };
        assert!((p(0, 1, 1) - 2.0 / 3.0).abs() < 1e-12 && (p(0, 1, 2) - 1.0 / 3.0).abs() < 1e-12);
        assert_eq!(p(1, 1, 0), 1.0);
        assert_eq!(p(2, 1, 2), 1.0, "unseen pair keeps its state");
        for s in 0..3 {
            for a in 0..2 {
                let total: f64 = rows.iter().filter(|r| r.0 == s && r.1 == a).map(|r| r.3).sum();
                assert!((total - 1.0).abs() < 1e-12);
            }
        }
        let smoothed = transitions_from_counts(3, 2, &t, 1.0).unwrap();
        let stay: f64 = smoothed
            .iter()
            .filter(|r| (r.0, r.1, r.2) == (1, 1, 1))
            .map(|r| r.3)
            .sum();
        assert_eq!(stay, 0.5);
    }

    #[test]
    fn onehot_features_mark_one_bin_per_element() {
        let d = Discretizer::new(vec![vec![0.5], vec![0.5, 1.5]]).unwrap();
        let (rows, names) = onehot_state_features(&d, &["a".into(), "b".into()]);
        assert_eq!(names, vec!["a=bin0", "a=bin1", "b=bin0", "b=bin1", "b=bin2"]);
        assert_eq!(rows[d.index(&[1.0, 2.0]).unwrap()], vec![(1, 1.0), (4, 1.0)]);
    }
}
