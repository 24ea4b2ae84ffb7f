//! Routes: passage widths, the tour as a deterministic permutation, plan_route on hand-made and
//! generated sites, and its cost (printed, not asserted).

mod common;

use std::time::Instant;

use common::{block, cfg, walled_in};
use mpl_physics::site::{generate, Site};
use mpl_planner::astar::{find_path, PathError};
use mpl_planner::occupancy::{Occupancy, OccupancyConfig};
use mpl_planner::passage::passage;
use mpl_planner::route::plan_route;
use mpl_planner::shortcut::shortcut;
use mpl_planner::tour::{nearest_first, tour, tour_with, two_opt, Legs, TourMetric};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[test]
fn passage_width_and_clearance_of_a_street() {
    // Two 80 m buildings with a 10 m street between them along x.
    let mut site = Site::open(100.0, [5.0, 5.0, 5.0]);
    site.boxes.push(block([50.0, 40.0], [40.0, 5.0], 20.0, 0.0));
    site.boxes.push(block([50.0, 60.0], [40.0, 5.0], 20.0, 0.0));
    let g = Occupancy::from_site(&site, cfg(1.0, 2.0));
    let along = passage(&g, [20.0, 50.0], [80.0, 50.0], 10.0);
    assert!((along.width - 10.0).abs() < 1e-9, "{along:?}");
    assert!((along.clearance - 5.0).abs() < 1e-9, "{along:?}");
    let off = passage(&g, [20.0, 47.0], [80.0, 47.0], 10.0);
    assert!(
        (off.width - 10.0).abs() < 1e-9 && (off.clearance - 2.0).abs() < 1e-9,
        "{off:?}"
    );
    // Above the buildings the street is as wide as the site.
    let high = passage(&g, [20.0, 50.0], [80.0, 50.0], 30.0);
    assert!(
        high.width > 90.0 && (high.clearance - 20.0).abs() < 1e-9,
        "{high:?}"
    );
    // The route through the street reports its width.
    let route = plan_route(&g, [5.0, 50.0, 10.0], &[[95.0, 50.0, 0.0]], 10.0).unwrap();
    let narrowest = route
        .segments
        .iter()
        .map(|s| s.passage.width)
        .fold(f64::INFINITY, f64::min);
    assert!((narrowest - 10.0).abs() < 1e-9, "{route:?}");
}

fn random_targets(rng: &mut ChaCha8Rng, n: usize) -> Vec<[f64; 3]> {
    (0..n)
        .map(|_| {
            [
                rng.random_range(5.0..395.0),
                rng.random_range(5.0..395.0),
                0.0,
            ]
        })
        .collect()
}

#[test]
fn the_tour_visits_every_target_once_and_is_deterministic() {
    let site = generate(1);
    let g = Occupancy::from_site(&site, OccupancyConfig::default());
    let targets: Vec<[f64; 3]> = site.targets.iter().map(|t| t.pos).collect();
    let from = site.start.center;
    let order = tour(&g, from, &targets, 10.0);
    let mut sorted = order.clone();
    sorted.sort();
    assert_eq!(sorted, (0..targets.len()).collect::<Vec<_>>());
    assert_eq!(tour(&g, from, &targets, 10.0), order);
    let path = tour_with(&g, from, &targets, 10.0, TourMetric::Path, true);
    let mut sorted = path.clone();
    sorted.sort();
    assert_eq!(sorted, (0..targets.len()).collect::<Vec<_>>());
    assert_eq!(
        tour_with(&g, from, &targets, 10.0, TourMetric::Path, true),
        path
    );
    // 2-opt never lengthens the nearest-first tour.
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for _ in 0..50 {
        let n = rng.random_range(0..15);
        let t = random_targets(&mut rng, n);
        let legs = Legs::straight(from, &t);
        let nn = nearest_first(&legs);
        let mut better = nn.clone();
        two_opt(&legs, &mut better);
        assert!(legs.tour_length(&better) <= legs.tour_length(&nn) + 1e-9);
        let mut s = better.clone();
        s.sort();
        assert_eq!(s, (0..t.len()).collect::<Vec<_>>());
        assert_eq!(tour(&g, from, &t, 10.0), better);
    }
    assert!(tour(&g, from, &[], 10.0).is_empty());
}

#[test]
fn every_target_of_generated_sites_is_reached_or_the_error_says_why() {
    let (mut ok, mut failed, mut routed) = (0, 0, 0);
    for seed in 0..3 {
        let site = generate(seed);
        let g = Occupancy::from_site(&site, OccupancyConfig::default());
        let s = site.start.center;
        for t in &site.targets {
            match find_path(&g, [s[0], s[1]], [t.pos[0], t.pos[1]], 10.0) {
                Ok(p) => {
                    ok += 1;
                    let wps = shortcut(&g, &p);
                    for w in wps.windows(2) {
                        assert!(g.segment_free([w[0][0], w[0][1]], [w[1][0], w[1][1]], 10.0));
                    }
                }
                Err(e) => {
                    failed += 1;
                    let msg = e.to_string();
                    let at = format!("({:.1}, {:.1})", t.pos[0], t.pos[1]);
                    assert!(msg.contains(&at), "{msg} does not name {at}");
                    eprintln!("seed {seed}: {msg}");
                    // plan_route aims at a free cell within the visit radius instead.
                    if let Ok(r) = plan_route(&g, s, &[t.pos], 10.0) {
                        let aim = r.aim.unwrap();
                        let d = (aim[0] - t.pos[0]).hypot(aim[1] - t.pos[1]);
                        assert!(d < mpl_physics::mission::VISIT_RADIUS);
                        routed += 1;
                    }
                }
            }
        }
        // plan_route reaches some target and every segment is free.
        let targets: Vec<[f64; 3]> = site.targets.iter().map(|t| t.pos).collect();
        let r = plan_route(&g, s, &targets, 10.0).unwrap();
        assert!(r.target.is_some() && r.segments.len() == r.waypoints.len());
        for seg in &r.segments {
            assert!(g.segment_free([seg.from[0], seg.from[1]], [seg.to[0], seg.to[1]], 10.0));
            assert!(seg.passage.clearance >= g.margin() - 1e-9, "{seg:?}");
        }
    }
    eprintln!(
        "generated sites: {ok} targets reached, {failed} with an error, {routed} of those \
         routed to a free cell within the visit radius"
    );
    assert!(ok > failed);
}

#[test]
fn plan_route_handles_no_targets_and_bad_input() {
    let g = Occupancy::from_site(&walled_in(), cfg(2.0, 1.0));
    let r = plan_route(&g, [5.0, 5.0, 5.0], &[], 10.0).unwrap();
    assert_eq!((r.target, r.waypoints.len()), (None, 0));
    assert!(plan_route(&g, [f64::NAN, 5.0, 5.0], &[[20.0, 20.0, 0.0]], 10.0).is_err());
    // The walled-in target is farther in a straight line: second in the tour.
    let targets = [[45.0, 45.0, 0.0], [20.0, 50.0, 0.0]];
    let r = plan_route(&g, [30.0, 42.0, 5.0], &targets, 10.0).unwrap();
    assert_eq!((r.target, &r.tour[..]), (Some(1), &[1, 0][..]), "{r:?}");
    assert!(r.skipped.is_empty());
    // A target off the site comes first in the tour, is skipped and the reason kept.
    let off = [[-10.0, 6.0, 0.0], [40.0, 30.0, 0.0]];
    let r = plan_route(&g, [5.0, 5.0, 5.0], &off, 10.0).unwrap();
    assert_eq!((r.target, &r.tour[..]), (Some(1), &[0, 1][..]), "{r:?}");
    assert!(
        matches!(r.skipped[..], [(0, PathError::GoalOutside { .. })]),
        "{r:?}"
    );
    // Only unreachable targets: the error of the first.
    let e = plan_route(&g, [5.0, 5.0, 5.0], &targets[..1], 10.0).unwrap_err();
    assert!(matches!(e, PathError::Unreachable { .. }));
    // A target whose own cell is blocked but lies within the visit radius of a free cell.
    let near_wall = [45.0, 36.5, 0.0];
    let r = plan_route(&g, [5.0, 5.0, 5.0], &[near_wall], 10.0).unwrap();
    let aim = r.aim.unwrap();
    assert!(aim != [45.0, 36.5] && g.is_free_at(aim, 10.0));
}

/// Timing only (printed with --nocapture, not asserted): plan_route on generated sites, with
/// every target (the usual call) and with the farthest target alone (the longest leg).
#[test]
fn plan_route_cost_on_generated_sites() {
    let ms = |t: Instant| t.elapsed().as_secs_f64() * 1e3;
    for seed in 0..3 {
        let site = generate(seed);
        let t = Instant::now();
        let g = Occupancy::from_site(&site, OccupancyConfig::default());
        let build = ms(t);
        let targets: Vec<[f64; 3]> = site.targets.iter().map(|t| t.pos).collect();
        let from = site.start.center;
        let far = *targets
            .iter()
            .max_by(|a, b| {
                let d = |p: &[f64; 3]| (p[0] - from[0]).hypot(p[1] - from[1]);
                d(a).total_cmp(&d(b))
            })
            .unwrap();
        let mut line = format!(
            "site {seed} ({} boxes, {} targets, {:?} cells): grid {build:.1} ms",
            site.boxes.len(),
            targets.len(),
            g.dims()
        );
        for (name, set) in [("all targets", &targets[..]), ("farthest", &[far][..])] {
            let mut times = Vec::new();
            let mut route = None;
            for _ in 0..5 {
                let t = Instant::now();
                route = Some(plan_route(&g, from, set, 10.0));
                times.push(ms(t));
            }
            times.sort_by(f64::total_cmp);
            let desc = match route.unwrap() {
                Ok(r) => format!("{} waypoints, {:.0} m", r.waypoints.len(), r.length),
                Err(e) => format!("error: {e}"),
            };
            line += &format!(
                "; plan_route {name}: min {:.2} / median {:.2} ms ({desc})",
                times[0], times[2]
            );
        }
        let t = Instant::now();
        tour_with(&g, from, &targets, 10.0, TourMetric::Path, true);
        line += &format!("; path-metric tour {:.1} ms", ms(t));
        println!("{line}");
    }
}

/// Measurement behind the tour's default (run with `--ignored --nocapture`): tours on each
/// metric, with and without 2-opt, all scored by grid path length.
#[test]
#[ignore]
fn tour_variants_compared() {
    let mut sums = [0.0; 4];
    let mut times = [0.0; 4];
    for seed in 0..20 {
        let site = generate(seed);
        let g = Occupancy::from_site(&site, OccupancyConfig::default());
        let targets: Vec<[f64; 3]> = site.targets.iter().map(|t| t.pos).collect();
        let from = site.start.center;
        let score = Legs::path(&g, from, &targets, 10.0);
        for (k, (metric, improve)) in [
            (TourMetric::Straight, false),
            (TourMetric::Straight, true),
            (TourMetric::Path, false),
            (TourMetric::Path, true),
        ]
        .into_iter()
        .enumerate()
        {
            let t = Instant::now();
            let order = tour_with(&g, from, &targets, 10.0, metric, improve);
            times[k] += t.elapsed().as_secs_f64() * 1e3 / 20.0;
            sums[k] += score.tour_length(&order);
        }
    }
    let names = ["straight NN", "straight NN+2opt", "path NN", "path NN+2opt"];
    for k in 0..4 {
        println!(
            "{:>18}: total path length {:.0} m ({:+.1} % vs straight NN), {:.2} ms per tour",
            names[k],
            sums[k],
            100.0 * (sums[k] / sums[0] - 1.0),
            times[k]
        );
    }
}
