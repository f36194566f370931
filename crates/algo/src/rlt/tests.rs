use super::features::{dot, path_features, point_features, Person, Scene, Social, K};
use super::margin::Margin;
use super::planner::{augmented_cost, plan_fresh, Cache, EdgeSums, GridPlanner, PlannerConfig};
use crate::plan::{Disc, ObstacleMap, Pose, Rect, Robot, Steer};

fn room() -> Rect {
    Rect {
        x0: 0.0,
        y0: 0.0,
        x1: 6.0,
        y1: 4.0,
    }
}

fn line(from: (f64, f64), to: (f64, f64), step: f64) -> Vec<Pose> {
    Steer::Straight { step }
        .path(&Pose::new(from.0, from.1, 0.0), &Pose::new(to.0, to.1, 0.0))
        .unwrap()
}

fn empty_scene(goal: (f64, f64), people: Vec<Person>) -> Scene {
    Scene {
        people,
        start: Pose::new(0.5, 1.0, 0.0),
        goal: Pose::new(goal.0, goal.1, 0.0),
        map: ObstacleMap::empty(room()).unwrap(),
    }
}

#[test]
fn feature_sums_of_a_straight_line_match_the_integrals() {
    let (l, h) = (4.0, 0.01);
    let scene = empty_scene((4.5, 1.0), vec![]);
    let f = path_features(&scene, Social::S1, &line((0.5, 1.0), (4.5, 1.0), h));
    assert!((f[0] - l).abs() < 1e-9);
    // Right Riemann sum of ∫₀ᴸ (L − s) ds with step h: L²/2 − L·h/2, exactly.
    assert!((f[4] - (l * l / 2.0 - l * h / 2.0)).abs() < 1e-9);
    assert!((f[5] - (l - (1.0 - (-l).exp()))).abs() < h);
    assert!((f[6] - ((1.0 + l) * (1.0 + l).ln() - l)).abs() < h);
    assert_eq!((f[1], f[2], f[3], f[7]), (0.0, 0.0, 0.0, 0.0));
    // Across a person, sideways: each S1 Gaussian integrates to √(2π)σ·exp(−offset²/2σ²)
    // (offset along the heading; σ = 0.5, 0.35, 0.3).
    let person = Person {
        x: 3.0,
        y: 2.0,
        theta: 0.0,
    };
    let scene = empty_scene((5.0, 2.0), vec![person]);
    let f = path_features(&scene, Social::S1, &line((3.0, -10.0), (3.0, 14.0), 0.001));
    let root = (2.0 * std::f64::consts::PI).sqrt();
    for (k, (offset, sigma)) in [(0.8f64, 0.5f64), (-0.5, 0.35), (0.0, 0.3)].into_iter().enumerate() {
        let expected = root * sigma * (-offset * offset / (2.0 * sigma * sigma)).exp();
        assert!(
            (f[1 + k] - expected).abs() < 1e-6,
            "S1 feature {k}: {} vs {expected}",
            f[1 + k]
        );
    }
    // S2: in front within 0.75 m every cone sees the robot; behind at 1 m none does.
    let s2 = point_features(&scene, Social::S2, 3.5, 2.0);
    assert_eq!(&s2[1..4], &[1.0, 1.0, 1.0]);
    let s2 = point_features(&scene, Social::S2, 2.0, 2.0);
    assert_eq!(&s2[1..4], &[0.0, 0.0, 0.0]);
}

#[test]
fn obstacle_feature_is_stable_and_falls_off() {
    let mut scene = empty_scene((5.0, 2.0), vec![]);
    scene.map = ObstacleMap::new(room(), vec![Disc { x: 3.0, y: 2.0, r: 0.5 }], vec![], 0.1).unwrap();
    assert_eq!(point_features(&scene, Social::S1, 3.0, 2.0)[7], 1.0);
    let near = point_features(&scene, Social::S1, 3.75, 2.0)[7];
    let far = point_features(&scene, Social::S1, 5.0, 2.0)[7];
    assert!((near - 0.5).abs() < 1e-12 && far < near && far > 0.0);
}

#[test]
fn margin_is_zero_on_the_demonstration_and_one_per_metre_away_from_it() {
    let demo = line((0.5, 1.0), (5.5, 1.0), 0.05);
    let m = Margin::new(&demo, &room(), 0.5, 0.05).unwrap();
    assert!(m.path_loss(&demo) < 1e-9);
    let away = line((1.0, 3.0), (5.0, 3.0), 0.05);
    assert!((m.path_loss(&away) - 4.0).abs() < 1e-9);
    // Halfway (0.25 m off, r = 0.5): half a unit per metre.
    let half = line((1.0, 1.25), (5.0, 1.25), 0.05);
    assert!((m.path_loss(&half) - 2.0).abs() < 1e-9);
    assert!(Margin::new(&[], &room(), 0.5, 0.05).is_err());
}

#[test]
fn augmented_costs_stay_positive() {
    let mut f = [0.0; K];
    f[0] = 2.0;
    let e = EdgeSums { f, loss: 2.0 };
    let mut w = [0.0; K];
    w[0] = 1.0;
    assert!((augmented_cost(&w, 0.5, &e, 1e-3) - 1.0).abs() < 1e-9);
    assert!(augmented_cost(&w, 5.0, &e, 1e-3) > 0.0);
    assert!(augmented_cost(&[0.0; K], 0.0, &EdgeSums { f: [0.0; K], loss: 0.0 }, 0.0) > 0.0);
}

fn social_scene() -> Scene {
    let mut s = empty_scene(
        (5.5, 2.0),
        vec![
            Person {
                x: 3.0,
                y: 2.0,
                theta: 1.0,
            },
            Person {
                x: 2.0,
                y: 3.0,
                theta: -2.0,
            },
        ],
    );
    s.start = Pose::new(0.5, 2.0, 0.0);
    s.map = ObstacleMap::new(room(), vec![Disc { x: 4.2, y: 1.5, r: 0.4 }], vec![], 0.2).unwrap();
    s
}

#[test]
fn cached_planning_matches_fresh_rrt_star_under_learned_costs() {
    let scene = social_scene();
    let demo = line((0.5, 2.0), (5.5, 2.0), 0.05);
    let margin = Margin::new(&demo, &scene.map.bounds, 0.5, 0.05).unwrap();
    for robot in [Robot::Holonomic, Robot::Unicycle { heading_scale: 0.5 }] {
        let mut cfg = PlannerConfig::new(robot);
        cfg.vertices = 300;
        cfg.goal_radius = 0.5;
        let cache = Cache::build(&cfg, &scene, Social::S1, Some(&margin), 5).unwrap();
        assert_eq!(cache.len(), 300);
        for w in [
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            [1.0, 2.0, 1.0, 4.0, 0.05, 0.0, 0.3, 0.5],
        ] {
            let cached = cache.plan(&cfg, &scene, &w, 0.5).unwrap();
            let fresh = plan_fresh(&cfg, &scene, Social::S1, Some(&margin), 5, &w, 0.5).unwrap();
            assert_eq!(cached, fresh);
            // The cached feature sums are those of the dense path the tree stands for.
            let again = path_features(&scene, Social::S1, &cached.path);
            for (a, c) in again.iter().zip(&cached.features) {
                assert!((a - c).abs() < 1e-6 * a.abs().max(1.0));
            }
            assert!(scene.map.path_is_free(&cached.path));
            assert!(cached.path.last().unwrap().planar_distance(&scene.goal) <= cfg.goal_radius);
        }
    }
}

#[test]
fn mmp_plans_near_straight_paths_in_an_empty_room_and_refuses_the_unicycle() {
    let scene = empty_scene((5.5, 3.0), vec![]);
    let mut cfg = PlannerConfig::new(Robot::Holonomic);
    cfg.grid_resolution = 0.25;
    let g = GridPlanner::new(&cfg, &scene, Social::S1, None).unwrap();
    let mut w = [0.0; K];
    w[0] = 1.0;
    let planned = g.plan(&cfg, &scene, &w, 0.0).unwrap();
    let straight = scene.start.planar_distance(&scene.goal);
    // An 8-connected grid path is at most 1/cos(22.5°) ≈ 1.082 times the straight line.
    assert!(planned.features[0] <= straight * 1.0824 + cfg.grid_resolution);
    assert!((dot(&w, &planned.features) - planned.features[0]).abs() < 1e-12);
    assert!(GridPlanner::new(
        &PlannerConfig::new(Robot::Unicycle { heading_scale: 0.5 }),
        &scene,
        Social::S1,
        None
    )
    .is_err());
}
