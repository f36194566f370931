//! Steering: the path a robot takes from one configuration to another, sampled densely enough
//! that checking and integrating over its samples is checking and integrating over the path.

use super::pose::{Pose, Robot};
use super::posq::{posq_steer, PosqParams};
use crate::{AlgoError, Result};

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Steer {
    /// A straight line sampled every `step` metres (holonomic robots).
    Straight { step: f64 },
    /// The POSQ controller (unicycle robots).
    Posq(PosqParams),
}

impl Steer {
    /// The steer function that fits a robot: straight lines for a holonomic one, POSQ for a
    /// unicycle.
    pub fn for_robot(robot: Robot, step: f64) -> Steer {
        match robot {
            Robot::Holonomic => Steer::Straight { step },
            Robot::Unicycle { .. } => Steer::Posq(PosqParams::default()),
        }
    }

    pub fn validate(&self) -> Result<()> {
        match self {
            Steer::Straight { step } if !(*step > 0.0 && step.is_finite()) => Err(AlgoError::config(format!(
                "straight-line steering needs a step > 0 (got {step})"
            ))),
            Steer::Straight { .. } => Ok(()),
            Steer::Posq(p) => p.validate(),
        }
    }

    /// The path from `from` to `to` (both included), or None when the steer function cannot
    /// reach `to` (POSQ out of steps).
    pub fn path(&self, from: &Pose, to: &Pose) -> Option<Vec<Pose>> {
        let mut out = vec![*from];
        match self {
            Steer::Straight { step } => {
                let n = (from.planar_distance(to) / step).ceil().max(1.0) as usize;
                out.extend((1..=n).map(|k| {
                    let t = k as f64 / n as f64;
                    Pose::new(from.x + t * (to.x - from.x), from.y + t * (to.y - from.y), to.theta)
                }));
                Some(out)
            }
            Steer::Posq(p) => posq_steer(p, from, to, &mut out).then_some(out),
        }
    }
}
