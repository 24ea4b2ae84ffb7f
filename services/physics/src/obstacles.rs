//! Distance queries against the site's obstacle pieces with parry3d-f64 cuboids, through a
//! uniform ground grid so that a query visits only the pieces near it.

use nalgebra::Vector3;
use parry3d_f64::math::{Pose, Rot3, Vector};
use parry3d_f64::query::PointQuery;
use parry3d_f64::shape::Cuboid;

use crate::site::{Site, SiteBox};

/// Side of a grid cell, m.
const CELL: f64 = 10.0;

/// Slack added to a footprint's bounds before they reject a point, m, beside a relative part
/// of 8 ulps of the footprint's coordinates (both far above the rounding of the test).
const BOUNDS_SLACK: f64 = 1e-6;

/// A footprint's containment test with its trigonometry done once.
#[derive(Debug, Clone, Copy)]
struct CoverTest {
    bounds: [f64; 4],
    sin_cos: (f64, f64),
}

impl CoverTest {
    fn new(f: &crate::site::footprint::Rect) -> Self {
        let a = f.aabb();
        let scale = f.center[0].abs().max(f.center[1].abs()) + f.half[0].max(f.half[1]);
        let slack = BOUNDS_SLACK + 8.0 * f64::EPSILON * scale;
        Self {
            bounds: [a[0] - slack, a[1] - slack, a[2] + slack, a[3] + slack],
            sin_cos: f.yaw.sin_cos(),
        }
    }

    /// [`Rect::contains`](crate::site::footprint::Rect::contains) of `f`, the same arithmetic.
    fn contains(&self, f: &crate::site::footprint::Rect, [x, y]: [f64; 2]) -> bool {
        let b = self.bounds;
        if x < b[0] || y < b[1] || x > b[2] || y > b[3] {
            return false;
        }
        let (s, c) = self.sin_cos;
        let (dx, dy) = (x - f.center[0], y - f.center[1]);
        let l = [c * dx + s * dy, -s * dx + c * dy];
        l[0].abs() <= f.half[0] && l[1].abs() <= f.half[1]
    }
}

/// The closest obstacle surface to a query point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nearest {
    /// Index of the piece in the site's `boxes`.
    pub index: usize,
    /// The closest point on its surface, m.
    pub point: Vector3<f64>,
    /// Distance to that surface, m (negative inside the piece: the penetration depth).
    pub distance: f64,
}

/// The obstacle pieces of a site, indexed by a uniform ground grid.
#[derive(Debug, Clone)]
pub struct ObstacleField {
    shapes: Vec<(Cuboid, Pose)>,
    footprints: Vec<crate::site::footprint::Rect>,
    /// Per piece: its footprint's bounds grown by [`BOUNDS_SLACK`] and (sin, cos) of its yaw,
    /// so that a containment test rejects far points without trigonometry.
    cover_tests: Vec<CoverTest>,
    origin: [f64; 2],
    cols: usize,
    rows: usize,
    /// Piece indices per cell (cell-major, `starts[c]..starts[c + 1]`).
    starts: Vec<u32>,
    members: Vec<u32>,
}

fn shape(b: &SiteBox) -> (Cuboid, Pose) {
    let [hx, hy, hz] = b.half_extents;
    let [cx, cy, cz] = b.center;
    (
        Cuboid::new(Vector::new(hx, hy, hz)),
        Pose::from_parts(Vector::new(cx, cy, cz), Rot3::from_rotation_z(b.yaw)),
    )
}

impl ObstacleField {
    /// Indexes every piece of `site`.
    pub fn new(site: &Site) -> Self {
        let footprints: Vec<_> = site.boxes.iter().map(|b| b.footprint()).collect();
        let (mut lo, mut hi) = (
            [site.domain.lower[0], site.domain.lower[1]],
            [site.domain.upper[0], site.domain.upper[1]],
        );
        for f in &footprints {
            let a = f.aabb();
            lo = [lo[0].min(a[0]), lo[1].min(a[1])];
            hi = [hi[0].max(a[2]), hi[1].max(a[3])];
        }
        let cols = ((hi[0] - lo[0]) / CELL).ceil().max(1.0) as usize;
        let rows = ((hi[1] - lo[1]) / CELL).ceil().max(1.0) as usize;
        let cover_tests: Vec<CoverTest> = footprints.iter().map(CoverTest::new).collect();
        let mut lists: Vec<Vec<u32>> = vec![Vec::new(); cols * rows];
        // Each piece goes into the cells its grown bounds meet, so a point any test accepts
        // lies in a cell that lists the piece.
        for (i, t) in cover_tests.iter().enumerate() {
            let a = t.bounds;
            let c0 = (((a[0] - lo[0]) / CELL).floor() as usize).min(cols - 1);
            let r0 = (((a[1] - lo[1]) / CELL).floor() as usize).min(rows - 1);
            let c1 = (((a[2] - lo[0]) / CELL).floor() as usize).min(cols - 1);
            let r1 = (((a[3] - lo[1]) / CELL).floor() as usize).min(rows - 1);
            for r in r0..=r1 {
                for c in c0..=c1 {
                    lists[r * cols + c].push(i as u32);
                }
            }
        }
        let mut starts = Vec::with_capacity(lists.len() + 1);
        let mut members = Vec::new();
        for l in &lists {
            starts.push(members.len() as u32);
            members.extend_from_slice(l);
        }
        starts.push(members.len() as u32);
        Self {
            shapes: site.boxes.iter().map(shape).collect(),
            cover_tests,
            footprints,
            origin: lo,
            cols,
            rows,
            starts,
            members,
        }
    }

    /// Number of pieces.
    pub fn len(&self) -> usize {
        self.shapes.len()
    }

    /// True when the site has no obstacle.
    pub fn is_empty(&self) -> bool {
        self.shapes.is_empty()
    }

    fn cell_of(&self, x: f64, y: f64) -> (usize, usize) {
        let c = ((x - self.origin[0]) / CELL)
            .floor()
            .clamp(0.0, (self.cols - 1) as f64);
        let r = ((y - self.origin[1]) / CELL)
            .floor()
            .clamp(0.0, (self.rows - 1) as f64);
        (c as usize, r as usize)
    }

    fn cell(&self, c: usize, r: usize) -> &[u32] {
        let i = r * self.cols + c;
        &self.members[self.starts[i] as usize..self.starts[i + 1] as usize]
    }

    /// Signed distance from `p` to piece `i` and the closest surface point (parry).
    pub fn distance_to(&self, i: usize, p: &Vector3<f64>) -> (f64, Vector3<f64>) {
        let (cuboid, pose) = &self.shapes[i];
        let proj = cuboid.project_point(pose, Vector::new(p.x, p.y, p.z), false);
        let q = Vector3::new(proj.point.x, proj.point.y, proj.point.z);
        let d = (q - p).norm();
        (if proj.is_inside { -d } else { d }, q)
    }

    /// The closest obstacle surface to `p` (None without obstacles). Searches grid rings
    /// outward until no unvisited piece can be closer.
    pub fn nearest(&self, p: &Vector3<f64>) -> Option<Nearest> {
        if self.is_empty() {
            return None;
        }
        let (c0, r0) = self.cell_of(p.x, p.y);
        let (x1, y1) = (
            self.origin[0] + self.cols as f64 * CELL,
            self.origin[1] + self.rows as f64 * CELL,
        );
        let outside = (self.origin[0] - p.x)
            .max(p.x - x1)
            .max(0.0)
            .hypot((self.origin[1] - p.y).max(p.y - y1).max(0.0));
        let mut best: Option<Nearest> = None;
        let max_ring = self.cols.max(self.rows);
        for ring in 0..=max_ring {
            let (ring_i, c0i, r0i) = (ring as isize, c0 as isize, r0 as isize);
            for r in (r0i - ring_i)..=(r0i + ring_i) {
                if r < 0 || r >= self.rows as isize {
                    continue;
                }
                let on_edge_row = r == r0i - ring_i || r == r0i + ring_i;
                let step = if on_edge_row { 1 } else { (2 * ring_i).max(1) };
                let mut c = c0i - ring_i;
                while c <= c0i + ring_i {
                    if c >= 0 && c < self.cols as isize {
                        // A piece spanning several cells is measured once per cell; the
                        // minimum is the same and no allocation is needed.
                        for &i in self.cell(c as usize, r as usize) {
                            let (d, q) = self.distance_to(i as usize, p);
                            if best.is_none_or(|b| d < b.distance) {
                                best = Some(Nearest {
                                    index: i as usize,
                                    point: q,
                                    distance: d,
                                });
                            }
                        }
                    }
                    c += step;
                }
            }
            // Pieces not seen yet lie in rings beyond this one: at least ring * CELL from the
            // projection of p onto the grid, and p is `outside` beyond that projection
            // (|p - s|² >= |p - proj p|² + |proj p - s|² for s in the grid's rectangle).
            let bound = (ring as f64 * CELL).hypot(outside);
            if best.is_some_and(|b| b.distance <= bound) {
                break;
            }
        }
        best
    }

    /// The closest obstacle surface to `p`, checking every piece (the O(pieces) reference).
    pub fn nearest_brute(&self, p: &Vector3<f64>) -> Option<Nearest> {
        (0..self.len())
            .map(|i| {
                let (distance, point) = self.distance_to(i, p);
                Nearest {
                    index: i,
                    point,
                    distance,
                }
            })
            .min_by(|a, b| a.distance.total_cmp(&b.distance))
    }

    /// How many of the ground `points` lie under some piece (each counted as [`Self::covers`]
    /// would), testing only the pieces whose bounds meet the points' bounding box.
    pub fn count_covered(&self, points: &[[f64; 2]]) -> usize {
        let Some(&first) = points.first() else {
            return 0;
        };
        let (lo, hi) = points.iter().fold((first, first), |(lo, hi), p| {
            (
                [lo[0].min(p[0]), lo[1].min(p[1])],
                [hi[0].max(p[0]), hi[1].max(p[1])],
            )
        });
        let near: Vec<usize> = (0..self.cover_tests.len())
            .filter(|&i| {
                let b = self.cover_tests[i].bounds;
                b[0] <= hi[0] && b[2] >= lo[0] && b[1] <= hi[1] && b[3] >= lo[1]
            })
            .collect();
        points
            .iter()
            .filter(|&&p| {
                near.iter()
                    .any(|&i| self.cover_tests[i].contains(&self.footprints[i], p))
            })
            .count()
    }

    /// True when the ground point `(x, y)` lies under some piece.
    pub fn covers(&self, x: f64, y: f64) -> bool {
        let (c, r) = self.cell_of(x, y);
        self.cell(c, r)
            .iter()
            .any(|&i| self.cover_tests[i as usize].contains(&self.footprints[i as usize], [x, y]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn grid_search_equals_brute_force_on_random_points() {
        let site = crate::site::generate(11);
        let field = ObstacleField::new(&site);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for _ in 0..3000 {
            // Mostly on the site, some far outside it.
            let (lo, hi) = if rng.random_bool(0.7) {
                (-50.0, 450.0)
            } else {
                (-900.0, 1300.0)
            };
            let p = Vector3::new(
                rng.random_range(lo..hi),
                rng.random_range(lo..hi),
                rng.random_range(0.0..45.0),
            );
            let a = field.nearest(&p).unwrap();
            let b = field.nearest_brute(&p).unwrap();
            assert!(
                (a.distance - b.distance).abs() < 1e-9,
                "{p:?}: {a:?} vs {b:?}"
            );
        }
    }

    /// `covers` answers as `Rect::contains` of every piece: on random points and on points
    /// on and a rounding step around every footprint's corners and edge midpoints.
    #[test]
    fn covers_equals_containment_in_some_footprint() {
        let site = crate::site::generate(11);
        let field = ObstacleField::new(&site);
        let brute = |x: f64, y: f64| site.boxes.iter().any(|b| b.footprint().contains([x, y]));
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
        let mut points: Vec<[f64; 2]> = (0..20_000)
            .map(|_| {
                [
                    rng.random_range(-20.0..420.0),
                    rng.random_range(-20.0..420.0),
                ]
            })
            .collect();
        for b in &site.boxes {
            let c = b.footprint().corners();
            for k in 0..4 {
                let (p, q) = (c[k], c[(k + 1) % 4]);
                for v in [p, [(p[0] + q[0]) / 2.0, (p[1] + q[1]) / 2.0]] {
                    for (dx, dy) in [(0.0, 0.0), (1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)] {
                        let e = f64::EPSILON * v[0].abs().max(v[1].abs());
                        points.push([v[0] + dx * e, v[1] + dy * e]);
                    }
                }
            }
        }
        let mut covered = 0;
        for &[x, y] in &points {
            let want = brute(x, y);
            assert_eq!(field.covers(x, y), want, "({x}, {y})");
            covered += usize::from(want);
        }
        assert!(covered > 1000, "only {covered} points under a piece");
        assert_eq!(field.count_covered(&points), covered);
        for chunk in points.chunks(37) {
            let want = chunk.iter().filter(|p| brute(p[0], p[1])).count();
            assert_eq!(field.count_covered(chunk), want);
        }
        assert_eq!(field.count_covered(&[]), 0);
    }

    #[test]
    fn parry_distance_matches_the_box_formula() {
        let b = SiteBox {
            center: [10.0, 20.0, 5.0],
            half_extents: [4.0, 2.0, 5.0],
            yaw: 0.7,
        };
        let mut site = Site::open(100.0, [80.0, 80.0, 10.0]);
        site.boxes.push(b);
        let field = ObstacleField::new(&site);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        for _ in 0..2000 {
            let p = Vector3::new(
                rng.random_range(0.0..20.0),
                rng.random_range(10.0..30.0),
                rng.random_range(0.0..14.0),
            );
            // Local frame, then the exact signed distance of an axis-aligned box.
            let l = b.footprint().local([p.x, p.y]);
            let q = [l[0].abs() - 4.0, l[1].abs() - 2.0, (p.z - 5.0).abs() - 5.0];
            let outside = q.iter().map(|v| v.max(0.0).powi(2)).sum::<f64>().sqrt();
            let inside = q[0].max(q[1]).max(q[2]).min(0.0);
            let exact = outside + inside;
            let (d, _) = field.distance_to(0, &p);
            assert!((d - exact).abs() < 1e-9, "{p:?}: parry {d} exact {exact}");
        }
    }
}
