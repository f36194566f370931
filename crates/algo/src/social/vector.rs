//! The fixed-length observation of eq 5.1 (thesis §5.3.1), the input of the GBR and LSTM-only
//! baselines: K people, each `(ρ, φ, ρ̇, φ̇, primary, valid)`, so `6·K` numbers; and its
//! stacking over the T most recent steps (GBR: K = 4, T = 5, 120 numbers).
//!
//! # The rules, from the thesis' text
//!
//! - "the first person is the primary interaction target" (§5.2.3, the o_t above eq 5.1) and
//!   "if the number of people in the data is more than K, only the K closest are kept" (§5.3.1):
//!   people are ordered primaries first, then by ascending ρ (ties keep the tracker's order), and
//!   the first K are kept — so a tracked primary is never dropped for a nearer bystander.
//! - Each kept person: `[ρ, φ, ρ̇, φ̇, primary (1/0), valid = 1]`; the remaining slots are all
//!   zeros (valid = 0), eq 5.1's validity bit. People with a non-finite field are not valid
//!   detections and are skipped.
//! - Stacking: T blocks of `6·K`, **oldest first**: `[o_{t−T+1}, …, o_{t−1}, o_t]`. Before the
//!   episode's first frame the first frame is repeated (not zeros: a zero block would claim that
//!   nobody was there, which the tracker never said).

use super::Person;
use crate::{AlgoError, Result};

/// Numbers per person: ρ, φ, ρ̇, φ̇, primary, valid.
pub const FEATURES: usize = 6;

/// The thesis' GBR sizes: K = 4 people, T = 5 steps.
pub const GBR_PEOPLE: usize = 4;
pub const GBR_STEPS: usize = 5;

/// The people kept for the vector, in order (primaries first, then nearest first).
pub fn kept(people: &[Person], k: usize) -> Vec<Person> {
    let mut v: Vec<Person> = people
        .iter()
        .filter(|p| [p.rho, p.phi, p.rho_dot, p.phi_dot].iter().all(|x| x.is_finite()))
        .copied()
        .collect();
    // Stable: equal keys keep the tracker's order.
    v.sort_by(|a, b| b.primary.cmp(&a.primary).then(a.rho.total_cmp(&b.rho)));
    v.truncate(k);
    v
}

/// Writes the `FEATURES · k` numbers of one step into `out` (which must be that long).
pub fn write_step(people: &[Person], k: usize, out: &mut [f32]) -> Result<()> {
    if out.len() != FEATURES * k {
        return Err(AlgoError::input(format!(
            "vector: the output holds {} numbers, not {FEATURES}·K = {}",
            out.len(),
            FEATURES * k
        )));
    }
    out.iter_mut().for_each(|x| *x = 0.0);
    for (slot, p) in out.chunks_exact_mut(FEATURES).zip(kept(people, k)) {
        slot.copy_from_slice(&[
            p.rho,
            p.phi,
            p.rho_dot,
            p.phi_dot,
            if p.primary { 1.0 } else { 0.0 },
            1.0,
        ]);
    }
    Ok(())
}

/// The vector of one step: `FEATURES · k` numbers.
pub fn step(people: &[Person], k: usize) -> Vec<f32> {
    let mut out = vec![0.0; FEATURES * k];
    // The length is right by construction.
    let _ = write_step(people, k, &mut out);
    out
}

/// One row per frame of an episode: the stacked vectors of the `t` most recent steps (oldest
/// first, the first frame repeated before the start), `t · FEATURES · k` numbers per row, rows
/// concatenated (row-major `[frames, t·6·k]`).
pub fn stacked(episode: &[Vec<Person>], k: usize, t: usize) -> Result<Vec<f32>> {
    if k == 0 || t == 0 {
        return Err(AlgoError::config(format!(
            "vector: K (people) and T (steps) must be ≥ 1; got K = {k}, T = {t}"
        )));
    }
    let width = FEATURES * k;
    let steps: Vec<Vec<f32>> = episode.iter().map(|p| step(p, k)).collect();
    let mut out = Vec::with_capacity(episode.len() * t * width);
    for frame in 0..episode.len() {
        for back in (0..t).rev() {
            out.extend_from_slice(&steps[frame.saturating_sub(back)]);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(rho: f32, primary: bool) -> Person {
        Person {
            rho,
            phi: rho / 10.0,
            rho_dot: -rho,
            phi_dot: 2.0 * rho,
            primary,
        }
    }

    #[test]
    fn primaries_first_then_the_nearest_padded_with_invalid_zeros() {
        let people = [p(3.0, false), p(5.0, true), p(1.0, false), p(2.0, false), p(0.5, false)];
        let v = step(&people, 4);
        #[rustfmt::skip]
        let want = vec![
            5.0, 0.5, -5.0, 10.0, 1.0, 1.0,
            0.5, 0.05, -0.5, 1.0, 0.0, 1.0,
            1.0, 0.1, -1.0, 2.0, 0.0, 1.0,
            2.0, 0.2, -2.0, 4.0, 0.0, 1.0,
        ];
        assert_eq!(v, want);
        // Two people for K = 3: one slot of zeros with valid = 0.
        let v = step(&[p(2.0, false), p(1.0, false)], 3);
        assert_eq!(&v[12..], &[0.0; 6]);
        assert_eq!((v[0], v[5], v[6], v[11]), (1.0, 1.0, 2.0, 1.0));
        // A broken detection is skipped.
        let mut bad = p(0.1, false);
        bad.phi = f32::NAN;
        assert_eq!(step(&[bad, p(1.0, false)], 1), step(&[p(1.0, false)], 1));
        assert!(write_step(&[], 2, &mut [0.0; 5])
            .unwrap_err()
            .to_string()
            .contains("12"));
    }

    #[test]
    fn stacking_is_oldest_first_and_repeats_the_first_frame() {
        let episode = vec![vec![p(1.0, false)], vec![], vec![p(3.0, true)]];
        let rows = stacked(&episode, 1, 2).unwrap();
        let (a, empty, c) = (step(&episode[0], 1), vec![0.0; 6], step(&episode[2], 1));
        let want: Vec<f32> = [&a, &a, &a, &empty, &empty, &c]
            .iter()
            .flat_map(|v| v.iter().copied())
            .collect();
        assert_eq!(rows, want);
        // The thesis' GBR input: 120 numbers per frame.
        let rows = stacked(&episode, GBR_PEOPLE, GBR_STEPS).unwrap();
        assert_eq!(rows.len(), 3 * 120);
        assert_eq!(&rows[0..24], &rows[4 * 24..5 * 24]);
        assert!(stacked(&episode, 0, 5).unwrap_err().to_string().contains("K"));
    }
}
