//! Robot configurations and the distance the planners measure between them.

use std::f64::consts::PI;

/// A configuration: position in metres and heading in radians. A holonomic robot ignores the
/// heading (it is kept at 0), so both robots share one type and one tree.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub x: f64,
    pub y: f64,
    pub theta: f64,
}

impl Pose {
    pub fn new(x: f64, y: f64, theta: f64) -> Pose {
        Pose { x, y, theta }
    }

    pub fn planar_distance(&self, other: &Pose) -> f64 {
        // sqrt rather than hypot: several times faster, and the coordinates here (metres in a
        // room) are nowhere near the overflow hypot guards against.
        let (dx, dy) = (self.x - other.x, self.y - other.y);
        (dx * dx + dy * dy).sqrt()
    }
}

/// Wraps an angle into (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    // Most angles are in range already (the controller wraps every step); skip the division.
    if a > -PI && a <= PI {
        return a;
    }
    let mut w = a.rem_euclid(2.0 * PI);
    if w > PI {
        w -= 2.0 * PI;
    }
    w
}

/// The kind of robot: which configuration space it plans in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Robot {
    /// s = (x, y), straight-line steering.
    Holonomic,
    /// s = (x, y, θ), unicycle kinematics (thesis eqs 4.16–4.18), POSQ steering.
    /// `heading_scale` (metres per unit of heading chord) weighs orientation against position
    /// in the nearest-neighbour metric.
    Unicycle { heading_scale: f64 },
}

impl Robot {
    /// The dimension d of the configuration space (the exponent of the RRT* radius).
    pub fn dimension(&self) -> usize {
        match self {
            Robot::Holonomic => 2,
            Robot::Unicycle { .. } => 3,
        }
    }

    /// The point a pose is stored at in the k-d tree. The heading enters as
    /// κ·(cos θ, sin θ), so that −π and π are neighbours (a k-d tree has no wrap-around); the
    /// chord |e^{iθ₁} − e^{iθ₂}| equals |θ₁ − θ₂| to second order.
    pub fn embed(&self, p: &Pose) -> [f64; 4] {
        match self {
            Robot::Holonomic => [p.x, p.y, 0.0, 0.0],
            Robot::Unicycle { heading_scale } => {
                [p.x, p.y, heading_scale * p.theta.cos(), heading_scale * p.theta.sin()]
            }
        }
    }

    /// The metric of the embedding: Euclidean distance between embedded poses.
    pub fn distance(&self, a: &Pose, b: &Pose) -> f64 {
        let (ea, eb) = (self.embed(a), self.embed(b));
        ea.iter().zip(&eb).map(|(u, v)| (u - v) * (u - v)).sum::<f64>().sqrt()
    }
}
