//! The POSQ steer function for unicycle robots (Palmieri & Arras 2014; benchmarks.md §3): a
//! closed-loop polar controller driven from one pose to another.
//!
//! ρ = distance to the goal, α = wrap(atan2(Δy, Δx) − θ), φ = wrap(θ_goal − θ),
//! β = wrap(φ − α); v = K_ρ·tanh(K_v·ρ), ω = K_α·α + K_β·β. The gains must satisfy
//! K_α + 5/3·K_β − 2/π·K_ρ > 0 (the stability condition of the paper). The controls are held
//! for `dt` and the unicycle (eqs 4.16–4.18) is integrated exactly over that step (an arc of
//! a circle), so every step of the path satisfies the kinematics to rounding.

use super::pose::{wrap_angle, Pose};
use crate::{AlgoError, Result};
use std::f64::consts::PI;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PosqParams {
    pub k_v: f64,
    pub k_rho: f64,
    pub k_alpha: f64,
    pub k_beta: f64,
    /// Integration step in seconds.
    pub dt: f64,
    /// Arrival: ρ below `rho_tolerance` (m) and |φ| below `phi_tolerance` (rad).
    pub rho_tolerance: f64,
    pub phi_tolerance: f64,
    /// Steps before giving up (the target is then unreachable for this edge).
    pub max_steps: usize,
}

impl Default for PosqParams {
    fn default() -> Self {
        PosqParams {
            k_v: 2.0,
            k_rho: 1.0,
            k_alpha: 3.0,
            k_beta: -1.0,
            dt: 0.05,
            rho_tolerance: 0.03,
            phi_tolerance: 0.05,
            // 15 s of driving: an edge of at most η ≈ 1 m that takes longer is a loop no
            // low-cost path uses, and steering it out would only cost time.
            max_steps: 300,
        }
    }
}

impl PosqParams {
    pub fn validate(&self) -> Result<()> {
        let stable = self.k_alpha + 5.0 / 3.0 * self.k_beta - 2.0 / PI * self.k_rho;
        if !(stable > 0.0 && self.k_rho > 0.0 && self.k_v > 0.0 && self.k_beta < 0.0) {
            return Err(AlgoError::config(format!(
                "POSQ gains need K_ρ > 0, K_v > 0, K_β < 0 and K_α + 5/3·K_β − 2/π·K_ρ > 0 (got {stable:.3})"
            )));
        }
        if !(self.dt > 0.0 && self.rho_tolerance > 0.0 && self.phi_tolerance > 0.0 && self.max_steps > 0) {
            return Err(AlgoError::config("POSQ needs dt, both tolerances and max_steps > 0"));
        }
        Ok(())
    }

    /// The controls (v, ω) at `at` for the target `goal`, and whether `at` has arrived.
    pub fn control(&self, at: &Pose, goal: &Pose) -> ((f64, f64), bool) {
        let (dx, dy) = (goal.x - at.x, goal.y - at.y);
        let rho = (dx * dx + dy * dy).sqrt();
        let phi = wrap_angle(goal.theta - at.theta);
        if rho < self.rho_tolerance && phi.abs() < self.phi_tolerance {
            return ((0.0, 0.0), true);
        }
        let alpha = wrap_angle(dy.atan2(dx) - at.theta);
        let beta = wrap_angle(phi - alpha);
        let v = self.k_rho * (self.k_v * rho).tanh();
        let omega = self.k_alpha * alpha + self.k_beta * beta;
        ((v, omega), false)
    }
}

/// The step, given (sin θ, cos θ) of the pose it starts from; returns them for the pose it
/// ends at, so that a rollout takes one sin_cos per step rather than two.
fn step_from(p: &Pose, (sin0, cos0): (f64, f64), v: f64, omega: f64, dt: f64) -> (Pose, (f64, f64)) {
    let theta = p.theta + omega * dt;
    let (sin1, cos1) = theta.sin_cos();
    let (x, y) = if (omega * dt).abs() < 1e-9 {
        let mid = p.theta + 0.5 * omega * dt;
        (p.x + v * dt * mid.cos(), p.y + v * dt * mid.sin())
    } else {
        let r = v / omega;
        (p.x + r * (sin1 - sin0), p.y - r * (cos1 - cos0))
    };
    (Pose::new(x, y, wrap_angle(theta)), (sin1, cos1))
}

/// Drives from `from` towards `to`, appending every integrated pose (after `from`) to `out`.
/// Returns whether it arrived within the tolerances; on arrival the last pose appended is
/// `to` itself (the remaining error is below the tolerances), so edges join exactly at the
/// tree's vertices.
pub fn posq_steer(params: &PosqParams, from: &Pose, to: &Pose, out: &mut Vec<Pose>) -> bool {
    let mut at = *from;
    // sin and cos of θ are those of wrap(θ) too, so carrying them across the wrap is exact.
    let mut sc = at.theta.sin_cos();
    for _ in 0..params.max_steps {
        let ((v, omega), arrived) = params.control(&at, to);
        if arrived {
            out.push(*to);
            return true;
        }
        (at, sc) = step_from(&at, sc, v, omega, params.dt);
        out.push(at);
    }
    false
}
