use super::*;

/// 4 × 4 cells of 0.5 m: x in (0, 2], y in (−1, 1].
fn small(person_radius: f32) -> Renderer {
    Renderer::new(ImageSpec {
        x_min: 0.0,
        x_max: 2.0,
        y_max: 1.0,
        cell: 0.5,
        person_radius,
        velocity_scale: 1.0,
    })
    .unwrap()
}

fn person(rho: f32, phi: f32, rho_dot: f32, phi_dot: f32, primary: bool) -> Person {
    Person {
        rho,
        phi,
        rho_dot,
        phi_dot,
        primary,
    }
}

/// The image with `cells` set to their values, everything else 0.
fn image(r: &Renderer, cells: &[((usize, usize), f32)]) -> Vec<f32> {
    let mut v = vec![0.0; r.len()];
    for &((row, col), value) in cells {
        v[row * r.shape().1 + col] = value;
    }
    v
}

#[test]
fn shapes_and_bad_specs() {
    assert_eq!(small(0.0).shape(), (4, 4));
    assert_eq!(Renderer::new(ImageSpec::default()).unwrap().shape(), (60, 60));
    let bad = |f: fn(&mut ImageSpec)| {
        let mut s = ImageSpec::default();
        f(&mut s);
        Renderer::new(s).unwrap_err()
    };
    assert!(bad(|s| s.cell = 0.0).to_string().contains("`cell`"));
    assert!(bad(|s| s.cell = 0.07).to_string().contains("whole number"));
    assert!(bad(|s| s.x_max = -2.0).to_string().contains("`x_max`"));
    assert!(bad(|s| s.y_max = f32::NAN).to_string().contains("`y_max`"));
    assert!(bad(|s| s.person_radius = -1.0).to_string().contains("person_radius"));
    assert!(bad(|s| s.cell = 0.001).to_string().contains("more than"));
}

#[test]
fn a_still_person_is_one_cell_and_a_primary_is_two() {
    let r = small(0.0);
    // x = 1.2, y = 0: row floor(0.8 / 0.5) = 1; y = 0 lies between columns 1 and 2 → column 2.
    assert_eq!(
        r.render(&[person(1.2, 0.0, 0.0, 0.0, false)]),
        image(&r, &[((1, 2), 1.0)])
    );
    // Straight left, 0.7 m: x ≈ 0 (cos π/2 ≈ 6e-17) is outside (0, 2]... so at a small angle:
    // ρ = 0.8, φ = 0.5: x = 0.702, y = 0.384 → row 2, column 1.
    assert_eq!(
        r.render(&[person(0.8, 0.5, 0.0, 0.0, true)]),
        image(&r, &[((2, 1), 2.0)])
    );
    // A primary and a person in the same cell: 2 wins whatever the order.
    let both = [person(1.2, 0.0, 0.0, 0.0, true), person(1.3, 0.0, 0.0, 0.0, false)];
    assert_eq!(r.render(&both), image(&r, &[((1, 2), 2.0)]));
    let mut rev = both;
    rev.reverse();
    assert_eq!(r.render(&rev), image(&r, &[((1, 2), 2.0)]));
    assert_eq!(r.render(&[]), image(&r, &[]));
}

#[test]
fn a_person_on_cell_boundaries_goes_to_the_smaller_x_and_y() {
    let r = small(0.0);
    // x = 1.5 exactly: between rows 0 (x in (1.5, 2]) and 1 (x in (1, 1.5]) → row 1.
    assert_eq!(
        r.render(&[person(1.5, 0.0, 0.0, 0.0, false)]),
        image(&r, &[((1, 2), 1.0)])
    );
    // x = 2 exactly is the far edge, inside; y = 0 → column 2.
    assert_eq!(
        r.render(&[person(2.0, 0.0, 0.0, 0.0, false)]),
        image(&r, &[((0, 2), 1.0)])
    );
    assert_eq!(r.cell_of(1.0, 0.5), Some((2, 1)));
    assert_eq!(r.cell_of(1.0, 1.0), Some((2, 0)));
    assert_eq!(r.cell_of(1.0, -1.0), None);
    assert_eq!(r.cell_of(0.0, 0.0), None);
}

#[test]
fn velocities_are_lines_as_long_as_the_speed() {
    let r = small(0.0);
    // Moving away at 1 m/s from x = 0.75: the line reaches x = 1.75 → rows 2, 1, 0 of column 2.
    let away = person(0.75, 0.0, 1.0, 0.0, false);
    assert_eq!(
        r.render(&[away]),
        image(&r, &[((2, 2), 1.0), ((1, 2), 1.0), ((0, 2), 1.0)])
    );
    // Moving left at 0.8 m/s (ρ φ̇ = 1.25 · 0.64) from (1.25, 0): y from 0 to 0.8 → columns 2, 1,
    // 0 of row 1, with the primary's value.
    let left = person(1.25, 0.0, 0.0, 0.64, true);
    assert_eq!(
        r.render(&[left]),
        image(&r, &[((1, 2), 2.0), ((1, 1), 2.0), ((1, 0), 2.0)])
    );
    // Twice the scale, twice the length: from x = 0.75 at 0.5 m/s → 1.75.
    let slow = person(0.75, 0.0, 0.5, 0.0, false);
    let r2 = Renderer::new(ImageSpec {
        velocity_scale: 2.0,
        ..*r.spec()
    })
    .unwrap();
    assert_eq!(r2.render(&[slow]), r.render(&[away]));
    // A line leaving the grid is cut at its edge; a huge speed does not loop forever.
    let fast = person(1.8, 0.0, 1e30, 0.0, false);
    assert_eq!(r.render(&[fast]), image(&r, &[((0, 2), 1.0)]));
}

#[test]
fn people_outside_the_grid_are_not_drawn_even_if_their_line_would_enter() {
    let r = small(0.5);
    let ahead = person(3.0, 0.0, -2.5, 0.0, true);
    let behind = person(0.5, std::f32::consts::PI, 2.0, 0.0, false);
    let aside = person(1.5, 1.2, 0.0, -1.0, false);
    let broken = person(f32::NAN, 0.0, 0.0, 0.0, false);
    assert_eq!(r.render(&[ahead, behind, aside, broken]), image(&r, &[]));
}

#[test]
fn bodies_are_the_cells_whose_centres_are_within_the_radius() {
    // Person at (1.25, 0): row 1 centre x = 1.25; column centres y = ±0.25 (distance 0.25),
    // rows 0 and 2 centres at x = 1.75, 0.75 (distance √(0.25² + 0.5²) ≈ 0.559).
    let p = person(1.25, 0.0, 0.0, 0.0, false);
    assert_eq!(
        small(0.3).render(&[p]),
        image(&small(0.3), &[((1, 1), 1.0), ((1, 2), 1.0)])
    );
    let r = small(0.6);
    let want = image(
        &r,
        &[
            ((0, 1), 1.0),
            ((0, 2), 1.0),
            ((1, 1), 1.0),
            ((1, 2), 1.0),
            ((2, 1), 1.0),
            ((2, 2), 1.0),
        ],
    );
    assert_eq!(r.render(&[p]), want);
}

/// Closed segment (x0, y0)–(x1, y1) meets the closed box [xl, xh] × [yl, yh] (Liang–Barsky).
fn touches(x0: f64, y0: f64, x1: f64, y1: f64, b: [f64; 4]) -> bool {
    let (dx, dy) = (x1 - x0, y1 - y0);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [(-dx, x0 - b[0]), (dx, b[1] - x0), (-dy, y0 - b[2]), (dy, b[3] - y0)] {
        if p == 0.0 {
            if q < 0.0 {
                return false;
            }
        } else {
            let t = q / p;
            if p < 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
        }
    }
    t0 <= t1
}

#[test]
fn random_scenes_match_a_brute_force_painter() {
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    for scene in 0..300 {
        let spec = ImageSpec {
            x_min: -1.0,
            x_max: 3.0,
            y_max: 2.0,
            cell: [0.25, 0.5, 0.2][scene % 3],
            person_radius: (next() * 0.4) as f32,
            velocity_scale: (0.5 + next()) as f32,
        };
        let r = Renderer::new(spec).unwrap();
        let (rows, cols) = r.shape();
        let people: Vec<Person> = (0..(next() * 6.0) as usize)
            .map(|_| {
                person(
                    (next() * 4.0) as f32,
                    ((next() - 0.5) * 6.5) as f32,
                    ((next() - 0.5) * 3.0) as f32,
                    ((next() - 0.5) * 2.0) as f32,
                    next() < 0.3,
                )
            })
            .collect();
        let got = r.render(&people);
        // Brute force: every cell by its bounds, every person by its marks.
        let c = spec.cell as f64;
        let bounds = |row: usize, col: usize| {
            [
                spec.x_max as f64 - (row + 1) as f64 * c,
                spec.x_max as f64 - row as f64 * c,
                spec.y_max as f64 - (col + 1) as f64 * c,
                spec.y_max as f64 - col as f64 * c,
            ]
        };
        let inside = |b: [f64; 4], x: f64, y: f64| b[0] < x && x <= b[1] && b[2] < y && y <= b[3];
        let grid = [
            spec.x_min as f64,
            spec.x_max as f64,
            -spec.y_max as f64,
            spec.y_max as f64,
        ];
        let mut want = vec![0.0f32; rows * cols];
        for p in &people {
            let (rho, phi) = (p.rho as f64, p.phi as f64);
            let (x, y) = (rho * phi.cos(), rho * phi.sin());
            if !inside(grid, x, y) {
                continue;
            }
            let (vr, vt) = (p.rho_dot as f64, rho * p.phi_dot as f64);
            let s = spec.velocity_scale as f64;
            let (dx, dy) = (
                s * (vr * phi.cos() - vt * phi.sin()),
                s * (vr * phi.sin() + vt * phi.cos()),
            );
            let n = (4.0 * (dx * dx + dy * dy).sqrt() / c).ceil() as usize;
            let value = if p.primary { 2.0 } else { 1.0 };
            let mut line_cells = Vec::new();
            for row in 0..rows {
                for col in 0..cols {
                    let b = bounds(row, col);
                    let (cx, cy) = ((b[0] + b[1]) / 2.0, (b[2] + b[3]) / 2.0);
                    let r2 = (spec.person_radius as f64).powi(2);
                    let body = inside(b, x, y) || (cx - x).powi(2) + (cy - y).powi(2) <= r2;
                    let on_line = n > 0
                        && (0..=n).any(|k| {
                            let t = k as f64 / n as f64;
                            inside(b, x + t * dx, y + t * dy)
                        });
                    if on_line {
                        line_cells.push((row, col));
                        // Every cell of the line is one the segment really passes.
                        assert!(
                            touches(x, y, x + dx, y + dy, b),
                            "scene {scene}: ({row}, {col}) off the segment"
                        );
                    }
                    if body || on_line {
                        want[row * cols + col] = want[row * cols + col].max(value);
                    }
                }
            }
            // The line's cells are 8-connected: every cell has a neighbour in the set (when more than one).
            if line_cells.len() > 1 {
                for &(a, b) in &line_cells {
                    assert!(
                        line_cells
                            .iter()
                            .any(|&(e, f)| (e, f) != (a, b) && e.abs_diff(a) <= 1 && f.abs_diff(b) <= 1),
                        "scene {scene}: line cell ({a}, {b}) is isolated"
                    );
                }
            }
        }
        assert_eq!(got, want, "scene {scene}: {people:?}");
    }
}
