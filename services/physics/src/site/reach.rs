//! Reachability on a ground grid: which cells a robot of a given clearance can reach from the
//! start area, flying at street level around every obstacle piece.

use std::collections::VecDeque;

use super::Site;

/// Grid resolution of the reachability check, m.
pub const CELL: f64 = 1.0;
/// Clearance a free cell keeps from every obstacle footprint, m (passages at least twice this
/// wide stay open).
pub const CLEARANCE: f64 = 2.0;

/// Free and reached cells of a site.
#[derive(Debug, Clone)]
pub struct ReachGrid {
    origin: [f64; 2],
    cols: usize,
    rows: usize,
    free: Vec<bool>,
    reached: Vec<bool>,
}

impl ReachGrid {
    /// Rasterises the site (a cell is free when its centre keeps `clearance` from every
    /// footprint) and floods the free cells from the start area's centre (4-connected).
    pub fn new(site: &Site, clearance: f64) -> Self {
        let d = &site.domain;
        let origin = [d.lower[0], d.lower[1]];
        let cols = ((d.upper[0] - d.lower[0]) / CELL).ceil().max(1.0) as usize;
        let rows = ((d.upper[1] - d.lower[1]) / CELL).ceil().max(1.0) as usize;
        let mut free = vec![true; cols * rows];
        for b in &site.boxes {
            let f = b.footprint();
            let [x0, y0, x1, y1] = f.aabb();
            let c0 = (((x0 - clearance - origin[0]) / CELL).floor().max(0.0)) as usize;
            let r0 = (((y0 - clearance - origin[1]) / CELL).floor().max(0.0)) as usize;
            let c1 = ((((x1 + clearance - origin[0]) / CELL).ceil()) as usize).min(cols);
            let r1 = ((((y1 + clearance - origin[1]) / CELL).ceil()) as usize).min(rows);
            for r in r0..r1 {
                for c in c0..c1 {
                    let p = [
                        origin[0] + (c as f64 + 0.5) * CELL,
                        origin[1] + (r as f64 + 0.5) * CELL,
                    ];
                    if f.distance(p) < clearance {
                        free[r * cols + c] = false;
                    }
                }
            }
        }
        let mut g = Self {
            origin,
            cols,
            rows,
            reached: vec![false; cols * rows],
            free,
        };
        g.flood([site.start.center[0], site.start.center[1]]);
        g
    }

    fn cell(&self, p: [f64; 2]) -> Option<usize> {
        let c = ((p[0] - self.origin[0]) / CELL).floor();
        let r = ((p[1] - self.origin[1]) / CELL).floor();
        (c >= 0.0 && r >= 0.0 && (c as usize) < self.cols && (r as usize) < self.rows)
            .then(|| r as usize * self.cols + c as usize)
    }

    fn flood(&mut self, from: [f64; 2]) {
        let Some(s) = self.cell(from).filter(|i| self.free[*i]) else {
            return;
        };
        let mut queue = VecDeque::from([s]);
        self.reached[s] = true;
        while let Some(i) = queue.pop_front() {
            let (r, c) = (i / self.cols, i % self.cols);
            let mut visit = |j: usize| {
                if self.free[j] && !self.reached[j] {
                    self.reached[j] = true;
                    queue.push_back(j);
                }
            };
            if c > 0 {
                visit(i - 1);
            }
            if c + 1 < self.cols {
                visit(i + 1);
            }
            if r > 0 {
                visit(i - self.cols);
            }
            if r + 1 < self.rows {
                visit(i + self.cols);
            }
        }
    }

    /// True when the cell holding `p` keeps the clearance from every obstacle.
    pub fn is_free(&self, p: [f64; 2]) -> bool {
        self.cell(p).is_some_and(|i| self.free[i])
    }

    /// True when the cell holding `p` is reached from the start.
    pub fn is_reached(&self, p: [f64; 2]) -> bool {
        self.cell(p).is_some_and(|i| self.reached[i])
    }

    /// Fraction of the free cells that are reached.
    pub fn reached_fraction(&self) -> f64 {
        let free = self.free.iter().filter(|f| **f).count().max(1);
        self.reached.iter().filter(|r| **r).count() as f64 / free as f64
    }
}

/// The centre of the start area lies within [`CLEARANCE`] of an obstacle: nothing can be
/// reached from it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("the start area's centre is within {CLEARANCE} m of an obstacle")]
pub struct StartBlocked;

/// Indices of the targets that cannot be reached from the start area (empty: all reachable).
pub fn unreachable_targets(site: &Site) -> Result<Vec<usize>, StartBlocked> {
    let g = ReachGrid::new(site, CLEARANCE);
    let start = [site.start.center[0], site.start.center[1]];
    if !g.is_reached(start) {
        return Err(StartBlocked);
    }
    Ok(site
        .targets
        .iter()
        .enumerate()
        .filter(|(_, t)| !g.is_reached([t.pos[0], t.pos[1]]))
        .map(|(i, _)| i)
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::site::{SiteBox, Target, TargetKind};

    #[test]
    fn a_walled_in_target_is_unreachable_and_a_gap_opens_it() {
        let mut s = Site::open(100.0, [10.0, 50.0, 10.0]);
        // A wall across the whole site at x = 50 with no gap.
        s.boxes.push(SiteBox {
            center: [50.0, 50.0, 5.0],
            half_extents: [1.0, 50.0, 5.0],
            yaw: 0.0,
        });
        s.targets.push(Target {
            pos: [90.0, 50.0, 0.0],
            kind: TargetKind::Victim,
        });
        assert_eq!(unreachable_targets(&s), Ok(vec![0]));
        // Two wall halves with a 10 m gap in the middle.
        s.boxes[0] = SiteBox {
            center: [50.0, 22.5, 5.0],
            half_extents: [1.0, 22.5, 5.0],
            yaw: 0.0,
        };
        s.boxes.push(SiteBox {
            center: [50.0, 77.5, 5.0],
            half_extents: [1.0, 22.5, 5.0],
            yaw: 0.0,
        });
        assert_eq!(unreachable_targets(&s), Ok(vec![]));
    }
}
