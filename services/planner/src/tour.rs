//! The order in which to visit the remaining targets: nearest-first from the team, then 2-opt
//! improvement of the open tour (the start fixed, the end free), on straight-line or on grid
//! path distances. Ties go to the lower target index, so the order is deterministic.
//!
//! Measured (`tests/astar.rs`, `tour_variants_compared`, run with `--ignored --nocapture`:
//! generated sites 0..20, 6..12 targets each, altitude 10 m, default grid; every tour scored
//! by its grid path length): straight nearest-first 23,267 m in all, straight + 2-opt
//! 21,879 m (-6.0 %), path nearest-first 23,412 m (+0.6 %), path + 2-opt 21,970 m (-5.6 %).
//! Straight + 2-opt takes 0.01 ms per tour, the path metric about 40 ms (one Dijkstra over
//! the 200 x 200 grid per target). On street grids the straight-line order is as good, so
//! it is the default; the path metric remains for sites where walls separate near targets.

use crate::astar::{distance_field, nearest_free};
use crate::occupancy::Occupancy;

/// Which distance the tour orders the targets by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TourMetric {
    /// Horizontal straight-line distance (no grid search; blind to walls).
    #[default]
    Straight,
    /// Grid path length at the flight altitude (one Dijkstra per target and one from the team).
    Path,
}

/// Stand-in for an unreachable leg, m (keeps 2-opt arithmetic finite; such legs go last).
pub const UNREACHABLE: f64 = 1e9;

/// Symmetric leg lengths between the team (node 0) and the targets (nodes 1..=n), m.
#[derive(Debug, Clone, PartialEq)]
pub struct Legs {
    n: usize,
    d: Vec<f64>,
}

impl Legs {
    /// Leg length between nodes `i` and `j` (0: the team, k: target k - 1), m
    /// ([`UNREACHABLE`] for a node that does not exist).
    pub fn get(&self, i: usize, j: usize) -> f64 {
        if i > self.n || j > self.n {
            return UNREACHABLE;
        }
        self.d[i * (self.n + 1) + j]
    }

    /// Straight-line legs.
    pub fn straight(from: [f64; 3], targets: &[[f64; 3]]) -> Self {
        let pts: Vec<[f64; 3]> = std::iter::once(from)
            .chain(targets.iter().copied())
            .collect();
        let n = targets.len();
        let mut d = vec![0.0; (n + 1) * (n + 1)];
        for i in 0..=n {
            for j in 0..=n {
                let l = (pts[i][0] - pts[j][0]).hypot(pts[i][1] - pts[j][1]);
                d[i * (n + 1) + j] = if l.is_finite() { l } else { UNREACHABLE };
            }
        }
        Self { n, d }
    }

    /// Grid path legs at `altitude`: from each point's nearest free cell (a blocked or
    /// unreachable target gets [`UNREACHABLE`] legs).
    pub fn path(g: &Occupancy, from: [f64; 3], targets: &[[f64; 3]], altitude: f64) -> Self {
        let pts: Vec<[f64; 3]> = std::iter::once(from)
            .chain(targets.iter().copied())
            .collect();
        let n = targets.len();
        let cells: Vec<_> = pts
            .iter()
            .map(|p| nearest_free(g, [p[0], p[1]], altitude))
            .collect();
        let mut d = vec![UNREACHABLE; (n + 1) * (n + 1)];
        for i in 0..=n {
            d[i * (n + 1) + i] = 0.0;
        }
        // Field from every node but the last: legs are symmetric.
        for i in 0..n {
            let Some(ci) = cells[i] else { continue };
            let field = distance_field(g, ci, altitude);
            for j in i + 1..=n {
                if let Some(cj) = cells[j] {
                    let l = field[g.index(cj)];
                    if l.is_finite() {
                        d[i * (n + 1) + j] = l;
                        d[j * (n + 1) + i] = l;
                    }
                }
            }
        }
        Self { n, d }
    }

    /// Length of the open tour from the team through `order` (target indices), m.
    pub fn tour_length(&self, order: &[usize]) -> f64 {
        let mut at = 0;
        let mut sum = 0.0;
        for &t in order {
            sum += self.get(at, t + 1);
            at = t + 1;
        }
        sum
    }
}

/// Nearest-first order over `legs` (ties: the lower index).
pub fn nearest_first(legs: &Legs) -> Vec<usize> {
    let mut left: Vec<usize> = (0..legs.n).collect();
    let mut order = Vec::with_capacity(legs.n);
    let mut at = 0;
    while !left.is_empty() {
        let (k, _) = left
            .iter()
            .enumerate()
            .fold((0, f64::INFINITY), |best, (k, &t)| {
                let l = legs.get(at, t + 1);
                if l < best.1 {
                    (k, l)
                } else {
                    best
                }
            });
        let t = left.remove(k);
        order.push(t);
        at = t + 1;
    }
    order
}

/// Improves an open tour by 2-opt moves (reversing a stretch) until none shortens it by more
/// than a micrometre; scans in index order, so the result is deterministic.
pub fn two_opt(legs: &Legs, order: &mut [usize]) {
    let n = order.len();
    let node = |order: &[usize], k: usize| if k == 0 { 0 } else { order[k - 1] + 1 };
    // Positions 1..=n in the node sequence [team, order...].
    for _round in 0..100 {
        let mut improved = false;
        for i in 1..n {
            for j in i + 1..=n {
                let (a, b, c) = (node(order, i - 1), node(order, i), node(order, j));
                let mut delta = legs.get(a, c) - legs.get(a, b);
                if j < n {
                    let e = node(order, j + 1);
                    delta += legs.get(b, e) - legs.get(c, e);
                }
                if delta < -1e-6 {
                    order[i - 1..j].reverse();
                    improved = true;
                }
            }
        }
        if !improved {
            break;
        }
    }
}

/// The visit order of `targets` from `from` at `altitude`: nearest-first then 2-opt, on the
/// [`TourMetric::default`] metric. Indices into `targets`, each exactly once.
pub fn tour(g: &Occupancy, from: [f64; 3], targets: &[[f64; 3]], altitude: f64) -> Vec<usize> {
    tour_with(g, from, targets, altitude, TourMetric::default(), true)
}

/// The visit order on `metric`, improved by 2-opt when `improve`.
pub fn tour_with(
    g: &Occupancy,
    from: [f64; 3],
    targets: &[[f64; 3]],
    altitude: f64,
    metric: TourMetric,
    improve: bool,
) -> Vec<usize> {
    let legs = match metric {
        TourMetric::Straight => Legs::straight(from, targets),
        TourMetric::Path => Legs::path(g, from, targets, altitude),
    };
    let mut order = nearest_first(&legs);
    if improve {
        two_opt(&legs, &mut order);
    }
    order
}
