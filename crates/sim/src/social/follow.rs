//! The following task (thesis §5.2.2): two people walk, the robot follows them.
//!
//! The leader (the primary interaction target) walks phases of 6–16 s at 0.6–1.3 m/s, after
//! which it stops for 1.5–4.5 s with probability 0.3; its turn rate follows a target redrawn
//! every 2–6 s (mostly gentle, sometimes a sharp turn). The companion keeps a formation in the
//! leader's frame — side by side on the left or right, in file behind or ahead — switching every
//! 6–16 s. Bystanders stand or walk across ahead of the pair and are replaced once far behind the
//! robot; clutter spots likewise.
//!
//! The pilot ([`pilot`]) keeps the robot [`FOLLOW_DISTANCE`] behind the pair's centre, facing it:
//! `v = (0.9 (d − d*) + ṙ_pair) · max(cos β, 0)` (ṙ_pair: the pair's speed away from the robot)
//! and `ω = 1.8 β`, β the bearing of the pair's centre.

use super::perception::{Tracker, TrackerState};
use super::{norm, normal, polar, sub, uniform, wrap, Demo, Pilot, Robot, Step, Walker};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

/// The task's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowTask {
    /// Steps per episode (10 Hz).
    pub steps: usize,
    /// Bystanders around at any time, inclusive range.
    pub bystanders: (usize, usize),
    pub clutter: (usize, usize),
    pub tracker: Tracker,
    pub pilot: Pilot,
}

impl FollowTask {
    /// 435 steps (43.5 s) per episode: 100 episodes give the thesis' ~43.5k samples.
    pub const DEFAULT: FollowTask = FollowTask {
        steps: 435,
        bystanders: (2, 4),
        clutter: (1, 3),
        tracker: Tracker::DEFAULT,
        pilot: Pilot {
            v_range: (-0.3, 1.4),
            w_max: 1.2,
            lag: 0.3,
            noise: (0.015, 0.02),
        },
    };
}

/// Episodes whose samples add up to about the thesis' 43512.
pub const DEFAULT_EPISODES: u64 = 100;

/// How far behind the pair's centre the pilot keeps the robot (m).
pub const FOLLOW_DISTANCE: f64 = 1.5;

/// Formations: the companion's offset in the leader's frame (forward, left), m.
const FORMATIONS: [[f64; 2]; 4] = [[0.0, 0.75], [0.0, -0.75], [-0.9, 0.1], [0.9, -0.1]];

/// The true pair the pilot sees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pair {
    pub leader: Walker,
    pub companion: Walker,
}

/// The pilot's desired command (before limits, noise and lag).
pub fn pilot(pair: &Pair, robot: &Robot) -> [f64; 2] {
    let m = [
        (pair.leader.pos[0] + pair.companion.pos[0]) / 2.0,
        (pair.leader.pos[1] + pair.companion.pos[1]) / 2.0,
    ];
    let vm = [
        (pair.leader.vel[0] + pair.companion.vel[0]) / 2.0,
        (pair.leader.vel[1] + pair.companion.vel[1]) / 2.0,
    ];
    let e = sub(m, robot.pos());
    let d = norm(e).max(1e-6);
    let beta = wrap(e[1].atan2(e[0]) - robot.theta);
    let away = (vm[0] * e[0] + vm[1] * e[1]) / d;
    [(0.9 * (d - FOLLOW_DISTANCE) + away) * beta.cos().max(0.0), 1.8 * beta]
}

struct Leader {
    w: Walker,
    heading: f64,
    speed: f64,
    speed_goal: f64,
    turn: f64,
    turn_goal: f64,
    phase_left: usize,
    turn_left: usize,
}

impl Leader {
    fn advance(&mut self, rng: &mut ChaCha8Rng) {
        if self.phase_left == 0 {
            if self.speed_goal > 0.0 && rng.random::<f64>() < 0.3 {
                self.speed_goal = 0.0;
                self.phase_left = rng.random_range(15..45);
            } else {
                self.speed_goal = uniform(rng, 0.6, 1.3);
                self.phase_left = rng.random_range(60..160);
            }
        }
        self.phase_left -= 1;
        if self.turn_left == 0 {
            self.turn_goal = if rng.random::<f64>() < 0.2 {
                uniform(rng, 0.5, 0.9) * if rng.random::<bool>() { 1.0 } else { -1.0 }
            } else {
                normal(rng, 0.25)
            };
            self.turn_left = rng.random_range(20..60);
        }
        self.turn_left -= 1;
        self.speed += (self.speed_goal - self.speed).clamp(-0.06, 0.06);
        self.turn += 0.2 * (self.turn_goal - self.turn);
        // People turn as they walk; standing still they keep their heading.
        let moving = (self.speed / 0.6).min(1.0);
        self.heading = wrap(self.heading + moving * self.turn * super::DT);
        let vel = [self.speed * self.heading.cos(), self.speed * self.heading.sin()];
        self.w.vel = vel;
        self.w.pos = [self.w.pos[0] + vel[0] * super::DT, self.w.pos[1] + vel[1] * super::DT];
    }

    /// A point `ahead` m in front and `left` m to the left of the leader.
    fn frame(&self, ahead: f64, left: f64) -> [f64; 2] {
        let (c, s) = (self.heading.cos(), self.heading.sin());
        [
            self.w.pos[0] + c * ahead - s * left,
            self.w.pos[1] + s * ahead + c * left,
        ]
    }
}

/// A bystander somewhere ahead of the leader: standing, or walking in a random direction.
fn bystander(leader: &Leader, rng: &mut ChaCha8Rng) -> (Walker, [f64; 2]) {
    let at = leader.frame(uniform(rng, 3.0, 8.0), uniform(rng, -4.0, 4.0));
    let vel = if rng.random::<f64>() < 0.5 {
        [0.0, 0.0]
    } else {
        let a = uniform(rng, -PI, PI);
        let s = uniform(rng, 0.5, 1.2);
        [s * a.cos(), s * a.sin()]
    };
    (Walker::at(at), vel)
}

/// One demonstration. Draws, in order: the leader's heading, the formation, the robot's
/// heading error, the bystanders (count, then each), the clutter spots (count, then each); then
/// per step the tracker's draws, the pilot's noise, the odometry noise, then the world's.
pub fn demo(task: &FollowTask, rng: &mut ChaCha8Rng) -> Demo {
    let heading = uniform(rng, -PI, PI);
    let mut leader = Leader {
        w: Walker::at([0.0, 0.0]),
        heading,
        speed: 0.0,
        speed_goal: 0.0,
        turn: 0.0,
        turn_goal: 0.0,
        phase_left: rng.random_range(5..20),
        turn_left: 0,
    };
    let mut formation = rng.random_range(0..FORMATIONS.len());
    let mut formation_left = rng.random_range(60..160);
    let f = FORMATIONS[formation];
    let mut companion = Walker::at(leader.frame(f[0], f[1]));
    let centre = [
        (leader.w.pos[0] + companion.pos[0]) / 2.0,
        (leader.w.pos[1] + companion.pos[1]) / 2.0,
    ];
    let start = polar(centre, FOLLOW_DISTANCE + 0.3, heading + PI);
    let mut robot = Robot::new(start[0], start[1], wrap(heading + uniform(rng, -0.3, 0.3)));
    let nb = rng.random_range(task.bystanders.0..=task.bystanders.1);
    let mut bystanders: Vec<(Walker, [f64; 2])> = (0..nb).map(|_| bystander(&leader, rng)).collect();
    let nc = rng.random_range(task.clutter.0..=task.clutter.1);
    let mut clutter: Vec<[f64; 2]> = (0..nc)
        .map(|_| leader.frame(uniform(rng, 2.0, 8.0), uniform(rng, -4.0, 4.0)))
        .collect();

    let mut tracker = TrackerState::new(clutter.len());
    let mut steps = Vec::with_capacity(task.steps);
    let mut prev = [0.0, 0.0];
    for _ in 0..task.steps {
        let mut people = vec![(leader.w, true), (companion, false)];
        people.extend(bystanders.iter().map(|(w, _)| (*w, false)));
        let seen = task.tracker.observe(&robot, &people, &clutter, &mut tracker, rng);
        let desired = pilot(
            &Pair {
                leader: leader.w,
                companion,
            },
            &robot,
        );
        let action = task.pilot.command(prev, desired, rng);
        let odometry = [
            (robot.v + normal(rng, 0.01)) as f32,
            (robot.w + normal(rng, 0.01)) as f32,
        ];
        steps.push(Step {
            people: seen,
            odometry,
            action: [action[0] as f32, action[1] as f32],
            pose: [robot.x as f32, robot.y as f32, robot.theta as f32],
        });
        robot.drive(action[0], action[1]);
        prev = action;

        leader.advance(rng);
        if formation_left == 0 {
            formation = (formation + rng.random_range(1..FORMATIONS.len())) % FORMATIONS.len();
            formation_left = rng.random_range(60..160);
        }
        formation_left -= 1;
        let f = FORMATIONS[formation];
        let goal = leader.frame(f[0], f[1]);
        let g = sub(goal, companion.pos);
        let mut want = [leader.w.vel[0] + 1.2 * g[0], leader.w.vel[1] + 1.2 * g[1]];
        let s = norm(want);
        if s > 1.7 {
            want = [want[0] / s * 1.7, want[1] / s * 1.7];
        }
        companion.steer(want);
        for b in &mut bystanders {
            if norm(sub(b.0.pos, robot.pos())) > 9.0 {
                *b = bystander(&leader, rng);
            }
            b.0.steer(b.1);
        }
        for c in &mut clutter {
            if norm(sub(*c, robot.pos())) > 8.0 {
                *c = leader.frame(uniform(rng, 4.0, 8.0), uniform(rng, -4.0, 4.0));
            }
        }
    }
    Demo { steps }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pilot_closes_in_and_turns_towards_the_pair() {
        let pair = Pair {
            leader: Walker::at([3.0, 0.5]),
            companion: Walker::at([3.0, -0.5]),
        };
        let robot = Robot::new(0.0, 0.0, 0.3);
        let [v, w] = pilot(&pair, &robot);
        assert!(v > 0.0 && w < 0.0, "{v} {w}");
        // At the follow distance, facing the pair, the pair standing: no command.
        let at = Robot::new(3.0 - FOLLOW_DISTANCE, 0.0, 0.0);
        let [v, w] = pilot(&pair, &at);
        assert!(v.abs() < 1e-9 && w.abs() < 1e-9);
    }

    #[test]
    fn the_robot_keeps_up_with_the_pair() {
        let mut rng = crate::episode_rng(2, 4);
        let d = demo(&FollowTask::DEFAULT, &mut rng);
        assert_eq!(d.steps.len(), 435);
        // The primary (leader) stays in range almost always: the robot keeps up.
        let seen = d.steps.iter().filter(|s| s.people.iter().any(|p| p.primary)).count();
        assert!(seen as f64 > 0.7 * d.steps.len() as f64, "{seen}");
        let near = d
            .steps
            .iter()
            .filter(|s| s.people.iter().any(|p| p.primary && p.rho < 3.5))
            .count();
        assert!(near as f64 > 0.6 * d.steps.len() as f64, "{near}");
        assert!(d.steps.iter().any(|s| s.action[0] > 0.5), "it walks");
        assert!(d.steps.iter().any(|s| s.action[0].abs() < 0.05), "it stops");
    }
}
