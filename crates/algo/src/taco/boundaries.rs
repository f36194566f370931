//! STOP decisions scored against a ground truth: where a per-frame segmentation changes
//! sub-task, and how many decoded boundaries fall near a true one.
//!
//! A *boundary* of a segmentation (one label per frame, e.g. the sketch position) is a frame t
//! whose label differs from frame t + 1's: the sub-task active at t STOPs there and the next one
//! starts at t + 1. A predicted boundary *matches* a true one of the same demonstration when
//! they are at most `tolerance` frames apart, each true boundary matching at most one predicted
//! boundary and vice versa; the matched count is the largest such one-to-one pairing. Then
//! precision = matched / predicted, recall = matched / true, F1 their harmonic mean.

/// The frames t (ascending) where `labels[t] != labels[t + 1]`.
pub fn boundaries(labels: &[usize]) -> Vec<usize> {
    labels
        .windows(2)
        .enumerate()
        .filter(|(_, w)| w[0] != w[1])
        .map(|(t, _)| t)
        .collect()
}

/// The size of the largest one-to-one pairing of `predicted` with `truth` boundaries at most
/// `tolerance` frames apart.
///
/// Greedy in time order is optimal here: every window [p − tol, p + tol] has the same width, so
/// the earliest prediction loses nothing by taking the earliest true boundary it can reach
/// (any later prediction that could use that one can also use every later one the first could).
pub fn matched_boundaries(predicted: &[usize], truth: &[usize], tolerance: usize) -> usize {
    let mut predicted = predicted.to_vec();
    let mut truth = truth.to_vec();
    predicted.sort_unstable();
    truth.sort_unstable();
    let mut next = 0;
    let mut matched = 0;
    for p in predicted {
        // True boundaries too early for this prediction are too early for every later one.
        while next < truth.len() && truth[next] + tolerance < p {
            next += 1;
        }
        if next < truth.len() && truth[next] <= p + tolerance {
            matched += 1;
            next += 1;
        }
    }
    matched
}

/// Boundary counts, summed over demonstrations (pooled, so a demonstration with many
/// boundaries weighs more).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BoundaryCounts {
    pub predicted: usize,
    pub truth: usize,
    pub matched: usize,
}

impl std::ops::Add for BoundaryCounts {
    type Output = BoundaryCounts;

    fn add(self, other: BoundaryCounts) -> BoundaryCounts {
        BoundaryCounts {
            predicted: self.predicted + other.predicted,
            truth: self.truth + other.truth,
            matched: self.matched + other.matched,
        }
    }
}

impl BoundaryCounts {
    /// The counts of one demonstration's decoded segmentation against its ground truth.
    pub fn of(decoded: &[usize], truth: &[usize], tolerance: usize) -> BoundaryCounts {
        let (p, t) = (boundaries(decoded), boundaries(truth));
        BoundaryCounts {
            predicted: p.len(),
            truth: t.len(),
            matched: matched_boundaries(&p, &t, tolerance),
        }
    }

    /// matched / predicted; None when nothing was predicted (no ratio to give, not 0).
    pub fn precision(&self) -> Option<f64> {
        (self.predicted > 0).then(|| self.matched as f64 / self.predicted as f64)
    }

    /// matched / true; None when there is no true boundary.
    pub fn recall(&self) -> Option<f64> {
        (self.truth > 0).then(|| self.matched as f64 / self.truth as f64)
    }

    /// 2PR / (P + R), 0 when both are 0; None when either is undefined.
    pub fn f1(&self) -> Option<f64> {
        let (p, r) = (self.precision()?, self.recall()?);
        Some(if p + r == 0.0 { 0.0 } else { 2.0 * p * r / (p + r) })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg(seed: &mut u64) -> u64 {
        *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        *seed >> 33
    }

    /// The largest pairing by trying every assignment: each predicted boundary takes one unused
    /// true boundary within the tolerance, or none.
    fn brute_force(predicted: &[usize], truth: &[usize], tolerance: usize, used: &mut Vec<bool>) -> usize {
        let Some((&p, rest)) = predicted.split_first() else {
            return 0;
        };
        let mut best = brute_force(rest, truth, tolerance, used);
        for j in 0..truth.len() {
            if !used[j] && p.abs_diff(truth[j]) <= tolerance {
                used[j] = true;
                best = best.max(1 + brute_force(rest, truth, tolerance, used));
                used[j] = false;
            }
        }
        best
    }

    #[test]
    fn boundaries_are_the_frames_before_a_change() {
        assert_eq!(boundaries(&[0, 0, 1, 1, 1, 2]), vec![1, 4]);
        assert_eq!(
            boundaries(&[0, 1, 0]),
            vec![0, 1],
            "a decoding that goes back changes twice"
        );
        assert!(boundaries(&[3, 3, 3]).is_empty());
        assert!(boundaries(&[]).is_empty());
    }

    #[test]
    fn greedy_matching_is_the_largest_pairing_on_every_small_case() {
        let mut seed = 7;
        for case in 0..3000 {
            let pick = |seed: &mut u64| -> Vec<usize> {
                let n = (lcg(seed) % 5) as usize;
                let mut v: Vec<usize> = (0..n).map(|_| (lcg(seed) % 10) as usize).collect();
                v.sort_unstable();
                v.dedup();
                v
            };
            let (p, t) = (pick(&mut seed), pick(&mut seed));
            let tolerance = (case % 3) as usize;
            let brute = brute_force(&p, &t, tolerance, &mut vec![false; t.len()]);
            assert_eq!(
                matched_boundaries(&p, &t, tolerance),
                brute,
                "{p:?} vs {t:?} ±{tolerance}"
            );
        }
    }

    #[test]
    fn one_true_boundary_matches_one_prediction_only() {
        // Two predictions around one true boundary: one match.
        assert_eq!(matched_boundaries(&[4, 6], &[5], 1), 1);
        // A prediction between two true boundaries takes one; the other is missed.
        assert_eq!(matched_boundaries(&[5], &[4, 6], 1), 1);
        // Greedy must not take 5 for the prediction at 4 when 3 is free.
        assert_eq!(matched_boundaries(&[4, 6], &[3, 5], 1), 2);
        assert_eq!(matched_boundaries(&[2], &[4], 1), 0);
        assert_eq!(matched_boundaries(&[2], &[4], 2), 1);
    }

    #[test]
    fn precision_recall_and_f1_are_absent_without_boundaries() {
        let c = BoundaryCounts::of(&[0, 0, 1, 1, 2, 2], &[0, 1, 1, 1, 1, 2], 1);
        // Decoded boundaries 1, 3; true 0, 4: 1↔0 and 3↔4 both within one frame.
        assert_eq!(
            c,
            BoundaryCounts {
                predicted: 2,
                truth: 2,
                matched: 2
            }
        );
        let c = BoundaryCounts::of(&[0, 0, 0, 1, 1, 1, 1, 2], &[0, 1, 1, 1, 1, 1, 2, 2], 1);
        assert_eq!(
            c,
            BoundaryCounts {
                predicted: 2,
                truth: 2,
                matched: 1
            }
        );
        assert_eq!((c.precision(), c.recall(), c.f1()), (Some(0.5), Some(0.5), Some(0.5)));
        let none = BoundaryCounts::of(&[1, 1, 1], &[0, 0, 1], 1);
        assert_eq!((none.precision(), none.recall(), none.f1()), (None, Some(0.0), None));
        let missed = BoundaryCounts {
            predicted: 3,
            truth: 2,
            matched: 0,
        };
        assert_eq!(missed.f1(), Some(0.0));
        assert_eq!(
            c + missed,
            BoundaryCounts {
                predicted: 5,
                truth: 4,
                matched: 1
            }
        );
    }
}
