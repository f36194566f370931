use super::astar::{astar, Grid};
use super::neighbours::Neighbours;
use super::posq::{posq_steer, PosqParams};
use super::rrt_star::{default_gamma, edge_summary, plan_cached, rrt_star, sample_extensions, Params, Problem, Tree};
use super::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

fn room() -> Rect {
    Rect {
        x0: 0.0,
        y0: 0.0,
        x1: 10.0,
        y1: 10.0,
    }
}

fn planar_length(path: &[Pose]) -> f64 {
    path.windows(2).map(|w| w[0].planar_distance(&w[1])).sum()
}

#[test]
fn neighbour_queries_match_brute_force() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for robot in [Robot::Holonomic, Robot::Unicycle { heading_scale: 0.5 }] {
        let mut index = Neighbours::new(robot);
        let mut poses = Vec::new();
        for _ in 0..400 {
            let p = Pose::new(
                rng.random_range(0.0..10.0),
                rng.random_range(0.0..10.0),
                rng.random_range(-PI..PI),
            );
            let p = if robot == Robot::Holonomic {
                Pose::new(p.x, p.y, 0.0)
            } else {
                p
            };
            index.add(&p).unwrap();
            poses.push(p);
        }
        for _ in 0..50 {
            let q = Pose::new(
                rng.random_range(0.0..10.0),
                rng.random_range(0.0..10.0),
                rng.random_range(-PI..PI),
            );
            let d: Vec<f64> = poses.iter().map(|p| robot.distance(p, &q)).collect();
            let best = (0..d.len()).min_by(|&a, &b| d[a].total_cmp(&d[b])).unwrap();
            assert_eq!(index.nearest(&q), Some(best));
            let within: Vec<usize> = (0..d.len()).filter(|&i| d[i] <= 1.3).collect();
            assert_eq!(index.within(&q, 1.3), within);
        }
    }
}

fn length_problem(map: &ObstacleMap, robot: Robot) -> Problem<'_> {
    Problem {
        robot,
        map,
        steer: Steer::for_robot(robot, 0.05),
        start: Pose::new(1.0, 1.0, 0.0),
        goal: Pose::new(9.0, 8.0, 0.0),
        goal_radius: 0.05,
    }
}

fn params(map: &ObstacleMap, robot: Robot, vertices: usize, seed: u64) -> Params {
    Params {
        vertices,
        eta: 1.5,
        gamma: default_gamma(robot, map),
        goal_bias: 0.05,
        seed,
    }
}

#[test]
fn rrt_star_in_empty_space_approaches_the_straight_line() {
    let map = ObstacleMap::empty(room()).unwrap();
    let p = length_problem(&map, Robot::Holonomic);
    let straight = p.start.planar_distance(&p.goal);
    let mut mean_ratio = Vec::new();
    for vertices in [100, 400, 2500] {
        let mut total = 0.0;
        for seed in 0..3 {
            let (tree, _) = rrt_star(&p, params(&map, p.robot, vertices, seed), planar_length, |l: &f64| *l).unwrap();
            let v = tree.best_in_goal(&p.goal, p.goal_radius).expect("goal reached");
            let path = tree.dense_path(&p.steer, v).unwrap();
            assert!((planar_length(&path) - tree.cost[v]).abs() < 1e-9);
            total += tree.cost[v] / straight;
        }
        mean_ratio.push(total / 3.0);
    }
    assert!(mean_ratio.windows(2).all(|w| w[1] < w[0]), "{mean_ratio:?}");
    assert!(mean_ratio[2] < 1.02, "{mean_ratio:?}");
}

#[test]
fn posq_reaches_its_goals_and_follows_the_unicycle() {
    let params = PosqParams::default();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..300 {
        let from = Pose::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-PI..PI),
        );
        let to = Pose::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-PI..PI),
        );
        let mut path = vec![from];
        assert!(posq_steer(&params, &from, &to, &mut path), "{from:?} → {to:?}");
        // The last pose is the target; the one before it is the last integrated pose, which
        // arrived within the tolerances.
        let (last, arrived) = (path[path.len() - 1], path[path.len() - 2]);
        assert_eq!(last, to);
        assert!(arrived.planar_distance(&to) < params.rho_tolerance);
        assert!(wrap_angle(arrived.theta - to.theta).abs() < params.phi_tolerance);
        for w in path[..path.len() - 1].windows(2) {
            let (a, b) = (w[0], w[1]);
            // Unicycle: the displacement over a step with constant (v, ω) lies along the
            // mean heading (no sideways motion), and speed ≤ K_ρ.
            let dtheta = wrap_angle(b.theta - a.theta);
            let mid = a.theta + dtheta / 2.0;
            let (dx, dy) = (b.x - a.x, b.y - a.y);
            assert!((-dx * mid.sin() + dy * mid.cos()).abs() < 1e-9);
            assert!(dx.hypot(dy) <= params.k_rho * params.dt + 1e-12);
        }
    }
}

#[test]
fn posq_rejects_unstable_gains() {
    let p = PosqParams {
        k_alpha: 0.5,
        ..PosqParams::default()
    };
    assert!(p.validate().is_err());
    assert!(PosqParams::default().validate().is_ok());
}

/// A cost that is not the path length, so that the wiring really depends on it.
fn weighted(summary: &(f64, f64), w: f64) -> f64 {
    summary.0 + w * summary.1
}

fn summary_of(map: &ObstacleMap) -> impl Fn(&[Pose]) -> (f64, f64) + '_ {
    move |path: &[Pose]| {
        let len = planar_length(path);
        let near_obstacle: f64 = path
            .windows(2)
            .map(|w| w[0].planar_distance(&w[1]) / (0.2 + map.obstacle_distance(w[1].x, w[1].y)))
            .sum();
        (len, near_obstacle)
    }
}

fn assert_consistent(tree: &Tree, exts: &[rrt_star::Extension<(f64, f64)>], w: f64) {
    for v in 1..tree.len() {
        let (p, e) = tree.parent[v].unwrap();
        let c = tree.cost[p] + weighted(edge_summary(exts, e), w);
        assert!((c - tree.cost[v]).abs() < 1e-9 * c.max(1.0), "vertex {v}");
    }
}

#[test]
fn cached_planning_builds_the_same_tree_as_rrt_star() {
    let map = ObstacleMap::new(
        room(),
        vec![Disc { x: 5.0, y: 5.0, r: 1.5 }],
        vec![Rect {
            x0: 2.0,
            y0: 6.0,
            x1: 3.0,
            y1: 9.0,
        }],
        0.2,
    )
    .unwrap();
    for robot in [Robot::Holonomic, Robot::Unicycle { heading_scale: 0.5 }] {
        let p = length_problem(&map, robot);
        let prm = params(&map, robot, 400, 7);
        let cache = sample_extensions(&p, prm, summary_of(&map)).unwrap();
        for w in [0.0, 2.0] {
            let (fresh, fresh_exts) = rrt_star(&p, prm, summary_of(&map), |s: &(f64, f64)| weighted(s, w)).unwrap();
            let cached = plan_cached(p.start, &cache, |s: &(f64, f64)| weighted(s, w)).unwrap();
            assert_eq!(fresh_exts, cache);
            assert_eq!(fresh, cached);
            assert_consistent(&cached, &cache, w);
            let goal = cached.best_in_goal(&p.goal, 0.5).expect("goal region reached");
            assert_eq!(fresh.best_in_goal(&p.goal, 0.5), Some(goal));
            let path = cached.dense_path(&p.steer, goal).unwrap();
            assert!(map.path_is_free(&path));
        }
        // Costs change the wiring (or the test above would prove little).
        let a = plan_cached(p.start, &cache, |s: &(f64, f64)| weighted(s, 0.0)).unwrap();
        let b = plan_cached(p.start, &cache, |s: &(f64, f64)| weighted(s, 2.0)).unwrap();
        assert_ne!(a.parent, b.parent);
    }
}

#[test]
fn planning_rejects_bad_input() {
    let map = ObstacleMap::new(room(), vec![Disc { x: 1.0, y: 1.0, r: 0.5 }], vec![], 0.1).unwrap();
    let p = length_problem(&map, Robot::Holonomic);
    assert!(sample_extensions(&p, params(&map, p.robot, 10, 0), planar_length).is_err());
    let map = ObstacleMap::empty(room()).unwrap();
    let p = length_problem(&map, Robot::Holonomic);
    let cache = sample_extensions(&p, params(&map, p.robot, 50, 0), planar_length).unwrap();
    assert!(plan_cached(p.start, &cache, |_: &f64| -1.0).is_err());
    assert!(ObstacleMap::new(room(), vec![], vec![], 6.0).is_err());
}

/// Dijkstra by brute force: repeatedly settle the cheapest unsettled node, O(V²).
fn brute_dijkstra(grid: &Grid, free: &[bool], cost: &dyn Fn(usize, usize) -> f64, s: usize, t: usize) -> Option<f64> {
    let n = grid.len();
    let mut d = vec![f64::INFINITY; n];
    let mut done = vec![false; n];
    if !free[s] || !free[t] {
        return None;
    }
    d[s] = 0.0;
    loop {
        let u = (0..n)
            .filter(|&u| !done[u] && d[u].is_finite())
            .min_by(|&a, &b| d[a].total_cmp(&d[b]))?;
        if u == t {
            return Some(d[t]);
        }
        done[u] = true;
        for v in 0..n {
            let (du, dv) = (grid.pose(u), grid.pose(v));
            let adjacent =
                u != v && (du.x - dv.x).abs() < 1.5 * grid.resolution && (du.y - dv.y).abs() < 1.5 * grid.resolution;
            if adjacent && free[v] {
                d[v] = d[v].min(d[u] + cost(u, v));
            }
        }
    }
}

#[test]
fn astar_equals_brute_force_dijkstra_on_small_grids() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for case in 0..30 {
        let bounds = Rect {
            x0: 0.0,
            y0: 0.0,
            x1: rng.random_range(1.0..3.0),
            y1: rng.random_range(1.0..3.0),
        };
        let grid = Grid::over(&bounds, 0.4).unwrap();
        let free: Vec<bool> = (0..grid.len()).map(|_| rng.random::<f64>() > 0.25).collect();
        // Cost per metre at each node ≥ 1; an edge costs its length × the mean of its ends.
        let density: Vec<f64> = (0..grid.len()).map(|_| rng.random_range(1.0..5.0)).collect();
        let cost = |a: usize, b: usize| grid.pose(a).planar_distance(&grid.pose(b)) * 0.5 * (density[a] + density[b]);
        let (s, t) = (0, grid.len() - 1);
        let expected = brute_dijkstra(&grid, &free, &cost, s, t);
        for h in [0.0, 1.0] {
            let got = astar(&grid, s, t, |v| free[v], cost, h).unwrap();
            match (&got, expected) {
                (None, None) => {}
                (Some((path, c)), Some(e)) => {
                    assert!((c - e).abs() < 1e-9, "case {case}: {c} vs {e}");
                    let along: f64 = path.windows(2).map(|w| cost(w[0], w[1])).sum();
                    assert!((along - c).abs() < 1e-9);
                    assert!(path.iter().all(|&v| free[v]));
                }
                _ => panic!("case {case}: {got:?} vs {expected:?}"),
            }
        }
    }
}

/// A box drawn into an occupancy grid and the same box as a shape: the grid's distances agree
/// with the closed form to within a cell, and RRT* around it stays clear of its cells.
#[test]
fn a_grid_map_agrees_with_the_same_box_as_a_shape_and_is_planned_around() {
    let (res, w, h) = (0.1, 100, 100);
    let mut cells = vec![0i64; w * h];
    // Cells 40..60 × 20..80: the box [4, 6] × [2, 8].
    for j in 20..80 {
        for i in 40..60 {
            cells[j * w + i] = 100;
        }
    }
    let grid = DistanceGrid::from_occupancy(0.0, 0.0, res, w, h, &cells, Unknown::Occupied).unwrap();
    let on_grid = ObstacleMap::from_grid(grid, 0.2).unwrap();
    assert_eq!(on_grid.bounds, room());
    let shape = Rect {
        x0: 4.0,
        y0: 2.0,
        x1: 6.0,
        y1: 8.0,
    };
    let analytic = ObstacleMap::new(room(), vec![], vec![shape], 0.2).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for _ in 0..2000 {
        let (x, y) = (rng.random_range(0.05..9.95), rng.random_range(0.05..9.95));
        let (a, b) = (on_grid.obstacle_distance(x, y), analytic.obstacle_distance(x, y));
        assert!((a - b).abs() <= res, "({x}, {y}): grid {a}, shape {b}");
    }
    let p = Problem {
        start: Pose::new(1.0, 5.0, 0.0),
        goal: Pose::new(9.0, 5.0, 0.0),
        goal_radius: 0.3,
        ..length_problem(&on_grid, Robot::Holonomic)
    };
    let (tree, _) = rrt_star(&p, params(&on_grid, p.robot, 1500, 3), planar_length, |l: &f64| *l).unwrap();
    let goal = tree.best_in_goal(&p.goal, p.goal_radius).expect("reaches the goal");
    let path = tree.dense_path(&p.steer, goal).unwrap();
    assert!(on_grid.path_is_free(&path));
    // Around the box, not through it: longer than the straight 8 m.
    assert!(planar_length(&path) > 8.5);
}
