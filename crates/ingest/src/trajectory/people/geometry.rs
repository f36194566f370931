//! The geometry of tracked people, in the robot frame (x forward, y left): a position's range
//! and bearing, their rates from a velocity or from the same track in consecutive tracker
//! messages, and ids for detections that come without (nearest neighbour within a gate).
//! Pure functions over f64; no Arrow, no files.
//!
//! Conventions (README "[people]"):
//! - ρ = √(x² + y²), the distance in the robot's ground plane from the robot frame's origin
//!   (z is ignored); φ = atan2(y, x), counter-clockwise from the robot's heading, in (−π, π].
//! - ρ̇, φ̇ are the time derivatives of ρ and φ as the robot sees them: of the person's
//!   position relative to the (moving, turning) robot. From a velocity (ẋ, ẏ) of that
//!   relative position: ρ̇ = (x·ẋ + y·ẏ)/ρ, φ̇ = (x·ẏ − y·ẋ)/ρ². From tracks: differences of ρ
//!   and of φ (unwrapped across ±π) between consecutive tracker messages.

use std::f64::consts::PI;

/// Below this range (m²) a person is taken to stand on the robot's origin: the bearing rate
/// divides by it instead of by ρ², so it stays finite.
const MIN_RHO2: f64 = 1e-12;

/// A person as the social learners take them: range, bearing and their rates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Polar {
    pub rho: f64,
    pub phi: f64,
    pub rho_dot: f64,
    pub phi_dot: f64,
}

/// Range and bearing of the point (x, y) of the robot frame.
pub fn range_bearing(p: [f64; 2]) -> (f64, f64) {
    (p[0].hypot(p[1]), p[1].atan2(p[0]))
}

/// ρ̇ and φ̇ of a person at `p` whose position relative to the robot changes at `v` (both in
/// the robot frame).
pub fn rates_from_velocity(p: [f64; 2], v: [f64; 2]) -> (f64, f64) {
    let rho2 = (p[0] * p[0] + p[1] * p[1]).max(MIN_RHO2);
    let rho = rho2.sqrt();
    ((p[0] * v[0] + p[1] * v[1]) / rho, (p[0] * v[1] - p[1] * v[0]) / rho2)
}

/// `a` wrapped into (−π, π].
pub fn wrap(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(2.0 * PI) - PI;
    if w == -PI {
        PI
    } else {
        w
    }
}

/// One tracker message's people: per person its track id (an index into the recording's ids)
/// and range and bearing.
#[derive(Debug, Clone, PartialEq)]
pub struct Sighting {
    pub id: usize,
    pub rho: f64,
    pub phi: f64,
}

/// ρ̇ and φ̇ of every sighting from its track: the backward difference to the same id in the
/// message before (what the robot knew at that time); on a track's first message, the forward
/// difference to the next one; 0 for a track seen in one message only. `times` (ns, sorted)
/// are the messages'; a message with the id twice uses its first sighting as the neighbour.
pub fn rates_from_tracks(times: &[i64], messages: &[Vec<Sighting>]) -> Vec<Vec<(f64, f64)>> {
    let find = |k: usize, id: usize| messages[k].iter().find(|s| s.id == id);
    let diff = |a: &Sighting, ta: i64, b: &Sighting, tb: i64| -> Option<(f64, f64)> {
        let dt = (tb - ta) as f64 / 1e9;
        (dt > 0.0).then(|| ((b.rho - a.rho) / dt, wrap(b.phi - a.phi) / dt))
    };
    (0..messages.len())
        .map(|k| {
            messages[k]
                .iter()
                .map(|s| {
                    let before = k
                        .checked_sub(1)
                        .and_then(|j| find(j, s.id).and_then(|p| diff(p, times[j], s, times[k])));
                    let after = || {
                        (k + 1 < messages.len())
                            .then(|| find(k + 1, s.id).and_then(|n| diff(s, times[k], n, times[k + 1])))
                            .flatten()
                    };
                    before.or_else(after).unwrap_or((0.0, 0.0))
                })
                .collect()
        })
        .collect()
}

/// Track ids for detections that carry none (a geometry_msgs/PoseArray): each message's
/// detections are matched to the previous message's, closest pairs first, a pair only if it is
/// at most `gate` apart and neither is matched yet; a matched detection takes its partner's id,
/// an unmatched one a new id (0, 1, … in order of appearance). Returns the ids per message and
/// how many there are.
pub fn associate_nearest(messages: &[Vec<[f64; 2]>], gate: f64) -> (Vec<Vec<usize>>, usize) {
    let mut out: Vec<Vec<usize>> = Vec::with_capacity(messages.len());
    let mut next = 0;
    for (k, current) in messages.iter().enumerate() {
        let mut ids: Vec<Option<usize>> = vec![None; current.len()];
        if k > 0 {
            let previous = &messages[k - 1];
            let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
            for (i, p) in previous.iter().enumerate() {
                for (j, c) in current.iter().enumerate() {
                    let d = (c[0] - p[0]).hypot(c[1] - p[1]);
                    if d <= gate {
                        pairs.push((d, i, j));
                    }
                }
            }
            // Closest first; ties in message order, so the result does not depend on the sort.
            pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then((a.1, a.2).cmp(&(b.1, b.2))));
            let mut taken = vec![false; previous.len()];
            for (_, i, j) in pairs {
                if !taken[i] && ids[j].is_none() {
                    taken[i] = true;
                    ids[j] = Some(out[k - 1][i]);
                }
            }
        }
        out.push(
            ids.into_iter()
                .map(|id| {
                    id.unwrap_or_else(|| {
                        next += 1;
                        next - 1
                    })
                })
                .collect(),
        );
    }
    (out, next)
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Rng(u64);
    impl Rng {
        fn unit(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    #[test]
    fn range_and_bearing_are_the_robot_frame_polar_coordinates() {
        let (rho, phi) = range_bearing([3.0, 4.0]);
        assert_eq!(rho, 5.0);
        assert!((phi - (4.0f64 / 3.0).atan()).abs() < 1e-15);
        assert_eq!(range_bearing([-1.0, 0.0]).1, PI, "behind: +π");
        assert!(
            (range_bearing([0.0, -2.0]).1 + PI / 2.0).abs() < 1e-15,
            "on the right: −π/2"
        );
        assert_eq!(wrap(3.0 * PI), PI);
        assert!((wrap(-3.5 * PI) - 0.5 * PI).abs() < 1e-12);
    }

    /// The rates from a velocity are the derivatives of ρ and φ along the motion: central
    /// differences of a person moving on a curve, at random points.
    #[test]
    fn rates_from_velocity_are_the_derivatives_of_range_and_bearing() {
        let mut rng = Rng(5);
        for _ in 0..500 {
            let a: [f64; 6] = std::array::from_fn(|_| rng.unit() * 6.0 - 3.0);
            let pos = |t: f64| [a[0] + a[2] * t + a[4] * t * t, a[1] + a[3] * t + a[5] * t.sin()];
            let vel = |t: f64| [a[2] + 2.0 * a[4] * t, a[3] + a[5] * t.cos()];
            let t = rng.unit();
            let p = pos(t);
            if p[0].hypot(p[1]) < 0.2 {
                continue;
            }
            let (rho_dot, phi_dot) = rates_from_velocity(p, vel(t));
            let h = 1e-6;
            let (r1, f1) = range_bearing(pos(t + h));
            let (r0, f0) = range_bearing(pos(t - h));
            let tol = |x: f64| 1e-5 * (1.0 + x.abs());
            assert!((rho_dot - (r1 - r0) / (2.0 * h)).abs() < tol(rho_dot), "{p:?}");
            assert!((phi_dot - wrap(f1 - f0) / (2.0 * h)).abs() < tol(phi_dot), "{p:?}");
        }
        let (rd, pd) = rates_from_velocity([0.0, 0.0], [1.0, 1.0]);
        assert!(rd.is_finite() && pd.is_finite(), "on the origin: finite");
    }

    fn seen(id: usize, rho: f64, phi: f64) -> Sighting {
        Sighting { id, rho, phi }
    }

    #[test]
    fn track_rates_difference_the_same_id_across_consecutive_messages() {
        const S: i64 = 1_000_000_000;
        let times = [0, S / 10, S / 5, 3 * S / 10];
        // Person 0 in every message, crossing the ±π line behind the robot; person 1 appears
        // in message 1 and leaves after 2; person 2 is seen once; the order changes.
        let messages = vec![
            vec![seen(0, 2.0, PI - 0.05)],
            vec![seen(1, 1.0, 0.0), seen(0, 2.1, -PI + 0.05)],
            vec![seen(0, 2.3, -PI + 0.10), seen(1, 1.2, 0.2)],
            vec![seen(2, 4.0, 1.0), seen(0, 2.3, -PI + 0.10)],
        ];
        let r = rates_from_tracks(&times, &messages);
        let close = |a: (f64, f64), b: (f64, f64)| (a.0 - b.0).abs() < 1e-9 && (a.1 - b.1).abs() < 1e-9;
        assert!(close(r[0][0], (1.0, 1.0)), "first: forward, across ±π {:?}", r[0][0]);
        assert!(close(r[1][1], (1.0, 1.0)), "backward {:?}", r[1][1]);
        assert!(close(r[1][0], (2.0, 2.0)), "a new track: forward {:?}", r[1][0]);
        assert!(close(r[2][1], (2.0, 2.0)), "backward, wherever it stands {:?}", r[2][1]);
        assert!(close(r[2][0], (2.0, 0.5)), "{:?}", r[2][0]);
        assert!(close(r[3][1], (0.0, 0.0)), "standing {:?}", r[3][1]);
        assert_eq!(r[3][0], (0.0, 0.0), "seen once: no rate");
        // A track that misses a message starts again: forward from where it reappears.
        let gap = vec![
            vec![seen(0, 1.0, 0.0)],
            vec![],
            vec![seen(0, 2.0, 0.0)],
            vec![seen(0, 2.5, 0.0)],
        ];
        let r = rates_from_tracks(&times, &gap);
        assert!(close(r[2][0], (5.0, 0.0)) && close(r[3][0], (5.0, 0.0)), "{r:?}");
        assert_eq!(r[0][0], (0.0, 0.0));
    }

    /// Finite differences of sampled tracks converge to the analytic rates of the motion.
    #[test]
    fn track_rates_approach_the_velocity_rates_as_messages_get_denser() {
        let pos = |t: f64| [3.0 * (0.4 * t).cos() - 1.0, 2.0 * (0.4 * t).sin()];
        let vel = |t: f64| [-1.2 * (0.4 * t).sin(), 0.8 * (0.4 * t).cos()];
        for (hz, tol) in [(10.0, 0.05), (1000.0, 5e-4)] {
            let n = (20.0 * hz) as usize;
            let times: Vec<i64> = (0..n).map(|k| (k as f64 / hz * 1e9).round() as i64).collect();
            let messages: Vec<Vec<Sighting>> = times
                .iter()
                .map(|&t| {
                    let (rho, phi) = range_bearing(pos(t as f64 / 1e9));
                    vec![seen(0, rho, phi)]
                })
                .collect();
            let r = rates_from_tracks(&times, &messages);
            for k in 1..n {
                // The backward difference stands for the derivative half a period earlier.
                let t = (times[k] as f64 / 1e9) - 0.5 / hz;
                let want = rates_from_velocity(pos(t), vel(t));
                assert!(
                    (r[k][0].0 - want.0).abs() < tol && (r[k][0].1 - want.1).abs() < tol,
                    "{hz} Hz, message {k}: {:?} vs {want:?}",
                    r[k][0]
                );
            }
        }
    }

    /// The greedy matching by a plainer algorithm: repeatedly take the closest pair left.
    fn brute_associate(messages: &[Vec<[f64; 2]>], gate: f64) -> Vec<Vec<usize>> {
        let mut out: Vec<Vec<usize>> = Vec::new();
        let mut next = 0;
        for (k, cur) in messages.iter().enumerate() {
            let mut ids = vec![usize::MAX; cur.len()];
            if k > 0 {
                let prev = &messages[k - 1];
                let mut used = vec![false; prev.len()];
                loop {
                    let mut best: Option<(f64, usize, usize)> = None;
                    for (i, p) in prev.iter().enumerate() {
                        for (j, c) in cur.iter().enumerate() {
                            let d = ((c[0] - p[0]).powi(2) + (c[1] - p[1]).powi(2)).sqrt();
                            if used[i] || ids[j] != usize::MAX || d > gate {
                                continue;
                            }
                            if best.is_none_or(|b| d < b.0) {
                                best = Some((d, i, j));
                            }
                        }
                    }
                    let Some((_, i, j)) = best else { break };
                    used[i] = true;
                    ids[j] = out[k - 1][i];
                }
            }
            for id in &mut ids {
                if *id == usize::MAX {
                    *id = next;
                    next += 1;
                }
            }
            out.push(ids);
        }
        out
    }

    #[test]
    fn association_agrees_with_brute_force_and_recovers_well_separated_walkers() {
        let mut rng = Rng(9);
        for case in 0..300 {
            let n = 1 + (rng.unit() * 20.0) as usize;
            let messages: Vec<Vec<[f64; 2]>> = (0..n)
                .map(|_| {
                    let m = (rng.unit() * 6.0) as usize;
                    (0..m).map(|_| [rng.unit() * 4.0, rng.unit() * 4.0]).collect()
                })
                .collect();
            let gate = rng.unit() * 2.0;
            let (ids, count) = associate_nearest(&messages, gate);
            assert_eq!(ids, brute_associate(&messages, gate), "case {case}");
            assert_eq!(count, ids.iter().flatten().max().map_or(0, |m| m + 1));
        }
        // Walkers 2 m apart moving 0.1 m a message, listed in a shuffled order, some missing:
        // each keeps its id while seen in consecutive messages.
        let walker = |w: usize, k: usize| [2.0 * w as f64 + 0.1 * k as f64, 0.05 * k as f64];
        let mut truth: Vec<Vec<usize>> = Vec::new();
        let messages: Vec<Vec<[f64; 2]>> = (0..30)
            .map(|k| {
                let mut here: Vec<usize> = (0..4).filter(|w| !(k >= 10 && *w == 3)).collect();
                here.rotate_left(k % 3);
                truth.push(here.clone());
                here.iter().map(|&w| walker(w, k)).collect()
            })
            .collect();
        let (ids, count) = associate_nearest(&messages, 0.5);
        assert_eq!(count, 4);
        for (k, (got, want)) in ids.iter().zip(&truth).enumerate() {
            let first: Vec<usize> = truth[0].clone();
            let named: Vec<usize> = want
                .iter()
                .map(|w| first.iter().position(|f| f == w).unwrap())
                .collect();
            assert_eq!(got, &named, "message {k}");
        }
    }
}
