//! Regression scores per output element and overall.
//!
//! Per element j over n rows: MSE_j = Σ (ŷ − y)² / n, MAE_j = Σ |ŷ − y| / n and
//! R²_j = 1 − SS_res,j / SS_tot,j with SS_tot,j = Σ (y − ȳ_j)² (`None` when SS_tot,j = 0: R² is
//! undefined on a constant target). Overall ("all"): MSE and MAE are the means over the
//! elements (= the pooled means, every element having n rows); R² is pooled,
//! 1 − Σ_j SS_res,j / Σ_j SS_tot,j, each element about its own mean. All sums in f64.

/// The scores of one element, or of all of them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Score {
    pub mse: f64,
    pub mae: f64,
    pub r2: Option<f64>,
    pub rows: usize,
}

/// Per-element scores, then the overall one, of `pred` against `truth` (both `rows × outputs`,
/// row-major) over the rows `keep` marks; `None` when it marks none.
pub fn scores(pred: &[f32], truth: &[f32], outputs: usize, keep: &[bool]) -> Option<(Vec<Score>, Score)> {
    let n = keep.iter().filter(|k| **k).count();
    if n == 0 || outputs == 0 {
        return None;
    }
    let rows = || {
        keep.iter().enumerate().filter(|(_, k)| **k).map(|(i, _)| {
            (
                &pred[i * outputs..(i + 1) * outputs],
                &truth[i * outputs..(i + 1) * outputs],
            )
        })
    };
    let mut mean = vec![0.0f64; outputs];
    for (_, y) in rows() {
        for (m, &v) in mean.iter_mut().zip(y) {
            *m += f64::from(v);
        }
    }
    mean.iter_mut().for_each(|m| *m /= n as f64);
    let (mut res, mut abs, mut tot) = (vec![0.0f64; outputs], vec![0.0f64; outputs], vec![0.0f64; outputs]);
    for (p, y) in rows() {
        for j in 0..outputs {
            let e = f64::from(p[j]) - f64::from(y[j]);
            res[j] += e * e;
            abs[j] += e.abs();
            tot[j] += (f64::from(y[j]) - mean[j]).powi(2);
        }
    }
    let r2 = |res: f64, tot: f64| (tot > 0.0).then(|| 1.0 - res / tot);
    let per: Vec<Score> = (0..outputs)
        .map(|j| Score {
            mse: res[j] / n as f64,
            mae: abs[j] / n as f64,
            r2: r2(res[j], tot[j]),
            rows: n,
        })
        .collect();
    let all = Score {
        mse: per.iter().map(|s| s.mse).sum::<f64>() / outputs as f64,
        mae: per.iter().map(|s| s.mae).sum::<f64>() / outputs as f64,
        r2: r2(res.iter().sum(), tot.iter().sum()),
        rows: n,
    };
    Some((per, all))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scores_are_the_hand_computed_ones() {
        // Three kept rows of two outputs, one row left out.
        let truth = [1.0f32, 0.0, 2.0, 0.0, 3.0, 0.0, 100.0, 100.0];
        let pred = [1.5f32, 1.0, 2.0, -1.0, 2.0, 0.0, 0.0, 0.0];
        let keep = [true, true, true, false];
        let (per, all) = scores(&pred, &truth, 2, &keep).unwrap();
        // Element 0: errors 0.5, 0, −1 → MSE 1.25/3, MAE 1.5/3; ȳ = 2, SS_tot = 2.
        assert!((per[0].mse - 1.25 / 3.0).abs() < 1e-12);
        assert!((per[0].mae - 0.5).abs() < 1e-12);
        assert!((per[0].r2.unwrap() - (1.0 - 1.25 / 2.0)).abs() < 1e-12);
        // Element 1: a constant target: R² undefined.
        assert!((per[1].mse - 2.0 / 3.0).abs() < 1e-12);
        assert_eq!(per[1].r2, None);
        assert!((all.mse - (1.25 + 2.0) / 6.0).abs() < 1e-12);
        assert!((all.mae - (1.5 + 2.0) / 6.0).abs() < 1e-12);
        // Pooled: 1 − (1.25 + 2) / (2 + 0).
        assert!((all.r2.unwrap() - (1.0 - 3.25 / 2.0)).abs() < 1e-12);
        assert_eq!(all.rows, 3);
        assert!(scores(&pred, &truth, 2, &[false; 4]).is_none());
    }

    #[test]
    fn scores_agree_with_brute_force_on_random_data() {
        let mut state = 7u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 40) as f32 / (1u64 << 24) as f32) - 0.5
        };
        let (n, m) = (50, 3);
        let truth: Vec<f32> = (0..n * m).map(|_| next()).collect();
        let pred: Vec<f32> = (0..n * m).map(|_| next()).collect();
        let keep: Vec<bool> = (0..n).map(|i| i % 3 != 0).collect();
        let (per, all) = scores(&pred, &truth, m, &keep).unwrap();
        for j in 0..m {
            let idx: Vec<usize> = (0..n).filter(|&i| keep[i]).collect();
            let ys: Vec<f64> = idx.iter().map(|&i| truth[i * m + j] as f64).collect();
            let ps: Vec<f64> = idx.iter().map(|&i| pred[i * m + j] as f64).collect();
            let k = ys.len() as f64;
            let ybar = ys.iter().sum::<f64>() / k;
            let mse = ys.iter().zip(&ps).map(|(y, p)| (p - y) * (p - y)).sum::<f64>() / k;
            let mae = ys.iter().zip(&ps).map(|(y, p)| (p - y).abs()).sum::<f64>() / k;
            let r2 = 1.0 - mse * k / ys.iter().map(|y| (y - ybar) * (y - ybar)).sum::<f64>();
            assert!((per[j].mse - mse).abs() < 1e-12 && (per[j].mae - mae).abs() < 1e-12);
            assert!((per[j].r2.unwrap() - r2).abs() < 1e-9);
        }
        assert!((all.mse - per.iter().map(|s| s.mse).sum::<f64>() / 3.0).abs() < 1e-12);
    }
}
