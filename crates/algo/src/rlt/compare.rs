//! How close a planned path comes to a demonstrated one, for data without a ground-truth cost
//! (recordings): the held-out scores of a learned planner are distances between paths.

use crate::plan::Pose;

/// Distance from (x, y) to the segment a–b.
fn segment_distance(x: f64, y: f64, a: &Pose, b: &Pose) -> f64 {
    let (dx, dy) = (b.x - a.x, b.y - a.y);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((x - a.x) * dx + (y - a.y) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (px, py) = (a.x + t * dx - x, a.y + t * dy - y);
    (px * px + py * py).sqrt()
}

/// Mean over the demonstration's points of the distance to the nearest point of the planned
/// path (as a polyline, so that its sampling does not matter). NaN when either is empty.
pub fn mean_closest_point_distance(demo: &[Pose], planned: &[Pose]) -> f64 {
    if demo.is_empty() || planned.is_empty() {
        return f64::NAN;
    }
    let nearest = |p: &Pose| {
        if planned.len() == 1 {
            return p.planar_distance(&planned[0]);
        }
        planned
            .windows(2)
            .map(|w| segment_distance(p.x, p.y, &w[0], &w[1]))
            .fold(f64::INFINITY, f64::min)
    };
    demo.iter().map(nearest).sum::<f64>() / demo.len() as f64
}

/// Distance between the two paths' last points (where each ended up). NaN when either is empty.
pub fn final_point_distance(demo: &[Pose], planned: &[Pose]) -> f64 {
    match (demo.last(), planned.last()) {
        (Some(a), Some(b)) => a.planar_distance(b),
        _ => f64::NAN,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(points: &[(f64, f64)]) -> Vec<Pose> {
        points.iter().map(|&(x, y)| Pose::new(x, y, 0.0)).collect()
    }

    #[test]
    fn distances_between_known_paths() {
        let planned = line(&[(0.0, 0.0), (4.0, 0.0)]);
        // 1 m above the segment, then beyond its end (the end point is nearest).
        let demo = line(&[(1.0, 1.0), (3.0, 1.0), (7.0, 4.0)]);
        let want = (1.0 + 1.0 + 5.0) / 3.0;
        assert!((mean_closest_point_distance(&demo, &planned) - want).abs() < 1e-12);
        assert!((final_point_distance(&demo, &planned) - 5.0).abs() < 1e-12);
        // A path is at distance 0 from itself however it is sampled.
        let fine = line(&[(0.0, 0.0), (1.0, 0.0), (2.5, 0.0), (4.0, 0.0)]);
        assert_eq!(mean_closest_point_distance(&fine, &planned), 0.0);
        assert!(mean_closest_point_distance(&[], &planned).is_nan());
    }
}
