//! A* waypoints on the grid: the grid blocks exactly what a box plus margin covers, A* is
//! optimal against a brute-force Dijkstra, no path or shortcut crosses a blocked cell, and the
//! errors say why.

mod common;

use common::{block, cfg, walled_in};
use mpl_physics::site::footprint::Rect;
use mpl_physics::site::Site;
use mpl_planner::astar::{find_path, PathError};
use mpl_planner::occupancy::{Cell, Occupancy, OccupancyConfig};
use mpl_planner::passage::segment_rect_distance;
use mpl_planner::route::plan_route;
use mpl_planner::shortcut::shortcut;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A `size` x `size` site of unit cells, each blocked with probability `density` by a 0.8 m
/// box at its centre (margin 0: exactly that cell is blocked).
fn random_grid(rng: &mut ChaCha8Rng, size: usize, density: f64) -> Occupancy {
    let mut site = Site::open(size as f64, [0.5, 0.5, 5.0]);
    for row in 0..size {
        for col in 0..size {
            if rng.random_bool(density) {
                let c = [col as f64 + 0.5, row as f64 + 0.5];
                site.boxes.push(block(c, [0.4, 0.4], 10.0, 0.0));
            }
        }
    }
    Occupancy::from_site(&site, cfg(1.0, 0.0))
}

/// Brute-force Dijkstra (O(V^2), no heap) over the 8-connected graph in which a diagonal step
/// needs both orthogonal cells free; lengths in cells.
fn brute_force(g: &Occupancy, start: Cell, goal: Cell, z: f64) -> Option<f64> {
    let (cols, rows) = g.dims();
    let n = cols * rows;
    let free = |c: i64, r: i64| {
        c >= 0
            && r >= 0
            && (c as usize) < cols
            && (r as usize) < rows
            && g.is_free(
                Cell {
                    col: c as usize,
                    row: r as usize,
                },
                z,
            )
    };
    let mut dist = vec![f64::INFINITY; n];
    let mut done = vec![false; n];
    dist[start.row * cols + start.col] = 0.0;
    while let Some(i) = (0..n)
        .filter(|&i| !done[i] && dist[i].is_finite())
        .min_by(|&a, &b| dist[a].total_cmp(&dist[b]))
    {
        done[i] = true;
        let (c, r) = ((i % cols) as i64, (i / cols) as i64);
        for dc in -1i64..=1 {
            for dr in -1i64..=1 {
                if (dc, dr) == (0, 0) || !free(c + dc, r + dr) {
                    continue;
                }
                let step = if dc != 0 && dr != 0 {
                    if !(free(c + dc, r) && free(c, r + dr)) {
                        continue;
                    }
                    2f64.sqrt()
                } else {
                    1.0
                };
                let j = ((r + dr) as usize) * cols + (c + dc) as usize;
                dist[j] = dist[j].min(dist[i] + step);
            }
        }
    }
    let d = dist[goal.row * cols + goal.col];
    d.is_finite().then_some(d)
}

/// Independent check: every cell whose open square the segment enters is free at `z`.
fn crosses_only_free_cells(g: &Occupancy, a: [f64; 3], b: [f64; 3], z: f64) -> bool {
    let (cols, rows) = g.dims();
    let s = g.cell_size();
    let eps = 1e-9 * s;
    (0..rows).all(|row| {
        (0..cols).all(|col| {
            let c = Cell { col, row };
            let [x0, y0, x1, y1] = g.square(c);
            let inner = Rect {
                center: [(x0 + x1) / 2.0, (y0 + y1) / 2.0],
                half: [s / 2.0 - eps; 2],
                yaw: 0.0,
            };
            segment_rect_distance(&inner, [a[0], a[1]], [b[0], b[1]]) > 0.0 || g.is_free(c, z)
        })
    })
}

#[test]
fn a_star_is_optimal_against_brute_force_dijkstra_on_random_grids() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let (mut found, mut none) = (0, 0);
    for _ in 0..300 {
        let size = rng.random_range(4..16);
        let density = rng.random_range(0.0..0.45);
        let g = random_grid(&mut rng, size, density);
        let pick = |rng: &mut ChaCha8Rng| Cell {
            col: rng.random_range(0..size),
            row: rng.random_range(0..size),
        };
        let (s, t) = (pick(&mut rng), pick(&mut rng));
        if !g.is_free(s, 5.0) || !g.is_free(t, 5.0) {
            continue;
        }
        let (a, b) = (g.center_of(s), g.center_of(t));
        let expected = brute_force(&g, s, t, 5.0);
        match (find_path(&g, a, b, 5.0), expected) {
            (Ok(p), Some(d)) => {
                found += 1;
                assert!((p.length - d).abs() < 1e-9, "A* {} vs {}", p.length, d);
                assert_eq!((p.cells[0], *p.cells.last().unwrap()), (s, t));
                let mut sum = 0.0;
                for w in p.cells.windows(2) {
                    let (dc, dr) = (w[0].col.abs_diff(w[1].col), w[0].row.abs_diff(w[1].row));
                    assert!(dc <= 1 && dr <= 1 && dc + dr > 0);
                    assert!(g.is_free(w[1], 5.0));
                    sum += if dc + dr == 2 { 2f64.sqrt() } else { 1.0 };
                }
                assert!((sum - p.length).abs() < 1e-9);
            }
            (Err(PathError::Unreachable { .. }), None) => none += 1,
            (got, want) => panic!("A* {got:?}, brute force {want:?}"),
        }
    }
    assert!(found > 100 && none > 5, "found {found}, unreachable {none}");
}

#[test]
fn a_star_is_deterministic() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let g = random_grid(&mut rng, 30, 0.2);
    let (a, b) = ([0.5, 0.5], [29.5, 29.5]);
    let (mut free_a, mut free_b) = (a, b);
    for k in 0..30 {
        let p = [0.5 + k as f64, 0.5];
        if g.is_free_at(p, 5.0) {
            free_a = p;
            break;
        }
    }
    for k in 0..30 {
        let p = [29.5 - k as f64, 29.5];
        if g.is_free_at(p, 5.0) {
            free_b = p;
            break;
        }
    }
    let first = find_path(&g, free_a, free_b, 5.0);
    for _ in 0..3 {
        assert_eq!(find_path(&g, free_a, free_b, 5.0), first);
    }
}

#[test]
fn no_path_or_shortcut_passes_through_a_blocked_cell() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut checked = 0;
    for _ in 0..40 {
        let mut site = Site::open(60.0, [5.0, 5.0, 5.0]);
        for _ in 0..rng.random_range(3..15) {
            let c = [rng.random_range(5.0..55.0), rng.random_range(5.0..55.0)];
            let h = [rng.random_range(0.5..6.0), rng.random_range(0.5..6.0)];
            let yaw = rng.random_range(-1.5..1.5);
            site.boxes
                .push(block(c, h, rng.random_range(2.0..20.0), yaw));
        }
        let margin = rng.random_range(0.5..3.5);
        let g = Occupancy::from_site(&site, cfg(rng.random_range(0.7..2.5), margin));
        let z = rng.random_range(1.0..15.0);
        let a = [rng.random_range(1.0..59.0), rng.random_range(1.0..59.0)];
        let b = [rng.random_range(1.0..59.0), rng.random_range(1.0..59.0)];
        let Ok(path) = find_path(&g, a, b, z) else {
            continue;
        };
        checked += 1;
        for w in path.cells.windows(2) {
            let (p, q) = (g.center_of(w[0]), g.center_of(w[1]));
            let (p, q) = ([p[0], p[1], z], [q[0], q[1], z]);
            assert!(crosses_only_free_cells(&g, p, q, z), "path step {w:?}");
        }
        let wps = shortcut(&g, &path);
        assert!(wps.len() <= path.cells.len() + 2);
        for w in wps.windows(2) {
            assert!(g.segment_free([w[0][0], w[0][1]], [w[1][0], w[1][1]], z));
            assert!(crosses_only_free_cells(&g, w[0], w[1], z), "shortcut {w:?}");
            // Exactly: every point keeps the margin from every piece tall enough to count.
            for b in site.boxes.iter().filter(|b| b.top() + margin > z) {
                let d =
                    segment_rect_distance(&b.footprint(), [w[0][0], w[0][1]], [w[1][0], w[1][1]]);
                assert!(d >= margin - 1e-9, "{d} < {margin}");
            }
        }
    }
    assert!(checked > 20, "{checked}");
}

/// Exact distance between an axis-aligned square and an axis-aligned rectangle.
fn aabb_distance(a: [f64; 4], b: [f64; 4]) -> f64 {
    let gx = (b[0] - a[2]).max(a[0] - b[2]).max(0.0);
    let gy = (b[1] - a[3]).max(a[1] - b[3]).max(0.0);
    gx.hypot(gy)
}

#[test]
fn the_grid_blocks_exactly_what_an_axis_aligned_box_plus_margin_covers() {
    let mut site = Site::open(60.0, [5.0, 5.0, 5.0]);
    site.boxes.push(block([25.0, 33.0], [5.0, 3.0], 12.0, 0.0));
    let margin = 1.5;
    let g = Occupancy::from_site(&site, cfg(2.0, margin));
    let (cols, rows) = g.dims();
    assert_eq!((cols, rows), (30, 30));
    let mut blocked = 0;
    for row in 0..rows {
        for col in 0..cols {
            let c = Cell { col, row };
            let sq = g.square(c);
            let edge =
                sq[0] < margin || sq[1] < margin || sq[2] > 60.0 - margin || sq[3] > 60.0 - margin;
            let near = aabb_distance(sq, [20.0, 30.0, 30.0, 36.0]) < margin;
            assert_eq!(!g.is_free(c, 12.0), edge || near, "cell {c:?} at 12 m");
            // Above top + margin only the edge is blocked.
            assert_eq!(!g.is_free(c, 13.5), edge, "cell {c:?} at 13.5 m");
            blocked += usize::from(near && !edge);
        }
    }
    // x: [18.5, 31.5] -> cells 9..=15 (7), y: [28.5, 37.5] -> cells 14..=18 (5), corners rounded
    // off: the four corner cells are sqrt(0.5^2+0.5^2) > 1.5? no: (0.5, 0.5) -> 0.71 < 1.5.
    assert_eq!(blocked, 7 * 5);
}

#[test]
fn the_grid_blocks_what_a_yawed_box_plus_margin_covers() {
    let mut site = Site::open(60.0, [5.0, 5.0, 5.0]);
    let b = block([30.0, 30.0], [8.0, 2.0], 10.0, 0.6);
    site.boxes.push(b);
    let margin = 1.2;
    let g = Occupancy::from_site(&site, cfg(1.5, margin));
    let f = b.footprint();
    let (cols, rows) = g.dims();
    let (mut ambiguous, mut blocked) = (0, 0);
    let n = 30;
    for row in 0..rows {
        for col in 0..cols {
            let c = Cell { col, row };
            let [x0, y0, x1, y1] = g.square(c);
            if x0 < margin || y0 < margin || x1 > 60.0 - margin || y1 > 60.0 - margin {
                continue;
            }
            // Dense samples of the square: true <= sampled <= true + spacing / sqrt 2.
            let step = (x1 - x0) / n as f64;
            let mut d = f64::INFINITY;
            for i in 0..=n {
                for j in 0..=n {
                    d = d.min(f.distance([x0 + i as f64 * step, y0 + j as f64 * step]));
                }
            }
            let slack = step / 2f64.sqrt();
            if d < margin {
                assert!(!g.is_free(c, 5.0), "cell {c:?} is within {d} of the box");
                blocked += 1;
            } else if d - slack >= margin {
                assert!(g.is_free(c, 5.0), "cell {c:?} keeps {d} from the box");
            } else {
                ambiguous += 1;
            }
        }
    }
    assert!(
        blocked > 50 && ambiguous < 10,
        "{blocked} blocked, {ambiguous} ambiguous"
    );
}

#[test]
fn a_box_lower_than_the_altitude_minus_margin_is_free() {
    let mut site = Site::open(40.0, [5.0, 5.0, 5.0]);
    site.boxes.push(block([20.0, 20.0], [4.0, 4.0], 5.0, 0.3));
    let g = Occupancy::from_site(&site, cfg(2.0, 1.5));
    let c = g.cell_of([20.0, 20.0]).unwrap();
    assert_eq!(g.floor(c), 6.5);
    assert!(!g.is_free(c, 6.0) && g.is_free(c, 6.5) && g.is_free(c, 7.0));
    let over = find_path(&g, [5.0, 20.0], [35.0, 20.0], 7.0).unwrap();
    assert!((over.length - 30.0).abs() < 1e-9);
    let around = find_path(&g, [5.0, 20.0], [35.0, 20.0], 6.0).unwrap();
    assert!(around.length > 31.0);
    // The domain edge stays blocked at every altitude.
    assert!(!g.is_free(Cell { col: 0, row: 10 }, 1e6));
}

#[test]
fn a_walled_in_goal_is_unreachable_with_a_clear_message() {
    let g = Occupancy::from_site(&walled_in(), cfg(2.0, 1.0));
    let e = find_path(&g, [5.0, 5.0], [45.0, 45.0], 10.0).unwrap_err();
    assert!(matches!(e, PathError::Unreachable { .. }), "{e:?}");
    let msg = e.to_string();
    assert!(
        msg.contains("(45.0, 45.0) cannot be reached from (5.0, 5.0) at altitude 10.0 m"),
        "{msg}"
    );
    // Above the walls (20 m + 1 m margin) it is open.
    assert!(find_path(&g, [5.0, 5.0], [45.0, 45.0], 21.0).is_ok());
}

#[test]
fn a_blocked_goal_names_the_nearest_free_cell() {
    let g = Occupancy::from_site(&walled_in(), cfg(2.0, 1.0));
    let e = find_path(&g, [5.0, 5.0], [45.0, 39.5], 10.0).unwrap_err();
    let PathError::GoalBlocked { nearest, .. } = &e else {
        panic!("{e:?}");
    };
    let p = nearest.unwrap();
    assert!(g.is_free_at(p, 10.0));
    let msg = e.to_string();
    assert!(
        msg.contains("goal (45.0, 39.5) lies in a blocked cell at altitude 10.0 m"),
        "{msg}"
    );
    assert!(msg.contains("nearest free cell is centred at"), "{msg}");
    // Outside the grid, and not finite: errors, not panics.
    let out = find_path(&g, [5.0, 5.0], [75.0, 5.0], 10.0).unwrap_err();
    assert!(matches!(out, PathError::GoalOutside { .. }), "{out:?}");
    let nan = find_path(&g, [f64::NAN, 5.0], [20.0, 5.0], 10.0).unwrap_err();
    assert!(
        matches!(nan, PathError::NotFinite { what: "start", .. }),
        "{nan:?}"
    );
    let alt = find_path(&g, [5.0, 5.0], [20.0, 5.0], f64::INFINITY).unwrap_err();
    assert!(matches!(alt, PathError::NotFinite { .. }), "{alt:?}");
}

#[test]
fn a_start_inside_the_margin_leaves_from_the_nearest_free_cell() {
    let mut site = Site::open(60.0, [5.0, 5.0, 5.0]);
    site.boxes.push(block([30.0, 30.0], [5.0, 5.0], 20.0, 0.0));
    let g = Occupancy::from_site(&site, cfg(2.0, 2.0));
    // 1 m from the box's west face, inside the 2 m margin.
    let from = [24.0, 30.5];
    assert!(!g.is_free_at(from, 10.0));
    let p = find_path(&g, from, [10.0, 30.0], 10.0).unwrap();
    let m = p.moved_start.expect("the start moved");
    assert_eq!(m.requested, from);
    assert!(g.is_free(m.cell, 10.0) && m.distance < 3.5, "{m:?}");
    assert_eq!(p.cells[0], m.cell);
    let wps = shortcut(&g, &p);
    assert_eq!([wps[0][0], wps[0][1]], g.center_of(m.cell));
    let route = plan_route(&g, [from[0], from[1], 3.0], &[[10.0, 30.0, 0.0]], 10.0).unwrap();
    assert_eq!(route.moved_start, Some(m));
    assert_eq!(route.waypoints[0], [wps[0][0], wps[0][1], 10.0]);
}

#[test]
fn an_open_site_is_crossed_in_one_straight_segment() {
    let g = Occupancy::from_site(
        &Site::open(100.0, [5.0, 5.0, 5.0]),
        OccupancyConfig::default(),
    );
    let p = find_path(&g, [10.0, 13.0], [87.0, 61.0], 10.0).unwrap();
    let wps = shortcut(&g, &p);
    assert_eq!(wps, vec![[10.0, 13.0, 10.0], [87.0, 61.0, 10.0]]);
}

/// A search keeps its arrays between calls on a thread: the paths found after other searches
/// (on grids of the same size, whose arrays are reused, and of other sizes; found or not)
/// equal those found on a fresh thread.
#[test]
fn a_search_does_not_depend_on_the_searches_before_it() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let cases: Vec<(Occupancy, [f64; 2], [f64; 2])> = (0..60)
        .map(|k| {
            let size = if k % 10 == 9 { 7 } else { 14 };
            let g = random_grid(&mut rng, size, 0.3);
            let pick = |rng: &mut ChaCha8Rng| {
                g.center_of(Cell {
                    col: rng.random_range(0..size),
                    row: rng.random_range(0..size),
                })
            };
            let (a, b) = (pick(&mut rng), pick(&mut rng));
            (g, a, b)
        })
        .collect();
    let here: Vec<_> = cases
        .iter()
        .map(|(g, a, b)| find_path(g, *a, *b, 5.0))
        .collect();
    for (case, want) in cases.iter().zip(&here) {
        let (g, a, b) = case.clone();
        let fresh = std::thread::spawn(move || find_path(&g, a, b, 5.0))
            .join()
            .unwrap();
        assert_eq!(&fresh, want);
    }
    assert!(here.iter().filter(|p| p.is_ok()).count() > 10);
}
