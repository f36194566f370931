//! The social-navigation features of thesis §4.5.1 (benchmarks.md §3), as densities per metre
//! of path, and their integrals along paths (the feature sums F(ρ) of eq 4.4).
//!
//! Feature vector (K = 8):
//! 0. length: 1 per metre, so that w = e₀ is the shortest-path cost the learners start from
//!    (the thesis initialises with "a cost function that only favours shortest paths" and does
//!    not list the feature that makes it; this is it);
//! 1–3. social: S1 (three isotropic Gaussians per person, in front of, behind and on the
//!    person, summed over people) or S2 (three field-of-view indicators, 1 when any person
//!    sees the robot within a distance and half-angle);
//! 4–6. goal distance d: linear d, exponential 1 − e^(−d), logarithmic ln(1 + d);
//! 7. obstacle: r₀/(r₀ + d_obs), a reciprocal of the distance to the nearest obstacle made
//!    stable at d_obs = 0 (it is 1 there, and falls off over r₀ = 0.25 m).
//!
//! Every feature is ≥ 0, so a cost wᵀf with w ≥ 0 is ≥ 0. An edge's feature sum is the right
//! Riemann sum Σ_k |s_k − s_{k−1}|·f(s_k) over the densely steered path, so longer edges cost
//! more.

use crate::plan::{ObstacleMap, Pose};

pub const K: usize = 8;

/// Names of the features under each social set, in order.
pub fn feature_names(social: Social) -> [&'static str; K] {
    let s = match social {
        Social::S1 => ["s1_front", "s1_behind", "s1_on"],
        Social::S2 => ["s2_far_cone", "s2_near_cone", "s2_personal"],
    };
    [
        "length",
        s[0],
        s[1],
        s[2],
        "goal_linear",
        "goal_exponential",
        "goal_logarithmic",
        "obstacle",
    ]
}

/// Which social features a cost uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Social {
    S1,
    S2,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Person {
    pub x: f64,
    pub y: f64,
    /// Facing direction (rad).
    pub theta: f64,
}

/// What the features see of a demonstration's situation: the people, the goal, the obstacles.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    pub people: Vec<Person>,
    pub start: Pose,
    pub goal: Pose,
    pub map: ObstacleMap,
}

/// S1: (offset along the person's heading in m, σ in m) of the front, behind and on-person
/// Gaussians.
const S1_GAUSSIANS: [(f64, f64); 3] = [(0.8, 0.5), (-0.5, 0.35), (0.0, 0.3)];
/// S2: (distance in m, half-angle in rad) of the field-of-view indicators: a long narrow cone,
/// a short wide one, and personal space all around.
const S2_CONES: [(f64, f64); 3] = [(3.0, 0.5), (1.5, 1.0), (0.75, std::f64::consts::PI)];
/// The longest reach of the cones.
const S2_REACH: f64 = 3.0;
const OBSTACLE_SCALE: f64 = 0.25;

/// The features of one scene, ready to evaluate: the people's headings as unit vectors, so
/// that the per-point work is a few exponentials (this runs at every integration step of
/// every steered edge: tens of millions of times per RLT* cache).
pub struct FeatureMap<'a> {
    scene: &'a Scene,
    social: Social,
    /// (x, y, cos θ, sin θ) per person.
    people: Vec<[f64; 4]>,
}

/// Below this exponent a Gaussian is taken as 0 (e^−40 ≈ 4e−18: below any sum it joins).
const NEGLIGIBLE_EXPONENT: f64 = -40.0;

impl<'a> FeatureMap<'a> {
    pub fn new(scene: &'a Scene, social: Social) -> FeatureMap<'a> {
        let people = scene
            .people
            .iter()
            .map(|p| [p.x, p.y, p.theta.cos(), p.theta.sin()])
            .collect();
        FeatureMap { scene, social, people }
    }

    /// The feature densities at (x, y).
    pub fn point(&self, x: f64, y: f64) -> [f64; K] {
        let mut f = [0.0; K];
        f[0] = 1.0;
        match self.social {
            Social::S1 => {
                for &[px, py, c, s] in &self.people {
                    for (k, &(offset, sigma)) in S1_GAUSSIANS.iter().enumerate() {
                        let (dx, dy) = (x - px - offset * c, y - py - offset * s);
                        let e = -(dx * dx + dy * dy) / (2.0 * sigma * sigma);
                        if e > NEGLIGIBLE_EXPONENT {
                            f[1 + k] += e.exp();
                        }
                    }
                }
            }
            Social::S2 => {
                for &[px, py, c, s] in &self.people {
                    let (dx, dy) = (x - px, y - py);
                    let d = (dx * dx + dy * dy).sqrt();
                    if d >= S2_REACH {
                        continue;
                    }
                    // The bearing of the robot from the person's heading: the angle between
                    // (dx, dy) and (cos θ, sin θ).
                    let bearing = (c * dy - s * dx).atan2(c * dx + s * dy).abs();
                    for (k, &(reach, half_angle)) in S2_CONES.iter().enumerate() {
                        if d < reach && bearing <= half_angle {
                            f[1 + k] = 1.0;
                        }
                    }
                }
            }
        }
        let (gx, gy) = (x - self.scene.goal.x, y - self.scene.goal.y);
        let d = (gx * gx + gy * gy).sqrt();
        f[4] = d;
        f[5] = 1.0 - (-d).exp();
        f[6] = d.ln_1p();
        f[7] = OBSTACLE_SCALE / (OBSTACLE_SCALE + self.scene.map.obstacle_distance(x, y));
        f
    }

    /// F of a densely sampled path.
    pub fn path(&self, path: &[Pose]) -> [f64; K] {
        let mut total = [0.0; K];
        for w in path.windows(2) {
            let ds = w[0].planar_distance(&w[1]);
            if ds == 0.0 {
                continue;
            }
            let f = self.point(w[1].x, w[1].y);
            for (t, v) in total.iter_mut().zip(f) {
                *t += ds * v;
            }
        }
        total
    }
}

/// The feature densities at (x, y).
#[cfg(test)]
pub fn point_features(scene: &Scene, social: Social, x: f64, y: f64) -> [f64; K] {
    FeatureMap::new(scene, social).point(x, y)
}

/// F of a densely sampled path.
pub fn path_features(scene: &Scene, social: Social, path: &[Pose]) -> [f64; K] {
    FeatureMap::new(scene, social).path(path)
}

pub fn dot(w: &[f64; K], f: &[f64; K]) -> f64 {
    w.iter().zip(f).map(|(a, b)| a * b).sum()
}

/// The cost density wᵀf(x, y) under the feature set `social` at the centres of an `nx × ny`
/// grid of cells over the scene's room, row-major from the room's low-y edge (a cost map).
pub fn cost_grid(scene: &Scene, social: Social, w: &[f64; K], nx: usize, ny: usize) -> Vec<f64> {
    let b = &scene.map.bounds;
    let features = FeatureMap::new(scene, social);
    let (dx, dy) = (b.width() / nx.max(1) as f64, b.height() / ny.max(1) as f64);
    (0..ny)
        .flat_map(|j| (0..nx).map(move |i| (i, j)))
        .map(|(i, j)| {
            let (x, y) = (b.x0 + (i as f64 + 0.5) * dx, b.y0 + (j as f64 + 0.5) * dy);
            dot(w, &features.point(x, y))
        })
        .collect()
}
