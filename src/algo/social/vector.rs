//! The fixed-length vector of thesis eq 5.1, the input of the GBR and LSTM-only baselines: at
//! each step the K people closest to the robot (by ρ), each as (ρ, φ, ρ̇, φ̇, primary, valid),
//! zero-padded with valid = 0 when fewer are tracked; T such steps stacked, oldest first, the
//! steps before an episode's first padded the same way.

use super::Person;

/// Features per person: ρ, φ, ρ̇, φ̇, primary, valid.
pub const PER_PERSON: usize = 6;

/// One step's K × 6 block.
pub fn step_features(people: &[Person], k: usize) -> Vec<f32> {
    let mut nearest: Vec<&Person> = people.iter().collect();
    // Stable on ties, so equal ranges keep the tracker's order.
    nearest.sort_by(|a, b| a.rho.total_cmp(&b.rho));
    let mut out = vec![0.0; k * PER_PERSON];
    for (slot, p) in out.chunks_mut(PER_PERSON).zip(nearest) {
        slot.copy_from_slice(&[p.rho, p.phi, p.rho_dot, p.phi_dot, p.primary as u8 as f32, 1.0]);
    }
    out
}

/// The vector of every step of one episode: row j stacks the blocks of steps j−T+1 … j.
pub fn episode_vectors(steps: &[Vec<Person>], k: usize, t: usize) -> Result<Vec<Vec<f32>>, String> {
    if k == 0 || t == 0 {
        return Err(format!(
            "eq 5.1 vector: `k` = {k} and `t` = {t} must both be at least 1"
        ));
    }
    let blocks: Vec<Vec<f32>> = steps.iter().map(|s| step_features(s, k)).collect();
    let width = k * PER_PERSON;
    Ok((0..steps.len())
        .map(|j| {
            let mut row = vec![0.0; t * width];
            for (lag, slot) in row.chunks_mut(width).rev().enumerate() {
                if let Some(b) = j.checked_sub(lag).map(|i| &blocks[i]) {
                    slot.copy_from_slice(b);
                }
            }
            row
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(rho: f32, primary: bool) -> Person {
        Person {
            rho,
            phi: rho / 10.0,
            rho_dot: -rho,
            phi_dot: 0.5,
            primary,
        }
    }

    #[test]
    fn keeps_the_k_closest_in_order_of_range_and_pads() {
        let step = step_features(&[p(3.0, false), p(1.0, true), p(2.0, false)], 2);
        assert_eq!(step, vec![1.0, 0.1, -1.0, 0.5, 1.0, 1.0, 2.0, 0.2, -2.0, 0.5, 0.0, 1.0]);
        let padded = step_features(&[p(1.5, false)], 3);
        assert_eq!(&padded[..6], &[1.5, 0.15, -1.5, 0.5, 0.0, 1.0]);
        assert!(padded[6..].iter().all(|&x| x == 0.0), "absent people: zeros, valid = 0");
    }

    #[test]
    fn stacks_t_steps_oldest_first_padding_before_the_start() {
        let steps = vec![vec![p(1.0, false)], vec![], vec![p(2.0, true), p(4.0, false)]];
        let rows = episode_vectors(&steps, 1, 2).unwrap();
        assert_eq!(rows.len(), 3);
        let block = |r: &[f32], i: usize| r[i * 6..(i + 1) * 6].to_vec();
        assert_eq!(block(&rows[0], 0), vec![0.0; 6], "before the first step");
        assert_eq!(block(&rows[0], 1), step_features(&steps[0], 1));
        assert_eq!(block(&rows[1], 0), step_features(&steps[0], 1));
        assert_eq!(block(&rows[1], 1), vec![0.0; 6], "no one tracked");
        assert_eq!(block(&rows[2], 0), vec![0.0; 6]);
        assert_eq!(block(&rows[2], 1), step_features(&steps[2], 1));
        assert_eq!(
            episode_vectors(&steps, 4, 5).unwrap()[0].len(),
            120,
            "eq 5.1: 4 × 6 × 5"
        );
        assert!(episode_vectors(&steps, 0, 5).unwrap_err().contains("`k`"));
    }
}
