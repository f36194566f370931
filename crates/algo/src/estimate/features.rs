//! State features of an MDP estimated from demonstrations, as the user chooses them: one-hot
//! codes over the bins of some state elements (jointly when several), the centre of an
//! element's bin, and per-state values such as a recorded column's mean over the frames that
//! fall in each state.
//!
//! Why standardise the numeric ones: IRL's gradient is μ^π − μ̃ per feature, so a feature in
//! millimetres gets a step a thousand times that of one in metres from the same learning rate.
//! Centres and values are shifted and scaled to mean 0 and standard deviation 1 over the
//! demonstrations' frames (each state weighted by how many frames fall in it), which leaves the
//! policies the features can express unchanged and makes one learning rate fit all.

use super::Discretizer;
use crate::{AlgoError, Result};

/// One feature group.
#[derive(Debug, Clone, PartialEq)]
pub enum StateFeature {
    /// Indicators of the joint bins of these elements: one feature per combination of their
    /// bins, first element fastest.
    Onehot(Vec<usize>),
    /// The centre of the element's bin ([`Discretizer::bin_centre`]), standardised.
    Centre(usize),
    /// One value per state (e.g. a column's mean per state, see [`per_state_means`]),
    /// standardised.
    Values { name: String, values: Vec<f64> },
}

/// Per-state sparse feature rows and the features' names.
#[derive(Debug, Clone, PartialEq)]
pub struct StateFeatures {
    pub rows: Vec<Vec<(u32, f64)>>,
    pub names: Vec<String>,
}

/// The features of every state of `d` for `specs`, in order. `names` are the state elements'
/// names; `visits` how many demonstration frames fall in each state (the weights of the
/// standardisation). A numeric feature that is the same in every visited state cannot tell
/// states apart and is an error naming it.
pub fn state_features(
    d: &Discretizer,
    names: &[String],
    specs: &[StateFeature],
    visits: &[f64],
) -> Result<StateFeatures> {
    if visits.len() != d.size() {
        return Err(AlgoError::input(format!(
            "{} visit counts for {} states",
            visits.len(),
            d.size()
        )));
    }
    let name_of = |i: usize| names.get(i).cloned().unwrap_or_else(|| format!("x{i}"));
    let cards = d.cardinalities();
    let bins: Vec<Vec<usize>> = (0..d.size()).map(|s| d.bins(s)).collect();
    let mut rows: Vec<Vec<(u32, f64)>> = vec![Vec::new(); d.size()];
    let mut out_names = Vec::new();
    for spec in specs {
        let offset = out_names.len() as u32;
        match spec {
            StateFeature::Onehot(elements) => {
                if elements.is_empty() || elements.iter().any(|&i| i >= cards.len()) {
                    return Err(AlgoError::config(format!(
                        "a one-hot feature needs elements among the state's {}, got {elements:?}",
                        cards.len()
                    )));
                }
                let combos: usize = elements.iter().map(|&i| cards[i]).product();
                for c in 0..combos {
                    let mut rest = c;
                    let label: Vec<String> = elements
                        .iter()
                        .map(|&i| {
                            let b = rest % cards[i];
                            rest /= cards[i];
                            format!("{}=bin{b}", name_of(i))
                        })
                        .collect();
                    out_names.push(label.join(","));
                }
                for (s, row) in rows.iter_mut().enumerate() {
                    let mut k = 0;
                    for &i in elements.iter().rev() {
                        k = k * cards[i] + bins[s][i];
                    }
                    row.push((offset + k as u32, 1.0));
                }
            }
            StateFeature::Centre(i) => {
                let i = *i;
                if i >= cards.len() {
                    return Err(AlgoError::config(format!(
                        "a bin-centre feature of element {i}, but the state has {}",
                        cards.len()
                    )));
                }
                let values: Vec<f64> = (0..d.size())
                    .map(|s| d.bin_centre(i, bins[s][i]).expect("bin of the discretizer"))
                    .collect();
                let name = format!("centre({})", name_of(i));
                push_standardised(&mut rows, offset, &values, visits, &name)?;
                out_names.push(name);
            }
            StateFeature::Values { name, values } => {
                if values.len() != d.size() {
                    return Err(AlgoError::input(format!(
                        "feature `{name}`: {} values for {} states",
                        values.len(),
                        d.size()
                    )));
                }
                push_standardised(&mut rows, offset, values, visits, name)?;
                out_names.push(name.clone());
            }
        }
    }
    Ok(StateFeatures { rows, names: out_names })
}

/// Appends feature `k` = (v − mean) / sd, the moments weighted by `visits`; zeros are left out
/// of the sparse rows.
fn push_standardised(rows: &mut [Vec<(u32, f64)>], k: u32, values: &[f64], visits: &[f64], name: &str) -> Result<()> {
    let total: f64 = visits.iter().sum();
    if total.is_nan() || total <= 0.0 {
        return Err(AlgoError::input("no demonstration frame falls in any state"));
    }
    if let Some(s) = values.iter().position(|v| !v.is_finite()) {
        return Err(AlgoError::input(format!("feature `{name}` is not finite in state {s}")));
    }
    let mean = values.iter().zip(visits).map(|(v, w)| v * w).sum::<f64>() / total;
    let var = values
        .iter()
        .zip(visits)
        .map(|(v, w)| w * (v - mean).powi(2))
        .sum::<f64>()
        / total;
    let sd = var.sqrt();
    if sd.is_nan() || sd <= 1e-12 * mean.abs().max(1.0) {
        return Err(AlgoError::input(format!(
            "feature `{name}` is the same ({mean}) in every state the demonstrations visit, so it cannot tell them apart; drop it"
        )));
    }
    for (row, v) in rows.iter_mut().zip(values) {
        let z = (v - mean) / sd;
        if z != 0.0 {
            row.push((k, z));
        }
    }
    Ok(())
}

/// The mean of each of `width` values per state over the frames in that state: `states[f]` is
/// frame f's state, `values[f * width + j]` its j-th value. A state no frame falls in gets the
/// mean over all frames (the least informative guess). Returns `[j][s]`.
pub fn per_state_means(n_states: usize, states: &[usize], values: &[f64], width: usize) -> Result<Vec<Vec<f64>>> {
    if width == 0 || values.len() != states.len() * width {
        return Err(AlgoError::input(format!(
            "{} values for {} frames of width {width}",
            values.len(),
            states.len()
        )));
    }
    if states.is_empty() {
        return Err(AlgoError::input("no frames to average"));
    }
    let mut sums = vec![vec![0.0; n_states]; width];
    let mut counts = vec![0.0; n_states];
    for (f, &s) in states.iter().enumerate() {
        if s >= n_states {
            return Err(AlgoError::input(format!("frame {f} is in state {s} of {n_states}")));
        }
        counts[s] += 1.0;
        for (j, sum) in sums.iter_mut().enumerate() {
            sum[s] += values[f * width + j];
        }
    }
    let n = states.len() as f64;
    Ok(sums
        .into_iter()
        .map(|sum| {
            let overall = sum.iter().sum::<f64>() / n;
            sum.iter()
                .zip(&counts)
                .map(|(t, &c)| if c > 0.0 { t / c } else { overall })
                .collect()
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn d() -> Discretizer {
        // a: 2 bins, b: 3 bins → 6 states, a fastest.
        Discretizer::new(vec![vec![0.5], vec![0.5, 1.5]]).unwrap()
    }

    fn dense(f: &StateFeatures, s: usize) -> Vec<f64> {
        let mut v = vec![0.0; f.names.len()];
        for &(k, x) in &f.rows[s] {
            v[k as usize] = x;
        }
        v
    }

    #[test]
    fn joint_onehot_marks_exactly_the_states_combination() {
        let d = d();
        let names = ["a".to_string(), "b".to_string()];
        let f = state_features(&d, &names, &[StateFeature::Onehot(vec![1, 0])], &[1.0; 6]).unwrap();
        assert_eq!(f.names.len(), 6);
        assert_eq!(f.names[0], "b=bin0,a=bin0");
        assert_eq!(f.names[1], "b=bin1,a=bin0");
        assert_eq!(f.names[3], "b=bin0,a=bin1");
        // Brute force: every state has exactly one 1, and it is the one whose name its bins spell.
        for s in 0..6 {
            let v = dense(&f, s);
            assert_eq!(v.iter().filter(|x| **x == 1.0).count(), 1);
            let bins = d.bins(s);
            let k = v.iter().position(|x| *x == 1.0).unwrap();
            assert_eq!(f.names[k], format!("b=bin{},a=bin{}", bins[1], bins[0]));
        }
    }

    #[test]
    fn centres_and_values_are_standardised_over_the_visited_frames() {
        let d = d();
        let visits = [3.0, 0.0, 1.0, 0.0, 0.0, 2.0];
        let per_state: Vec<f64> = (0..6).map(|s| s as f64 * 10.0).collect();
        let specs = [
            StateFeature::Centre(1),
            StateFeature::Values {
                name: "v".into(),
                values: per_state.clone(),
            },
        ];
        let f = state_features(&d, &["a".into(), "b".into()], &specs, &visits).unwrap();
        assert_eq!(f.names, vec!["centre(b)", "v"]);
        for k in 0..2 {
            let z: Vec<f64> = (0..6).map(|s| dense(&f, s)[k]).collect();
            let total: f64 = visits.iter().sum();
            let mean = z.iter().zip(&visits).map(|(z, w)| z * w).sum::<f64>() / total;
            let var = z.iter().zip(&visits).map(|(z, w)| w * (z - mean).powi(2)).sum::<f64>() / total;
            assert!(
                mean.abs() < 1e-12 && (var - 1.0).abs() < 1e-12,
                "feature {k}: {mean} {var}"
            );
        }
        // An affine map of the raw values: the order of states is kept.
        let z: Vec<f64> = (0..6).map(|s| dense(&f, s)[1]).collect();
        assert!(z.windows(2).all(|w| w[0] < w[1]));
        // b's bin centres: bin 0 = [-0.5, 0.5), bin 1 = [0.5, 1.5), bin 2 = [1.5, 2.5).
        let raw = |s: usize| d.bin_centre(1, d.bins(s)[1]).unwrap();
        assert_eq!((raw(0), raw(2), raw(5)), (0.0, 1.0, 2.0));
    }

    #[test]
    fn a_feature_constant_over_the_visited_states_is_refused_by_name() {
        let d = d();
        // Only states with b in bin 0 are visited: centre(b) is constant there.
        let visits = [1.0, 1.0, 0.0, 0.0, 0.0, 0.0];
        let e = state_features(&d, &["a".into(), "b".into()], &[StateFeature::Centre(1)], &visits).unwrap_err();
        assert!(e.to_string().contains("`centre(b)`"), "{e}");
        assert!(state_features(&d, &[], &[StateFeature::Onehot(vec![2])], &[1.0; 6]).is_err());
    }

    #[test]
    fn per_state_means_average_the_frames_of_each_state_and_fill_unseen_ones() {
        let states = [0, 2, 0, 1];
        let values = [1.0, 10.0, 3.0, 20.0, 5.0, 30.0, 7.0, 40.0];
        let m = per_state_means(4, &states, &values, 2).unwrap();
        assert_eq!(m[0], vec![3.0, 7.0, 3.0, 4.0]);
        assert_eq!(m[1], vec![20.0, 40.0, 20.0, 25.0]);
        assert!(per_state_means(4, &states, &values[..7], 2).is_err());
        assert!(per_state_means(2, &states, &values, 2).is_err());
    }
}
