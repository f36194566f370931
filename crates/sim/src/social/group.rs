//! The group-interaction task (thesis §5.2.1): the robot stands in a conversation group whose
//! size and shape change, among bystanders who are not part of it.
//!
//! The group is an o-space: a centre `c` and a radius `R`; each member has a slot angle and
//! walks to `c + R·(cos, sin)(slot)`. The primary interaction target (the experimenter) is
//! member 0 and never leaves. Every 4–9 s an event happens:
//! - join: a standing bystander or a newcomer walks into the widest gap (the robot's place counts
//!   as taken) and counts as a member once there;
//! - leave: a member (not the primary) walks 4–7 m away and stands there, a bystander now;
//! - reshape: the radius changes and the slots shuffle (keeping clear of the robot's place);
//! - shift: the group drifts 0.4–1.2 m (c moves at walking pace, the members with it).
//!
//! Bystanders stand 3–5.5 m from the group or walk past on straight lines; clutter spots (things
//! the tracker takes for people) stand around.
//!
//! The pilot ([`pilot`]) is group-aware: it places the robot on the group's circle, in the middle
//! of the gap between members it stands in (or the widest gap if its own has become too narrow),
//! at the conversational distance `clamp(mean member distance + 0.3, 0.95, 1.5)` m from `c`,
//! facing `c`; it goes around the outside of the circle to reach a far gap. Only members count:
//! joiners on their way, leavers and bystanders do not.

use super::perception::{Tracker, TrackerState};
use super::{norm, normal, polar, sub, uniform, wrap, Demo, Pilot, Robot, Step, Walker};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

/// The task's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroupTask {
    /// Steps per episode (10 Hz).
    pub steps: usize,
    /// Members at the start, primary included, inclusive range.
    pub members: (usize, usize),
    /// At most this many members.
    pub max_members: usize,
    /// Bystanders at the start, inclusive range.
    pub bystanders: (usize, usize),
    /// Clutter spots, inclusive range.
    pub clutter: (usize, usize),
    pub tracker: Tracker,
    pub pilot: Pilot,
}

impl GroupTask {
    /// 300 steps (30 s) per episode: 90 episodes give the thesis' ~27k samples.
    pub const DEFAULT: GroupTask = GroupTask {
        steps: 300,
        members: (2, 4),
        max_members: 5,
        bystanders: (1, 3),
        clutter: (0, 3),
        tracker: Tracker::DEFAULT,
        pilot: Pilot {
            v_range: (-0.3, 0.5),
            w_max: 0.9,
            lag: 0.3,
            noise: (0.01, 0.02),
        },
    };
}

/// Episodes whose samples add up to about the thesis' 27311.
pub const DEFAULT_EPISODES: u64 = 90;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Role {
    Member { slot: f64 },
    Joining { slot: f64 },
    Leaving { goal: [f64; 2] },
    Standing { spot: [f64; 2] },
    Passing { vel: [f64; 2] },
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Agent {
    w: Walker,
    role: Role,
}

/// The true scene the pilot sees.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// o-space centre and radius now.
    pub centre: [f64; 2],
    pub radius: f64,
    /// Positions of the current members (primary first).
    pub members: Vec<[f64; 2]>,
}

const WALK: f64 = 0.9;
const PASS_RESPAWN: f64 = 8.0;

struct World {
    centre: [f64; 2],
    centre_goal: [f64; 2],
    radius: f64,
    radius_goal: f64,
    agents: Vec<Agent>,
    clutter: Vec<[f64; 2]>,
}

impl World {
    fn slot_point(&self, slot: f64) -> [f64; 2] {
        polar(self.centre, self.radius, slot)
    }

    fn scene(&self) -> Scene {
        Scene {
            centre: self.centre,
            radius: self.radius,
            members: self
                .agents
                .iter()
                .filter(|a| matches!(a.role, Role::Member { .. }))
                .map(|a| a.w.pos)
                .collect(),
        }
    }

    /// The robot's angle around the centre, when it is near enough to count as in the group.
    fn robot_angle(&self, robot: &Robot) -> Option<f64> {
        let d = sub(robot.pos(), self.centre);
        (norm(d) < 2.5).then(|| d[1].atan2(d[0]))
    }

    /// Slot angles taken: members', joiners' and the robot's place.
    fn taken(&self, robot: &Robot) -> Vec<f64> {
        let mut v: Vec<f64> = self
            .agents
            .iter()
            .filter_map(|a| match a.role {
                Role::Member { slot } | Role::Joining { slot } => Some(slot),
                _ => None,
            })
            .collect();
        v.extend(self.robot_angle(robot));
        v
    }

    fn event(&mut self, robot: &Robot, task: &GroupTask, rng: &mut ChaCha8Rng) {
        let in_group = |r: &Role| matches!(r, Role::Member { .. } | Role::Joining { .. });
        let size = self.agents.iter().filter(|a| in_group(&a.role)).count();
        let leavers: Vec<usize> = (1..self.agents.len())
            .filter(|&i| in_group(&self.agents[i].role))
            .collect();
        let u = rng.random::<f64>();
        if u < 0.35 && size < task.max_members {
            let slot = widest_gap(&self.taken(robot)).0;
            let standing: Vec<usize> = (0..self.agents.len())
                .filter(|&i| matches!(self.agents[i].role, Role::Standing { .. }))
                .collect();
            if !standing.is_empty() && rng.random::<f64>() < 0.5 {
                let i = standing[rng.random_range(0..standing.len())];
                self.agents[i].role = Role::Joining { slot };
            } else {
                let from = polar(self.centre, uniform(rng, 4.0, 6.0), uniform(rng, -PI, PI));
                self.agents.push(Agent {
                    w: Walker::at(from),
                    role: Role::Joining { slot },
                });
            }
        } else if u < 0.65 && !leavers.is_empty() {
            let i = leavers[rng.random_range(0..leavers.len())];
            let d = sub(self.agents[i].w.pos, self.centre);
            let a = d[1].atan2(d[0]) + uniform(rng, -0.5, 0.5);
            let goal = polar(self.centre, uniform(rng, 4.0, 7.0), a);
            self.agents[i].role = Role::Leaving { goal };
        } else if u < 0.85 {
            self.radius_goal = uniform(rng, 0.55, 0.95);
            let robot_at = self.robot_angle(robot);
            for a in &mut self.agents {
                if let Role::Member { slot } | Role::Joining { slot } = &mut a.role {
                    *slot = wrap(*slot + normal(rng, 0.35));
                    if let Some(r) = robot_at {
                        let off = wrap(*slot - r);
                        if off.abs() < 0.8 {
                            *slot = wrap(r + 0.8 * off.signum());
                        }
                    }
                }
            }
        } else {
            self.centre_goal = polar(self.centre, uniform(rng, 0.4, 1.2), uniform(rng, -PI, PI));
        }
    }

    fn advance(&mut self, rng: &mut ChaCha8Rng) {
        let d = sub(self.centre_goal, self.centre);
        let dist = norm(d);
        let stepc = (0.25 * super::DT).min(dist);
        if dist > 1e-9 {
            self.centre = [
                self.centre[0] + d[0] / dist * stepc,
                self.centre[1] + d[1] / dist * stepc,
            ];
        }
        let dr = self.radius_goal - self.radius;
        self.radius += dr.clamp(-0.01, 0.01);
        let centre = self.centre;
        for k in 0..self.agents.len() {
            let role = self.agents[k].role;
            let goal = match role {
                Role::Member { slot } | Role::Joining { slot } => self.slot_point(slot),
                Role::Leaving { goal } => goal,
                Role::Standing { spot } => spot,
                Role::Passing { vel } => {
                    let a = &mut self.agents[k];
                    a.w.steer(vel);
                    if norm(sub(a.w.pos, centre)) > PASS_RESPAWN {
                        *a = passer(centre, rng);
                    }
                    continue;
                }
            };
            let a = &mut self.agents[k];
            a.w.walk_to(goal, WALK);
            let there = norm(sub(goal, a.w.pos)) < 0.25;
            a.role = match role {
                Role::Joining { slot } if there => Role::Member { slot },
                Role::Leaving { goal } if there => Role::Standing { spot: goal },
                r => r,
            };
        }
    }
}

/// Someone walking past on a straight line across the scene.
fn passer(centre: [f64; 2], rng: &mut ChaCha8Rng) -> Agent {
    let a = uniform(rng, -PI, PI);
    let from = polar(centre, 7.0, a);
    // Aimed past the group, 2.5–4 m to one side of its centre.
    let side = uniform(rng, 2.5, 4.0) * if rng.random::<bool>() { 1.0 } else { -1.0 };
    let aim = polar(centre, side, a + PI / 2.0);
    let d = sub(aim, from);
    let speed = uniform(rng, 0.6, 1.2) / norm(d);
    Agent {
        w: Walker::at(from),
        role: Role::Passing {
            vel: [d[0] * speed, d[1] * speed],
        },
    }
}

/// The bisector and width of the widest gap between `angles` (all directions free when empty).
pub fn widest_gap(angles: &[f64]) -> (f64, f64) {
    gaps(angles)
        .into_iter()
        .fold((0.0, 0.0), |best, g| if g.1 > best.1 { g } else { best })
}

/// Every gap between consecutive angles around the circle: (bisector, width), widths > 0 summing
/// to 2π. One angle gives one gap of 2π opposite it; none gives a gap of 2π at angle 0.
pub fn gaps(angles: &[f64]) -> Vec<(f64, f64)> {
    let mut a: Vec<f64> = angles.iter().map(|&x| wrap(x)).collect();
    a.sort_by(f64::total_cmp);
    if a.is_empty() {
        return vec![(0.0, 2.0 * PI)];
    }
    (0..a.len())
        .map(|i| {
            let from = a[i];
            let to = if i + 1 < a.len() { a[i + 1] } else { a[0] + 2.0 * PI };
            let width = to - from;
            (wrap(from + width / 2.0), width)
        })
        .collect()
}

/// The gap (bisector, width) that holds direction `x`.
fn gap_holding(angles: &[f64], x: f64) -> (f64, f64) {
    let gs = gaps(angles);
    *gs.iter()
        .find(|(mid, width)| wrap(x - mid).abs() <= width / 2.0)
        .unwrap_or(&gs[0])
}

/// The pilot's desired command in the true scene (before limits, noise and lag).
pub fn pilot(scene: &Scene, robot: &Robot) -> [f64; 2] {
    let c = scene.centre;
    let angle = |p: [f64; 2]| {
        let d = sub(p, c);
        d[1].atan2(d[0])
    };
    let member_angles: Vec<f64> = scene.members.iter().map(|&p| angle(p)).collect();
    let at = angle(robot.pos());
    let (mine, width) = gap_holding(&member_angles, at);
    let target_angle = if width >= 1.2 {
        mine
    } else {
        widest_gap(&member_angles).0
    };
    let mean = if scene.members.is_empty() {
        scene.radius
    } else {
        scene.members.iter().map(|&p| norm(sub(p, c))).sum::<f64>() / scene.members.len() as f64
    };
    let r = (mean + 0.3).clamp(0.95, 1.5);
    // A far gap is reached around the outside of the circle, not through it.
    let turn = wrap(target_angle - at);
    let goal = if turn.abs() > 0.9 && norm(sub(robot.pos(), c)) < r + 1.0 {
        polar(c, r + 0.5, at + 0.9 * turn.signum())
    } else {
        polar(c, r, target_angle)
    };
    drive_to(robot, goal, c)
}

/// Pose regulation of a unicycle: to `goal`, then facing `look_at`; backs up to goals close
/// behind it.
fn drive_to(robot: &Robot, goal: [f64; 2], look_at: [f64; 2]) -> [f64; 2] {
    let e = sub(goal, robot.pos());
    let d = norm(e);
    let alpha = wrap(e[1].atan2(e[0]) - robot.theta);
    let reverse = alpha.abs() > PI / 2.0 && d < 1.2;
    let (v, w_drive) = if reverse {
        (0.7 * d * alpha.cos(), 1.5 * wrap(alpha + PI))
    } else {
        (0.7 * d * alpha.cos().max(0.0), 1.5 * alpha)
    };
    let l = sub(look_at, robot.pos());
    let w_face = 1.5 * wrap(l[1].atan2(l[0]) - robot.theta);
    let blend = ((d - 0.1) / 0.4).clamp(0.0, 1.0);
    [v, blend * w_drive + (1.0 - blend) * w_face]
}

/// One demonstration. Draws, in order: the centre is the origin; the number of members, the
/// robot's place (angle, distance, heading error), each member's slot jitter, the radius; the
/// bystanders (count, then each), the clutter spots; then per step the tracker's draws, the
/// pilot's noise, and any event.
pub fn demo(task: &GroupTask, rng: &mut ChaCha8Rng) -> Demo {
    let centre = [0.0, 0.0];
    let n = rng.random_range(task.members.0..=task.members.1);
    let robot_at = uniform(rng, -PI, PI);
    let robot_pos = polar(centre, uniform(rng, 2.0, 4.0), robot_at);
    let facing = sub(centre, robot_pos);
    let mut robot = Robot::new(
        robot_pos[0],
        robot_pos[1],
        wrap(facing[1].atan2(facing[0]) + uniform(rng, -1.0, 1.0)),
    );
    let radius = uniform(rng, 0.55, 0.95);
    let mut world = World {
        centre,
        centre_goal: centre,
        radius,
        radius_goal: radius,
        agents: Vec::new(),
        clutter: Vec::new(),
    };
    for i in 0..n {
        // Spread over the circle, leaving the robot's side free.
        let slot = wrap(robot_at + 0.9 + (2.0 * PI - 1.8) * (i as f64 + 0.5) / n as f64 + normal(rng, 0.1));
        world.agents.push(Agent {
            w: Walker::at(world.slot_point(slot)),
            role: Role::Member { slot },
        });
    }
    let nb = rng.random_range(task.bystanders.0..=task.bystanders.1);
    for _ in 0..nb {
        let agent = if rng.random::<bool>() {
            let spot = polar(centre, uniform(rng, 3.0, 5.5), uniform(rng, -PI, PI));
            Agent {
                w: Walker::at(spot),
                role: Role::Standing { spot },
            }
        } else {
            passer(centre, rng)
        };
        world.agents.push(agent);
    }
    let nc = rng.random_range(task.clutter.0..=task.clutter.1);
    world.clutter = (0..nc)
        .map(|_| polar(centre, uniform(rng, 1.8, 5.0), uniform(rng, -PI, PI)))
        .collect();

    let mut tracker = TrackerState::new(world.clutter.len());
    let mut next_event = rng.random_range(40..90);
    let mut steps = Vec::with_capacity(task.steps);
    let mut prev = [0.0, 0.0];
    for j in 0..task.steps {
        let people: Vec<(Walker, bool)> = world.agents.iter().enumerate().map(|(i, a)| (a.w, i == 0)).collect();
        let seen = task.tracker.observe(&robot, &people, &world.clutter, &mut tracker, rng);
        let desired = pilot(&world.scene(), &robot);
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
        if j == next_event {
            world.event(&robot, task, rng);
            next_event = j + rng.random_range(40..90);
        }
        world.advance(rng);
    }
    Demo { steps }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_cover_the_circle() {
        let g = gaps(&[0.0, PI / 2.0, PI]);
        let total: f64 = g.iter().map(|x| x.1).sum();
        assert!((total - 2.0 * PI).abs() < 1e-12);
        let (mid, width) = widest_gap(&[0.0, PI / 2.0, PI]);
        assert!((width - PI).abs() < 1e-12);
        assert!((wrap(mid + PI / 2.0)).abs() < 1e-12, "{mid}");
        let (mid, width) = widest_gap(&[1.0]);
        assert!((width - 2.0 * PI).abs() < 1e-12 && (wrap(mid - (1.0 - PI))).abs() < 1e-12);
    }

    #[test]
    fn the_pilot_settles_in_its_gap_facing_the_centre() {
        // Three members at 0.7 m around the origin at 90°, 180° and 270°; the robot starts 3 m
        // out at 20°. It should end ~1 m from the centre near 0°, facing the centre.
        let scene = Scene {
            centre: [0.0, 0.0],
            radius: 0.7,
            members: vec![
                polar([0.0; 2], 0.7, PI / 2.0),
                polar([0.0; 2], 0.7, PI),
                polar([0.0; 2], 0.7, -PI / 2.0),
            ],
        };
        let start = polar([0.0; 2], 3.0, 0.35);
        let mut robot = Robot::new(start[0], start[1], 2.0);
        for _ in 0..400 {
            let [v, w] = pilot(&scene, &robot);
            robot.drive(v.clamp(-0.3, 0.5), w.clamp(-0.9, 0.9));
        }
        let r = norm(robot.pos());
        let at = robot.y.atan2(robot.x);
        assert!((r - 1.0).abs() < 0.05, "distance {r}");
        // Within 0.1 m of the goal the pilot only turns (a unicycle cannot step sideways), so
        // the robot settles within ~0.15 m of the gap's middle.
        assert!(at.abs() < 0.15, "angle {at}");
        let to_centre = (-robot.y).atan2(-robot.x);
        assert!(wrap(robot.theta - to_centre).abs() < 0.15, "heading {}", robot.theta);
    }

    #[test]
    fn the_pilot_is_not_the_nearest_person_rule() {
        // Two members close together on one side: the robot stays on the group's circle facing
        // the centre, not 1.3 m from the nearest person facing them.
        let scene = Scene {
            centre: [0.0, 0.0],
            radius: 0.7,
            members: vec![polar([0.0; 2], 0.7, PI * 0.75), polar([0.0; 2], 0.7, -PI * 0.75)],
        };
        let mut robot = Robot::new(2.0, 0.3, PI);
        for _ in 0..400 {
            let [v, w] = pilot(&scene, &robot);
            robot.drive(v.clamp(-0.3, 0.5), w.clamp(-0.9, 0.9));
        }
        assert!(
            (norm(robot.pos()) - 1.0).abs() < 0.05 && robot.y.abs() < 0.1,
            "{robot:?}"
        );
    }

    #[test]
    fn episodes_have_their_length_and_people_come_and_go() {
        let mut rng = crate::episode_rng(5, 2);
        let d = demo(&GroupTask::DEFAULT, &mut rng);
        assert_eq!(d.steps.len(), 300);
        let counts: Vec<usize> = d.steps.iter().map(|s| s.people.len()).collect();
        assert!(counts.iter().min() < counts.iter().max());
        assert!(d
            .steps
            .iter()
            .all(|s| s.people.iter().filter(|p| p.primary).count() <= 1));
        assert!(d
            .steps
            .iter()
            .all(|s| s.action[0].abs() <= 0.5 && s.action[1].abs() <= 0.9));
        let again = demo(&GroupTask::DEFAULT, &mut crate::episode_rng(5, 2));
        assert_eq!(d, again);
    }
}
