//! The robot's people tracker, imperfect as the thesis describes (§5.2: "different sources of
//! false positives"; §5.3.2: false positives, noisy velocities): 360° within `max_range`.
//!
//! Per step, in this order of draws:
//! 1. each true person (in the order given): if in a dropout, one step of it passes; else a new
//!    dropout starts with probability `p_dropout` (lasting 1 + Geometric(1/mean) steps, this one
//!    included); else, when within range, a detection with noise on ρ, φ, ρ̇, φ̇;
//! 2. each clutter source (a fixed spot that looks like a person, e.g. a coat stand): it
//!    switches on with `p_clutter_on`, off with `p_clutter_off`; while on and in range, a
//!    detection of a static thing with the same noise;
//! 3. a spurious one-step detection with probability `p_spurious`, uniform in the range disc;
//! 4. the list is shuffled, so its order says nothing about what is real.
//!
//! ρ̇ and φ̇ are the rates of the true relative position (the person's motion and the robot's
//! own), plus noise: σ_ρ̇ radially, σ_t/max(ρ, 0.5) on φ̇ (a tangential speed error σ_t).

use super::{normal, uniform, wrap, Robot, Walker};
use lfdpipe_algo::social::Person;
use rand::seq::SliceRandom;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// How imperfect the tracker is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tracker {
    /// People farther than this (m) are not seen.
    pub max_range: f64,
    pub sigma_rho: f64,
    pub sigma_phi: f64,
    pub sigma_rho_dot: f64,
    /// Tangential speed error (m/s), turned into φ̇ noise by dividing by ρ.
    pub sigma_tangential: f64,
    /// Probability per step that a tracked person starts a dropout.
    pub p_dropout: f64,
    /// Mean length of a dropout, steps.
    pub mean_dropout: f64,
    pub p_clutter_on: f64,
    pub p_clutter_off: f64,
    /// Probability per step of one spurious detection.
    pub p_spurious: f64,
}

impl Tracker {
    pub const DEFAULT: Tracker = Tracker {
        max_range: 6.0,
        sigma_rho: 0.04,
        sigma_phi: 0.02,
        sigma_rho_dot: 0.12,
        sigma_tangential: 0.12,
        p_dropout: 0.03,
        mean_dropout: 6.0,
        p_clutter_on: 0.04,
        p_clutter_off: 0.25,
        p_spurious: 0.08,
    };
}

/// One person's (or thing's) state in the robot frame, exact: ρ, φ, ρ̇, φ̇.
pub fn relative(robot: &Robot, w: &Walker) -> [f64; 4] {
    let (c, s) = (robot.theta.cos(), robot.theta.sin());
    let (dx, dy) = (w.pos[0] - robot.x, w.pos[1] - robot.y);
    let x = c * dx + s * dy;
    let y = -s * dx + c * dy;
    // Relative velocity in the (rotating) robot frame: R(−θ)(v_person − v_robot) − ω × p.
    let (rvx, rvy) = (w.vel[0] - robot.v * c, w.vel[1] - robot.v * s);
    let xd = c * rvx + s * rvy + robot.w * y;
    let yd = -s * rvx + c * rvy - robot.w * x;
    let rho2 = (x * x + y * y).max(1e-12);
    let rho = rho2.sqrt();
    [rho, y.atan2(x), (x * xd + y * yd) / rho, (x * yd - y * xd) / rho2]
}

/// The tracker's memory between steps: dropouts and clutter states.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackerState {
    /// Steps of dropout left, per true person (grown as people are added).
    dropout: Vec<u32>,
    clutter_on: Vec<bool>,
}

impl TrackerState {
    pub fn new(clutter: usize) -> TrackerState {
        TrackerState {
            dropout: Vec::new(),
            clutter_on: vec![false; clutter],
        }
    }
}

impl Tracker {
    fn noisy(&self, rel: [f64; 4], primary: bool, rng: &mut ChaCha8Rng) -> Person {
        let rho = (rel[0] + normal(rng, self.sigma_rho)).max(0.05);
        let phi = wrap(rel[1] + normal(rng, self.sigma_phi));
        let rho_dot = rel[2] + normal(rng, self.sigma_rho_dot);
        let phi_dot = rel[3] + normal(rng, self.sigma_tangential) / rho.max(0.5);
        Person {
            rho: rho as f32,
            phi: phi as f32,
            rho_dot: rho_dot as f32,
            phi_dot: phi_dot as f32,
            primary,
        }
    }

    /// One step of tracking: `people` with their primary flags, `clutter` spots (static).
    pub fn observe(
        &self,
        robot: &Robot,
        people: &[(Walker, bool)],
        clutter: &[[f64; 2]],
        state: &mut TrackerState,
        rng: &mut ChaCha8Rng,
    ) -> Vec<Person> {
        if state.dropout.len() < people.len() {
            state.dropout.resize(people.len(), 0);
        }
        let mut out = Vec::new();
        for (k, (w, primary)) in people.iter().enumerate() {
            if state.dropout[k] > 0 {
                state.dropout[k] -= 1;
                continue;
            }
            if rng.random::<f64>() < self.p_dropout {
                // Geometric number of extra steps with mean `mean_dropout − 1`.
                let p_end = 1.0 / self.mean_dropout.max(1.0);
                let mut extra = 0;
                while rng.random::<f64>() >= p_end && extra < 100 {
                    extra += 1;
                }
                state.dropout[k] = extra;
                continue;
            }
            let rel = relative(robot, w);
            if rel[0] <= self.max_range {
                out.push(self.noisy(rel, *primary, rng));
            }
        }
        state.clutter_on.resize(clutter.len(), false);
        for (spot, on) in clutter.iter().zip(state.clutter_on.iter_mut()) {
            let flip = rng.random::<f64>();
            *on = if *on {
                flip >= self.p_clutter_off
            } else {
                flip < self.p_clutter_on
            };
            if *on {
                let rel = relative(robot, &Walker::at(*spot));
                if rel[0] <= self.max_range {
                    out.push(self.noisy(rel, false, rng));
                }
            }
        }
        if rng.random::<f64>() < self.p_spurious {
            let r = self.max_range * rng.random::<f64>().sqrt();
            let a = uniform(rng, -std::f64::consts::PI, std::f64::consts::PI);
            let thing = Walker::at([robot.x + r * a.cos(), robot.y + r * a.sin()]);
            out.push(self.noisy(relative(robot, &thing), false, rng));
        }
        out.shuffle(rng);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_state_matches_finite_differences() {
        let mut robot = Robot::new(1.0, -0.5, 0.7);
        robot.v = 0.4;
        robot.w = -0.3;
        let w = Walker {
            pos: [3.0, 1.0],
            vel: [-0.5, 0.8],
        };
        let now = relative(&robot, &w);
        let h = 1e-6;
        let mut r2 = robot;
        r2.x += robot.v * robot.theta.cos() * h;
        r2.y += robot.v * robot.theta.sin() * h;
        r2.theta += robot.w * h;
        let w2 = Walker {
            pos: [w.pos[0] + w.vel[0] * h, w.pos[1] + w.vel[1] * h],
            vel: w.vel,
        };
        let later = relative(&r2, &w2);
        assert!(((later[0] - now[0]) / h - now[2]).abs() < 1e-5, "ρ̇");
        assert!(((later[1] - now[1]) / h - now[3]).abs() < 1e-5, "φ̇");
        // A person straight ahead 2 m away.
        let ahead = relative(&Robot::new(0.0, 0.0, 0.0), &Walker::at([2.0, 0.0]));
        assert_eq!(ahead, [2.0, 0.0, 0.0, 0.0]);
        let left = relative(&Robot::new(0.0, 0.0, 0.0), &Walker::at([0.0, 1.0]));
        assert!((left[1] - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn a_perfect_tracker_reports_exactly_the_people_in_range() {
        let t = Tracker {
            sigma_rho: 0.0,
            sigma_phi: 0.0,
            sigma_rho_dot: 0.0,
            sigma_tangential: 0.0,
            p_dropout: 0.0,
            p_clutter_on: 0.0,
            p_spurious: 0.0,
            ..Tracker::DEFAULT
        };
        let robot = Robot::new(0.0, 0.0, 0.0);
        let people = [(Walker::at([1.0, 0.0]), true), (Walker::at([10.0, 0.0]), false)];
        let mut s = TrackerState::new(1);
        let mut rng = crate::episode_rng(1, 1);
        let seen = t.observe(&robot, &people, &[[0.0, 2.0]], &mut s, &mut rng);
        assert_eq!(seen.len(), 1);
        assert_eq!((seen[0].rho, seen[0].phi, seen[0].primary), (1.0, 0.0, true));
    }

    #[test]
    fn the_default_tracker_misses_and_invents_people() {
        let robot = Robot::new(0.0, 0.0, 0.0);
        let people = [(Walker::at([1.0, 0.0]), true), (Walker::at([0.0, 2.0]), false)];
        let clutter = [[-2.0, -2.0]];
        let mut s = TrackerState::new(1);
        let mut rng = crate::episode_rng(3, 0);
        let (mut missed, mut extra, steps) = (0, 0, 2000);
        for _ in 0..steps {
            let seen = Tracker::DEFAULT.observe(&robot, &people, &clutter, &mut s, &mut rng);
            let real = seen
                .iter()
                .filter(|p| (p.rho - 1.0).abs() < 0.3 || (p.rho - 2.0).abs() < 0.3)
                .count();
            missed += 2usize.saturating_sub(real);
            extra += seen.len().saturating_sub(real);
            assert!(seen.iter().filter(|p| p.primary).count() <= 1);
        }
        // Dropouts: p 0.03 × mean 6 ≈ 15 % of person-steps; false positives ≈ 0.22 per step.
        let miss_rate = missed as f64 / (2 * steps) as f64;
        assert!((0.05..0.3).contains(&miss_rate), "{miss_rate}");
        assert!(extra > steps / 20, "{extra}");
    }
}
