//! The DBSoC social tasks (thesis §5.2, benchmarks.md §4): a telepresence robot among people,
//! a pilot driving it with (v, ω) commands at 10 Hz, and an imperfect people tracker.
//!
//! - [`group`]: the group-interaction task — a conversation group that changes size and shape
//!   (people join, leave, shuffle, the group drifts), bystanders who are not part of it; the
//!   pilot keeps the robot in the group's circle (o-space), in the gap it stands in, facing the
//!   group's centre.
//! - [`follow`]: the following task — two people walk (changing formation, turning, stopping)
//!   among bystanders; the pilot keeps the robot behind the pair's centre.
//! - [`perception`]: what the robot's tracker reports: people in the robot frame with position
//!   and velocity noise, missed detections in bursts, false positives (flickering clutter and
//!   one-step spurious detections), and the primary-target flag on the pilot's interaction target.
//!
//! The robot is a unicycle: `x += v cos θ dt`, `y += v sin θ dt`, `θ += ω dt`, the command held
//! for one step. The pilot sees the true scene (through the telepresence camera) and computes a
//! desired command; what it sends is a first-order lag of that (a human's smooth hand on the
//! joystick): `a_t = a_{t−1} + λ (u*_t + ε_t − a_{t−1})`, ε small Gaussian noise. The learner only
//! sees the tracker's output, so the past matters twice: the lag makes the command depend on
//! earlier situations, and dropouts and false positives can only be seen through with memory.
//!
//! Determinism: each episode draws from its own ChaCha stream ([`super::episode_rng`]) in a fixed
//! order; trigonometry comes from the platform's libm (the common ones agree bit for bit on these
//! functions; a platform whose libm rounds differently would give slightly different numbers).

pub(crate) mod follow;
pub(crate) mod group;

/// Episodes whose samples add up to about the thesis' sample counts (43512 following, 27311 in
/// the group).
pub use follow::DEFAULT_EPISODES as FOLLOW_EPISODES;
pub use group::DEFAULT_EPISODES as GROUP_EPISODES;
mod perception;

use lfdpipe_algo::social::Person;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use std::f64::consts::PI;

/// Control period: 10 Hz, the thesis' control rate.
pub const DT: f64 = 0.1;

/// One control step of a demonstration.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// The tracker's output at this step, in the robot frame (any length, in no particular order).
    pub people: Vec<Person>,
    /// What the robot measures of itself: its current linear and angular velocity (m/s, rad/s),
    /// the previous command plus odometry noise.
    pub odometry: [f32; 2],
    /// The pilot's command at this step: (v m/s, ω rad/s).
    pub action: [f32; 2],
    /// Ground truth, for inspection only: the robot's pose (x, y, θ) in the world when the step
    /// was observed.
    pub pose: [f32; 3],
}

/// One demonstration.
#[derive(Debug, Clone, PartialEq)]
pub struct Demo {
    pub steps: Vec<Step>,
}

/// A person of the simulated world (world frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Walker {
    pub pos: [f64; 2],
    pub vel: [f64; 2],
}

impl Walker {
    pub fn at(pos: [f64; 2]) -> Walker {
        Walker { pos, vel: [0.0, 0.0] }
    }

    /// Walks towards `goal`: the desired velocity points at it with speed `min(max_speed, gain ·
    /// distance)`; the velocity follows it with a lag (people do not change speed at once).
    pub fn walk_to(&mut self, goal: [f64; 2], max_speed: f64) {
        let d = [goal[0] - self.pos[0], goal[1] - self.pos[1]];
        let dist = norm(d);
        let speed = (1.5 * dist).min(max_speed);
        let want = if dist > 1e-9 {
            [d[0] / dist * speed, d[1] / dist * speed]
        } else {
            [0.0, 0.0]
        };
        self.steer(want);
    }

    /// Moves with a velocity that follows `want` with a lag.
    pub fn steer(&mut self, want: [f64; 2]) {
        const FOLLOW: f64 = 0.3;
        self.vel[0] += FOLLOW * (want[0] - self.vel[0]);
        self.vel[1] += FOLLOW * (want[1] - self.vel[1]);
        self.pos[0] += self.vel[0] * DT;
        self.pos[1] += self.vel[1] * DT;
    }
}

/// The robot: pose and the velocity it currently executes (the last command).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Robot {
    pub x: f64,
    pub y: f64,
    pub theta: f64,
    pub v: f64,
    pub w: f64,
}

impl Robot {
    pub fn new(x: f64, y: f64, theta: f64) -> Robot {
        Robot {
            x,
            y,
            theta,
            v: 0.0,
            w: 0.0,
        }
    }

    /// Executes the command (v, ω) for one step (unicycle kinematics).
    pub fn drive(&mut self, v: f64, w: f64) {
        self.v = v;
        self.w = w;
        self.x += v * self.theta.cos() * DT;
        self.y += v * self.theta.sin() * DT;
        self.theta = wrap(self.theta + w * DT);
    }

    pub fn pos(&self) -> [f64; 2] {
        [self.x, self.y]
    }
}

/// Limits and smoothing of the pilot's command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pilot {
    /// v within [v_min, v_max] (m/s).
    pub v_range: (f64, f64),
    /// |ω| ≤ w_max (rad/s).
    pub w_max: f64,
    /// First-order lag gain λ per step (1 = no lag).
    pub lag: f64,
    /// σ of the command noise before the lag (v, ω).
    pub noise: (f64, f64),
}

impl Pilot {
    /// The command sent this step, given the previous one and the desired one.
    pub fn command(&self, prev: [f64; 2], desired: [f64; 2], rng: &mut ChaCha8Rng) -> [f64; 2] {
        let ev: f64 = rng.sample(StandardNormal);
        let ew: f64 = rng.sample(StandardNormal);
        let v = (desired[0] + self.noise.0 * ev).clamp(self.v_range.0, self.v_range.1);
        let w = (desired[1] + self.noise.1 * ew).clamp(-self.w_max, self.w_max);
        // Rounded to f32 here, so the robot executes exactly what the recording holds.
        let next = |p: f64, d: f64| (p + self.lag * (d - p)) as f32 as f64;
        [next(prev[0], v), next(prev[1], w)]
    }
}

/// Angle into (−π, π].
pub fn wrap(a: f64) -> f64 {
    let mut a = a % (2.0 * PI);
    if a > PI {
        a -= 2.0 * PI;
    } else if a <= -PI {
        a += 2.0 * PI;
    }
    a
}

pub fn norm(d: [f64; 2]) -> f64 {
    (d[0] * d[0] + d[1] * d[1]).sqrt()
}

pub fn sub(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

/// Uniform in [lo, hi).
pub fn uniform(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.random::<f64>()
}

/// A normal draw with standard deviation `sigma`.
pub fn normal(rng: &mut ChaCha8Rng, sigma: f64) -> f64 {
    let z: f64 = rng.sample(StandardNormal);
    sigma * z
}

/// The point at distance `r` and angle `a` from `c`.
pub fn polar(c: [f64; 2], r: f64, a: f64) -> [f64; 2] {
    [c[0] + r * a.cos(), c[1] + r * a.sin()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_unicycle_moves_along_its_heading_and_turns() {
        let mut r = Robot::new(0.0, 0.0, PI / 2.0);
        r.drive(1.0, 0.0);
        assert!((r.x).abs() < 1e-12 && (r.y - 0.1).abs() < 1e-12);
        r.drive(0.0, 1.0);
        assert!((r.theta - (PI / 2.0 + 0.1)).abs() < 1e-12);
        assert_eq!((r.v, r.w), (0.0, 1.0));
    }

    #[test]
    fn wrap_lands_in_the_half_open_interval() {
        for a in [-7.0, -PI, -0.1, 0.0, PI, 3.5, 20.0] {
            let w = wrap(a);
            assert!(w > -PI && w <= PI, "{a} → {w}");
            assert!(((w - a) / (2.0 * PI)).fract().abs() < 1e-9 || ((w - a) / (2.0 * PI)).fract().abs() > 1.0 - 1e-9);
        }
    }

    #[test]
    fn the_pilot_lags_towards_its_target_within_limits() {
        let p = Pilot {
            v_range: (-0.3, 0.5),
            w_max: 1.0,
            lag: 0.5,
            noise: (0.0, 0.0),
        };
        let mut rng = super::super::episode_rng(0, 0);
        let a = p.command([0.0, 0.0], [2.0, -3.0], &mut rng);
        assert_eq!(a, [0.25, -0.5]);
        let b = p.command(a, [2.0, -3.0], &mut rng);
        assert_eq!(b, [0.375, -0.75]);
    }
}
