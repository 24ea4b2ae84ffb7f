//! The neighbour set N_i: the k nearest agents within r_c, found with a uniform cell grid so
//! that one control update is near linear in N; the brute-force search is kept as the oracle.

use nalgebra::Vector3;

/// Below this many agents the grid is not built: brute force is as fast and gives the same set.
const BRUTE_FORCE_BELOW: usize = 32;

/// How neighbours are searched (both give the same set in the same order).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Search {
    /// Uniform cell grid (default).
    Grid,
    /// Every pair (test oracle).
    BruteForce,
}

/// One neighbour of agent i: its index and horizontal distance r_ij.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Near {
    /// Index j.
    pub index: usize,
    /// r_ij, m.
    pub distance: f64,
}

fn by_distance(a: &Near, b: &Near) -> std::cmp::Ordering {
    a.distance
        .total_cmp(&b.distance)
        .then(a.index.cmp(&b.index))
}

/// Keeps the k nearest of `out` (any order); `by_distance` is a total order, so the set is
/// unique.
fn keep_nearest(out: &mut Vec<Near>, k: usize) {
    if k == 0 {
        out.clear();
    } else if out.len() > k {
        out.select_nth_unstable_by(k - 1, by_distance);
        out.truncate(k);
    }
}

/// The k nearest neighbours of `own` (agent `i`) among `points` within `r_c`, nearest first
/// (ties by index), by checking every point.
pub fn brute_force(
    i: usize,
    own: &Vector3<f64>,
    points: &[Vector3<f64>],
    k: usize,
    r_c: f64,
    out: &mut Vec<Near>,
) {
    out.clear();
    for (j, q) in points.iter().enumerate() {
        if j == i {
            continue;
        }
        let distance = (own.xy() - q.xy()).norm();
        if distance <= r_c {
            out.push(Near { index: j, distance });
        }
    }
    keep_nearest(out, k);
    out.sort_unstable_by(by_distance);
}

/// Agents bucketed by horizontal cell: a dense array of cells over the agents' bounding box
/// (compressed rows: `start[c]..start[c + 1]` indexes `members`).
#[derive(Debug, Clone)]
pub struct NeighbourGrid {
    cell: f64,
    origin: (i64, i64),
    dims: (i64, i64),
    start: Vec<usize>,
    members: Vec<usize>,
    n: usize,
}

impl NeighbourGrid {
    /// Buckets `points` into square cells of side `cell` metres.
    pub fn new(points: &[Vector3<f64>], cell: f64) -> Self {
        let mut g = Self {
            cell,
            origin: (0, 0),
            dims: (0, 0),
            start: vec![0],
            members: Vec::new(),
            n: points.len(),
        };
        if points.len() < BRUTE_FORCE_BELOW {
            return g;
        }
        let keys: Vec<(i64, i64)> = points.iter().map(|p| key(p, cell)).collect();
        let (mut lo, mut hi) = (keys[0], keys[0]);
        for k in &keys {
            lo = (lo.0.min(k.0), lo.1.min(k.1));
            hi = (hi.0.max(k.0), hi.1.max(k.1));
        }
        g.origin = lo;
        g.dims = (hi.0 - lo.0 + 1, hi.1 - lo.1 + 1);
        let cells = (g.dims.0 * g.dims.1) as usize;
        let mut count = vec![0usize; cells + 1];
        let slot: Vec<usize> = keys.iter().map(|k| g.slot(*k).unwrap_or(0)).collect();
        for s in &slot {
            count[s + 1] += 1;
        }
        for c in 0..cells {
            count[c + 1] += count[c];
        }
        let mut fill = count.clone();
        g.members = vec![0; points.len()];
        for (j, s) in slot.iter().enumerate() {
            g.members[fill[*s]] = j;
            fill[*s] += 1;
        }
        g.start = count;
        g
    }

    fn slot(&self, k: (i64, i64)) -> Option<usize> {
        let (x, y) = (k.0 - self.origin.0, k.1 - self.origin.1);
        (x >= 0 && y >= 0 && x < self.dims.0 && y < self.dims.1)
            .then(|| (y * self.dims.0 + x) as usize)
    }

    /// As [`brute_force`], visiting rings of cells outward until no unvisited cell can hold a
    /// nearer neighbour.
    pub fn nearest(
        &self,
        i: usize,
        own: &Vector3<f64>,
        points: &[Vector3<f64>],
        k: usize,
        r_c: f64,
        out: &mut Vec<Near>,
    ) {
        if self.n < BRUTE_FORCE_BELOW {
            return brute_force(i, own, points, k, r_c, out);
        }
        out.clear();
        if k == 0 {
            return;
        }
        let (cx, cy) = key(own, self.cell);
        let max_ring = (r_c / self.cell).ceil() as i64 + 1;
        for ring in 0..=max_ring {
            for dy in -ring..=ring {
                let step = if dy.abs() == ring { 1 } else { 2 * ring.max(1) };
                let mut dx = -ring;
                while dx <= ring {
                    if let Some(s) = self.slot((cx + dx, cy + dy)) {
                        for &j in &self.members[self.start[s]..self.start[s + 1]] {
                            if j == i {
                                continue;
                            }
                            let distance = (own.xy() - points[j].xy()).norm();
                            if distance <= r_c {
                                out.push(Near { index: j, distance });
                            }
                        }
                    }
                    dx += step;
                }
            }
            // Every unvisited point is at least ring · cell away.
            let reach = ring as f64 * self.cell;
            if out.len() >= k {
                // The k nearest so far; a later ring can only replace some of them.
                keep_nearest(out, k);
                if out.iter().all(|n| n.distance <= reach) {
                    break;
                }
            }
            if reach > r_c {
                break;
            }
        }
        keep_nearest(out, k);
        out.sort_unstable_by(by_distance);
    }

    /// Every agent j != i within horizontal distance `r` of `own` (agent `i`), in no
    /// particular order; by checking every point when the grid was not built.
    pub fn within(
        &self,
        i: usize,
        own: &Vector3<f64>,
        points: &[Vector3<f64>],
        r: f64,
        out: &mut Vec<Near>,
    ) {
        out.clear();
        let mut visit = |j: usize| {
            if j != i {
                let distance = (own.xy() - points[j].xy()).norm();
                if distance <= r {
                    out.push(Near { index: j, distance });
                }
            }
        };
        if self.n < BRUTE_FORCE_BELOW {
            (0..points.len()).for_each(visit);
            return;
        }
        // A point within r lies at most ceil(r / cell) cells away on each axis; only cells of
        // the grid (the agents' bounding box) are visited.
        let (cx, cy) = key(own, self.cell);
        let reach = (r / self.cell).ceil().min(i64::MAX as f64 / 4.0) as i64;
        let (x0, y0) = self.origin;
        let (x1, y1) = (x0 + self.dims.0 - 1, y0 + self.dims.1 - 1);
        for y in (cy.saturating_sub(reach)).max(y0)..=(cy.saturating_add(reach)).min(y1) {
            for x in (cx.saturating_sub(reach)).max(x0)..=(cx.saturating_add(reach)).min(x1) {
                if let Some(s) = self.slot((x, y)) {
                    self.members[self.start[s]..self.start[s + 1]]
                        .iter()
                        .for_each(|&j| visit(j));
                }
            }
        }
    }
}

fn key(p: &Vector3<f64>, cell: f64) -> (i64, i64) {
    ((p.x / cell).floor() as i64, (p.y / cell).floor() as i64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// `n` points with x and y drawn from the ranges and z from 0..30 m.
    fn random_points(
        rng: &mut impl Rng,
        n: usize,
        x: std::ops::Range<f64>,
        y: std::ops::Range<f64>,
    ) -> Vec<Vector3<f64>> {
        (0..n)
            .map(|_| {
                Vector3::new(
                    rng.random_range(x.clone()),
                    rng.random_range(y.clone()),
                    rng.random_range(0.0..30.0),
                )
            })
            .collect()
    }

    #[test]
    fn grid_equals_brute_force() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for n in [5usize, 40, 300] {
            let pts = random_points(&mut rng, n, 0.0..150.0, -20.0..60.0);
            let g = NeighbourGrid::new(&pts, 7.0);
            let (mut a, mut b) = (Vec::new(), Vec::new());
            for (k, r_c) in [(10, 100.0), (3, 12.0), (400, 30.0)] {
                for (i, p) in pts.iter().enumerate() {
                    let own = p + Vector3::new(0.3, -0.2, 0.0);
                    g.nearest(i, &own, &pts, k, r_c, &mut a);
                    brute_force(i, &own, &pts, k, r_c, &mut b);
                    assert_eq!(a, b, "n {n} agent {i} k {k}");
                }
            }
        }
    }

    #[test]
    fn within_finds_every_point_in_the_radius() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for n in [5usize, 40, 300] {
            let pts = random_points(&mut rng, n, -50.0..100.0, 0.0..60.0);
            let g = NeighbourGrid::new(&pts, 6.0);
            let mut got = Vec::new();
            for r in [0.0, 2.5, 6.0, 17.3, 1e9] {
                for (i, p) in pts.iter().enumerate() {
                    let own = p + Vector3::new(-0.4, 0.7, 3.0);
                    g.within(i, &own, &pts, r, &mut got);
                    let mut found: Vec<usize> = got.iter().map(|m| m.index).collect();
                    found.sort_unstable();
                    let want: Vec<usize> = (0..n)
                        .filter(|&j| j != i && (own.xy() - pts[j].xy()).norm() <= r)
                        .collect();
                    assert_eq!(found, want, "n {n} agent {i} r {r}");
                }
            }
        }
    }

    #[test]
    fn ties_keep_the_lower_index_and_k_zero_finds_none() {
        // A square lattice of 2 m: many neighbours at exactly the same distance, so the
        // index decides which of them are among the k nearest and in which order.
        let pts: Vec<Vector3<f64>> = (0..400)
            .map(|j| Vector3::new((j % 20) as f64 * 2.0, (j / 20) as f64 * 2.0, 10.0))
            .collect();
        let g = NeighbourGrid::new(&pts, 5.0);
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for k in [0, 1, 3, 4, 6, 10] {
            for i in [0, 21, 210, 399] {
                g.nearest(i, &pts[i], &pts, k, 100.0, &mut a);
                brute_force(i, &pts[i], &pts, k, 100.0, &mut b);
                assert_eq!(a, b, "agent {i} k {k}");
                assert_eq!(a.len(), k);
                assert!(a.windows(2).all(|w| by_distance(&w[0], &w[1]).is_lt()));
            }
        }
        // Agent 210 (column 10, row 10): its four nearest, all at 2 m, in index order.
        g.nearest(210, &pts[210], &pts, 4, 100.0, &mut a);
        let idx: Vec<usize> = a.iter().map(|n| n.index).collect();
        assert_eq!(idx, [190, 209, 211, 230]);
    }
}
