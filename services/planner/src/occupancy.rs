//! The 2.5-D occupancy grid of a site: square cells over the domain, each holding the lowest
//! altitude at which it is free (the highest top of any obstacle piece whose footprint, grown
//! by the clearance margin, overlaps the cell, plus that margin), and a conservative
//! line-of-sight test that checks every cell a segment touches.

mod margin_cache;

pub use margin_cache::MarginCache;

use mpl_physics::site::footprint::Rect;
use mpl_physics::site::{Domain, Site};
use mpl_physics::world::R_BODY;

/// Default cell side, m.
pub const DEFAULT_CELL: f64 = 2.0;
/// Default safety distance h_s, m (the fixed preference of `launch.toml`).
pub const DEFAULT_SAFETY: f64 = 1.5;
/// Smallest cell side accepted, m (finer grids are clamped to it).
pub const MIN_CELL: f64 = 0.1;
/// Most cells a grid holds: a domain that would need more gets larger cells.
pub const MAX_CELLS: usize = 1 << 24;
/// Relative tolerance of the segment walk: crossings closer than this (in segment parameter)
/// count as passing through a corner, and both cells beside the corner are checked.
const CORNER_EPS: f64 = 1e-9;

/// How a grid is built from a site.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OccupancyConfig {
    /// Cell side, m (> 0; at least [`MIN_CELL`]).
    pub cell: f64,
    /// Clearance kept from every obstacle piece and the domain edge, horizontally and above the
    /// tops, m (the safety distance h_s plus the body radius; >= 0).
    pub margin: f64,
}

impl Default for OccupancyConfig {
    /// 2 m cells, margin h_s + r_body = 1.5 + 0.5 m.
    fn default() -> Self {
        Self::for_safety(DEFAULT_SAFETY, DEFAULT_CELL)
    }
}

impl OccupancyConfig {
    /// Cells of `cell` m and the margin of safety distance `h_s`: r0_sh = h_s + r_body.
    pub fn for_safety(h_s: f64, cell: f64) -> Self {
        Self {
            cell,
            margin: h_s + R_BODY,
        }
    }
}

/// A grid cell: column (x) and row (y).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Cell {
    /// Column index, along x.
    pub col: usize,
    /// Row index, along y.
    pub row: usize,
}

/// One obstacle piece as the grid sees it: footprint and top.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obstacle {
    /// Footprint in the ground plane.
    pub footprint: Rect,
    /// Height of the top above z = 0, m.
    pub top: f64,
}

/// The occupancy grid of a site.
#[derive(Debug, Clone, PartialEq)]
pub struct Occupancy {
    origin: [f64; 2],
    cell: f64,
    margin: f64,
    cols: usize,
    rows: usize,
    /// Per cell: free at altitudes >= this (-inf: always free, +inf: never).
    floor: Vec<f64>,
    domain: Domain,
    obstacles: Vec<Obstacle>,
}

/// Smallest distance between two convex polygons (0 when they overlap or touch).
fn polygon_distance(a: &Rect, b: &Rect) -> f64 {
    if overlap(a, b) {
        return 0.0;
    }
    let ab = a
        .corners()
        .iter()
        .map(|p| b.distance(*p))
        .fold(f64::INFINITY, f64::min);
    let ba = b
        .corners()
        .iter()
        .map(|p| a.distance(*p))
        .fold(f64::INFINITY, f64::min);
    ab.min(ba)
}

/// Separating-axis test of two rectangles; touching counts as overlapping.
fn overlap(a: &Rect, b: &Rect) -> bool {
    let (ca, cb) = (a.corners(), b.corners());
    for r in [a, b] {
        let (s, c) = r.yaw.sin_cos();
        for axis in [[c, s], [-s, c]] {
            let proj = |pts: &[[f64; 2]; 4]| {
                pts.iter()
                    .map(|p| p[0] * axis[0] + p[1] * axis[1])
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                        (lo.min(v), hi.max(v))
                    })
            };
            let ((a0, a1), (b0, b1)) = (proj(&ca), proj(&cb));
            if a1 < b0 || b1 < a0 {
                return false;
            }
        }
    }
    true
}

/// Whether a piece at distance `dist` from a cell's square blocks it under margin `m`: closer
/// than the margin; touching footprints block only with a margin of 0.
fn blocks(dist: f64, m: f64) -> bool {
    if m > 0.0 {
        dist < m
    } else {
        dist == 0.0
    }
}

/// A margin as [`Occupancy::from_site`] takes it: a negative or non-finite one counts as 0.
fn normalised_margin(margin: f64) -> f64 {
    if margin.is_finite() {
        margin.max(0.0)
    } else {
        0.0
    }
}

impl Occupancy {
    /// Rasterises `site` exactly: a cell is blocked at altitude z when some piece, grown by
    /// `margin` horizontally, overlaps the cell's square and the piece's top + margin > z, and at
    /// every altitude when the square reaches closer than `margin` to the domain's side. A
    /// non-finite or non-positive cell falls back to [`DEFAULT_CELL`]; a negative or non-finite
    /// margin counts as 0; a domain needing more than [`MAX_CELLS`] cells gets larger ones.
    /// Every piece counts from the ground up to its top (2.5-D).
    pub fn from_site(site: &Site, config: OccupancyConfig) -> Self {
        let cell = if config.cell.is_finite() && config.cell > 0.0 {
            config.cell.max(MIN_CELL)
        } else {
            DEFAULT_CELL
        };
        let margin = normalised_margin(config.margin);
        let d = site.domain;
        let origin = [d.lower[0], d.lower[1]];
        let extent = |k: usize| {
            let e = d.upper[k] - d.lower[k];
            if e.is_finite() && e > 0.0 {
                e
            } else {
                cell
            }
        };
        // A huge domain coarsens the grid rather than exhausting memory.
        let cell = cell.max((extent(0) * extent(1) / MAX_CELLS as f64).sqrt());
        let span = |k: usize| (extent(k) / cell).ceil().clamp(1.0, MAX_CELLS as f64) as usize;
        let (cols, rows) = (span(0), span(1));
        let obstacles: Vec<Obstacle> = site
            .boxes
            .iter()
            .map(|b| Obstacle {
                footprint: b.footprint(),
                top: b.top(),
            })
            .collect();
        let mut g = Self {
            origin,
            cell,
            margin,
            cols,
            rows,
            floor: vec![f64::NEG_INFINITY; cols * rows],
            domain: d,
            obstacles,
        };
        g.block_edges();
        for i in 0..g.obstacles.len() {
            g.block_obstacle(g.obstacles[i]);
        }
        g
    }

    /// Blocks the cells whose square reaches closer than the margin to the domain's side.
    fn block_edges(&mut self) {
        for row in 0..self.rows {
            for col in 0..self.cols {
                if self.near_edge(Cell { col, row }) {
                    self.floor[row * self.cols + col] = f64::INFINITY;
                }
            }
        }
    }

    /// Whether the square of cell `c` reaches closer than the margin to the domain's side.
    fn near_edge(&self, c: Cell) -> bool {
        let d = self.domain;
        let eps = 1e-9 * self.cell;
        let [x0, y0, x1, y1] = self.square(c);
        x0 < d.lower[0] + self.margin - eps
            || y0 < d.lower[1] + self.margin - eps
            || x1 > d.upper[0] - self.margin + eps
            || y1 > d.upper[1] - self.margin + eps
    }

    /// Raises the floor of every cell the grown footprint of `o` overlaps.
    fn block_obstacle(&mut self, o: Obstacle) {
        let m = self.margin;
        let [c0, c1, r0, r1] = self.reach_range(&o, m);
        let level = o.top + m;
        for row in r0..=r1 {
            for col in c0..=c1 {
                let i = row * self.cols + col;
                if self.floor[i] >= level {
                    continue;
                }
                if blocks(self.square_distance(&o, Cell { col, row }), m) {
                    self.floor[i] = level;
                }
            }
        }
    }

    /// Columns c0..=c1 and rows r0..=r1 of the cells that the footprint of `o` grown by `m`
    /// may reach (its bounding box, grown, clamped to the grid).
    fn reach_range(&self, o: &Obstacle, m: f64) -> [usize; 4] {
        let [x0, y0, x1, y1] = o.footprint.aabb();
        let index = |v: f64, k: usize, n: usize| {
            (((v - self.origin[k]) / self.cell).floor()).clamp(0.0, n as f64 - 1.0) as usize
        };
        [
            index(x0 - m, 0, self.cols),
            index(x1 + m, 0, self.cols),
            index(y0 - m, 1, self.rows),
            index(y1 + m, 1, self.rows),
        ]
    }

    /// Distance from the square of cell `c` to the footprint of `o`, m.
    fn square_distance(&self, o: &Obstacle, c: Cell) -> f64 {
        let [sx0, sy0, sx1, sy1] = self.square(c);
        let sq = Rect {
            center: [(sx0 + sx1) / 2.0, (sy0 + sy1) / 2.0],
            half: [self.cell / 2.0; 2],
            yaw: 0.0,
        };
        polygon_distance(&o.footprint, &sq)
    }

    /// Cell side, m.
    pub fn cell_size(&self) -> f64 {
        self.cell
    }

    /// Clearance margin the grid was built with, m.
    pub fn margin(&self) -> f64 {
        self.margin
    }

    /// Number of columns (x) and rows (y).
    pub fn dims(&self) -> (usize, usize) {
        (self.cols, self.rows)
    }

    /// The site's domain.
    pub fn domain(&self) -> &Domain {
        &self.domain
    }

    /// The obstacle pieces of the site.
    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }

    /// Index of `c` in row-major order (callers keep `c` within [`Self::dims`]).
    pub fn index(&self, c: Cell) -> usize {
        c.row * self.cols + c.col
    }

    /// The cell of row-major index `i`.
    pub fn cell_at(&self, i: usize) -> Cell {
        Cell {
            col: i % self.cols,
            row: i / self.cols,
        }
    }

    /// The cell holding the horizontal point `xy` (None outside the grid or not finite).
    pub fn cell_of(&self, xy: [f64; 2]) -> Option<Cell> {
        let c = ((xy[0] - self.origin[0]) / self.cell).floor();
        let r = ((xy[1] - self.origin[1]) / self.cell).floor();
        (c >= 0.0 && r >= 0.0 && c < self.cols as f64 && r < self.rows as f64).then_some(Cell {
            col: c as usize,
            row: r as usize,
        })
    }

    /// The cell nearest to `xy` (clamped into the grid; None when not finite).
    pub fn clamped_cell_of(&self, xy: [f64; 2]) -> Option<Cell> {
        if !(xy[0].is_finite() && xy[1].is_finite()) {
            return None;
        }
        let c = ((xy[0] - self.origin[0]) / self.cell).floor();
        let r = ((xy[1] - self.origin[1]) / self.cell).floor();
        Some(Cell {
            col: c.clamp(0.0, self.cols as f64 - 1.0) as usize,
            row: r.clamp(0.0, self.rows as f64 - 1.0) as usize,
        })
    }

    /// Centre of cell `c`, m.
    pub fn center_of(&self, c: Cell) -> [f64; 2] {
        [
            self.origin[0] + (c.col as f64 + 0.5) * self.cell,
            self.origin[1] + (c.row as f64 + 0.5) * self.cell,
        ]
    }

    /// The square of cell `c`: `[x_min, y_min, x_max, y_max]`, m.
    pub fn square(&self, c: Cell) -> [f64; 4] {
        let x0 = self.origin[0] + c.col as f64 * self.cell;
        let y0 = self.origin[1] + c.row as f64 * self.cell;
        [x0, y0, x0 + self.cell, y0 + self.cell]
    }

    /// Lowest altitude at which cell `c` is free, m (-inf: free everywhere, +inf: never; +inf
    /// also for a cell outside the grid).
    pub fn floor(&self, c: Cell) -> f64 {
        if c.col < self.cols && c.row < self.rows {
            self.floor[self.index(c)]
        } else {
            f64::INFINITY
        }
    }

    /// True when cell `c` is free for flight at `altitude` (false outside the grid).
    pub fn is_free(&self, c: Cell, altitude: f64) -> bool {
        self.floor(c) <= altitude
    }

    /// True when the point `xy` lies in a free cell at `altitude`.
    pub fn is_free_at(&self, xy: [f64; 2], altitude: f64) -> bool {
        self.cell_of(xy).is_some_and(|c| self.is_free(c, altitude))
    }

    /// True when every cell the segment from `a` to `b` passes through (corners included: a
    /// segment through a cell corner checks both cells beside it) is free at `altitude`. False
    /// when the segment leaves the grid or a point is not finite.
    pub fn segment_free(&self, a: [f64; 2], b: [f64; 2], altitude: f64) -> bool {
        self.walk(a, b, |c| self.is_free(c, altitude))
    }

    /// Calls `visit` on every cell the segment from `a` to `b` touches, in order from `a`, until
    /// it returns false. True when every call returned true; false when one did not, when the
    /// segment leaves the grid or when a point is not finite.
    pub fn walk(&self, a: [f64; 2], b: [f64; 2], mut visit: impl FnMut(Cell) -> bool) -> bool {
        let to_grid = |p: [f64; 2]| {
            [
                (p[0] - self.origin[0]) / self.cell,
                (p[1] - self.origin[1]) / self.cell,
            ]
        };
        let (ga, gb) = (to_grid(a), to_grid(b));
        let inside = |g: [f64; 2]| {
            g.iter().all(|v| v.is_finite())
                && (0.0..=self.cols as f64).contains(&g[0])
                && (0.0..=self.rows as f64).contains(&g[1])
        };
        if !inside(ga) || !inside(gb) {
            return false;
        }
        let clamp = |v: f64, n: usize| (v.floor() as i64).clamp(0, n as i64 - 1);
        let (mut c, mut r) = (clamp(ga[0], self.cols), clamp(ga[1], self.rows));
        let (dx, dy) = (gb[0] - ga[0], gb[1] - ga[1]);
        let axis = |d: f64, g: f64, i: i64| -> (i64, f64, f64) {
            if d > 0.0 {
                (1, ((i + 1) as f64 - g) / d, 1.0 / d)
            } else if d < 0.0 {
                (-1, (g - i as f64) / -d, -1.0 / d)
            } else {
                (0, f64::INFINITY, f64::INFINITY)
            }
        };
        let (sx, mut tx, ddx) = axis(dx, ga[0], c);
        let (sy, mut ty, ddy) = axis(dy, ga[1], r);
        let mut check = |c: i64, r: i64| -> Option<bool> {
            if c < 0 || r < 0 || c >= self.cols as i64 || r >= self.rows as i64 {
                // Only a segment ending on the grid's outer edge steps out: the edge cells it
                // touches were checked already and are blocked whenever the margin is > 0.
                return None;
            }
            Some(visit(Cell {
                col: c as usize,
                row: r as usize,
            }))
        };
        if check(c, r) == Some(false) {
            return false;
        }
        for _ in 0..(self.cols + self.rows + 4) {
            let t = tx.min(ty);
            if t > 1.0 + CORNER_EPS {
                return true;
            }
            if (tx - ty).abs() <= CORNER_EPS {
                // Through a corner: both cells beside it, then the diagonal one.
                if check(c + sx, r) == Some(false) || check(c, r + sy) == Some(false) {
                    return false;
                }
                c += sx;
                r += sy;
                tx += ddx;
                ty += ddy;
            } else if tx < ty {
                c += sx;
                tx += ddx;
            } else {
                r += sy;
                ty += ddy;
            }
            if check(c, r) == Some(false) {
                return false;
            }
        }
        // Only rounding could exhaust the walk: say "not free" rather than guess.
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polygon_distance_is_zero_on_overlap_and_exact_apart() {
        let a = Rect {
            center: [0.0, 0.0],
            half: [1.0, 1.0],
            yaw: 0.0,
        };
        let b = Rect {
            center: [4.0, 0.0],
            half: [1.0, 1.0],
            yaw: std::f64::consts::FRAC_PI_4,
        };
        assert!((polygon_distance(&a, &b) - (3.0 - std::f64::consts::SQRT_2)).abs() < 1e-12);
        let c = Rect {
            center: [1.5, 0.5],
            ..a
        };
        assert_eq!(polygon_distance(&a, &c), 0.0);
    }

    #[test]
    fn a_walk_through_a_corner_visits_both_side_cells() {
        let site = Site::open(10.0, [5.0, 5.0, 5.0]);
        let g = Occupancy::from_site(
            &site,
            OccupancyConfig {
                cell: 1.0,
                margin: 0.0,
            },
        );
        let mut seen = Vec::new();
        assert!(g.walk([0.5, 0.5], [2.5, 2.5], |c| {
            seen.push((c.col, c.row));
            true
        }));
        assert_eq!(
            seen,
            vec![(0, 0), (1, 0), (0, 1), (1, 1), (2, 1), (1, 2), (2, 2)]
        );
    }

    #[test]
    fn odd_sites_and_segments_do_not_panic() {
        let mut site = Site::open(10.0, [5.0, 5.0, 5.0]);
        site.domain.upper[0] = f64::NAN;
        let g = Occupancy::from_site(&site, OccupancyConfig::default());
        assert!(g.dims().0 >= 1 && g.dims().1 >= 1);
        site.domain.upper = [1e7, 1e7, 50.0];
        let g = Occupancy::from_site(&site, OccupancyConfig::default());
        assert!(g.dims().0 * g.dims().1 <= MAX_CELLS && g.cell_size() > DEFAULT_CELL);
        let g = Occupancy::from_site(
            &Site::open(10.0, [5.0, 5.0, 5.0]),
            OccupancyConfig {
                cell: f64::NAN,
                margin: -1.0,
            },
        );
        assert_eq!((g.cell_size(), g.margin()), (DEFAULT_CELL, 0.0));
        assert!(g.segment_free([1.0, 1.0], [9.0, 9.0], 5.0));
        assert!(!g.segment_free([1.0, 1.0], [11.0, 9.0], 5.0));
        assert!(!g.segment_free([1.0, f64::NAN], [9.0, 9.0], 5.0));
        assert_eq!(g.cell_of([f64::NAN, 1.0]), None);
    }
}
