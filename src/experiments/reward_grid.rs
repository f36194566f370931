//! A learned reward over two chosen state variables: for each pair of their bins, the mean of
//! the per-state reward over every bin of the other variables (uniformly: the reward the state
//! variables' combination carries, not how often the demonstrations were there), with the
//! bins' bounds as the cells' edges.

use lfdpipe_algo::estimate::Discretizer;

/// `values[j * nx + i]`: x variable in bin i, y variable in bin j.
#[derive(Debug, Clone, PartialEq)]
pub struct RewardGrid {
    pub x_edges: Vec<f64>,
    pub y_edges: Vec<f64>,
    pub values: Vec<Option<f64>>,
}

/// The edges of element `e`'s bins, the outer ones closed as [`Discretizer::bin_bounds`] does.
fn cell_edges(states: &Discretizer, e: usize) -> Vec<f64> {
    let n = states.cardinalities()[e];
    let mut edges: Vec<f64> = (0..n).map(|b| states.bin_bounds(e, b).expect("bin").0).collect();
    edges.push(states.bin_bounds(e, n - 1).expect("bin").1);
    edges
}

/// The grid of `reward` (one value per state) over elements `x` and `y` (`y` = None: one row).
pub fn reward_grid(states: &Discretizer, reward: &[f64], x: usize, y: Option<usize>) -> Result<RewardGrid, String> {
    let elements = states.cardinalities().len();
    if reward.len() != states.size() || x >= elements || y.is_some_and(|y| y >= elements || y == x) {
        return Err(format!(
            "a reward grid over elements {x} and {y:?} of {elements}, with {} rewards for {} states",
            reward.len(),
            states.size()
        ));
    }
    let x_edges = cell_edges(states, x);
    let y_edges = y.map_or(vec![0.0, 1.0], |y| cell_edges(states, y));
    let nx = x_edges.len() - 1;
    let mut sums = vec![0.0; nx * (y_edges.len() - 1)];
    let mut counts = vec![0usize; sums.len()];
    for (s, r) in reward.iter().enumerate() {
        let bins = states.bins(s);
        let cell = y.map_or(0, |y| bins[y]) * nx + bins[x];
        sums[cell] += r;
        counts[cell] += 1;
    }
    let values = sums
        .iter()
        .zip(&counts)
        .map(|(s, &c)| (c > 0).then(|| s / c as f64))
        .collect();
    Ok(RewardGrid {
        x_edges,
        y_edges,
        values,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_cell_is_the_mean_over_the_other_variables_bins() {
        // Three elements: a (2 bins), b (3 bins), c (2 bins); 12 states, a fastest.
        let d = Discretizer::new(vec![vec![0.5], vec![0.5, 1.5], vec![10.0]]).unwrap();
        let reward: Vec<f64> = (0..12).map(|s| (s * s) as f64).collect();
        let g = reward_grid(&d, &reward, 1, Some(0)).unwrap();
        assert_eq!(g.x_edges, vec![-0.5, 0.5, 1.5, 2.5]);
        assert_eq!(g.y_edges, vec![-0.5, 0.5, 1.5]);
        // Brute force over every state.
        for j in 0..2 {
            for i in 0..3 {
                let cell: Vec<f64> = (0..12)
                    .filter(|&s| d.bins(s)[1] == i && d.bins(s)[0] == j)
                    .map(|s| reward[s])
                    .collect();
                let want = cell.iter().sum::<f64>() / cell.len() as f64;
                assert_eq!(g.values[j * 3 + i], Some(want));
            }
        }
        let row = reward_grid(&d, &reward, 2, None).unwrap();
        assert_eq!(row.values.len(), 2);
        assert!(reward_grid(&d, &reward, 1, Some(1)).is_err());
        assert!(reward_grid(&d, &reward[..5], 0, None).is_err());
    }
}
