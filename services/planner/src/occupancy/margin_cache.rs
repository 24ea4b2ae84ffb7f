//! Occupancy grids for a changing safety distance: the distances from every cell near an
//! obstacle piece to its footprint, measured once, so that the grid of any margin up to a
//! bound is built without geometry. A live learner moves h_s at every update, and the
//! planner rebuilt its grid from the site each time.

use super::{blocks, normalised_margin, Cell, Occupancy, OccupancyConfig};
use mpl_physics::site::Site;

/// The cells each obstacle piece reaches within `reach` and their square-to-footprint
/// distances, beside a grid built with that reach (its geometry: origin, cells, pieces).
#[derive(Debug, Clone)]
pub struct MarginCache {
    grid: Occupancy,
    /// Per piece: (column, row, distance) of the cells its footprint grown by the reach may
    /// touch.
    near: Vec<Vec<(usize, usize, f64)>>,
    /// The cells near the domain's side at the reach: the only ones a smaller margin may
    /// block there.
    edge: Vec<Cell>,
}

impl MarginCache {
    /// Measures `site` on cells of `cell` m for margins up to `reach` m.
    pub fn new(site: &Site, cell: f64, reach: f64) -> Self {
        let grid = Occupancy::from_site(
            site,
            OccupancyConfig {
                cell,
                margin: reach,
            },
        );
        let near = grid
            .obstacles
            .iter()
            .map(|o| {
                let [c0, c1, r0, r1] = grid.reach_range(o, grid.margin);
                (r0..=r1)
                    .flat_map(|row| (c0..=c1).map(move |col| (col, row)))
                    .map(|(col, row)| (col, row, grid.square_distance(o, Cell { col, row })))
                    .collect()
            })
            .collect();
        let edge = (0..grid.rows)
            .flat_map(|row| (0..grid.cols).map(move |col| Cell { col, row }))
            .filter(|&c| grid.near_edge(c))
            .collect();
        Self { grid, near, edge }
    }

    /// The largest margin served, m.
    pub fn reach(&self) -> f64 {
        self.grid.margin
    }

    /// The grid of `margin` (taken as [`Occupancy::from_site`] takes it), equal to
    /// `Occupancy::from_site` with this cache's site and cell; `None` above the reach.
    pub fn grid(&self, margin: f64) -> Option<Occupancy> {
        let m = normalised_margin(margin);
        if m > self.grid.margin {
            return None;
        }
        let base = &self.grid;
        let mut g = Occupancy {
            origin: base.origin,
            cell: base.cell,
            margin: m,
            cols: base.cols,
            rows: base.rows,
            floor: vec![f64::NEG_INFINITY; base.floor.len()],
            domain: base.domain,
            obstacles: base.obstacles.clone(),
        };
        // What block_edges would block: near the side at m implies near it at the reach.
        for &c in &self.edge {
            if g.near_edge(c) {
                let i = g.index(c);
                g.floor[i] = f64::INFINITY;
            }
        }
        for (o, near) in g.obstacles.iter().zip(&self.near) {
            // The cells from_site visits for this margin, then the same test and level.
            let [c0, c1, r0, r1] = g.reach_range(o, m);
            let level = o.top + m;
            for &(col, row, dist) in near {
                if (c0..=c1).contains(&col) && (r0..=r1).contains(&row) && blocks(dist, m) {
                    let f = &mut g.floor[row * g.cols + col];
                    if *f < level {
                        *f = level;
                    }
                }
            }
        }
        Some(g)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mpl_physics::site::generate::generate;

    /// The cached grid equals the grid rasterised from the site, margin by margin, at the
    /// bounds too; above the reach there is none.
    #[test]
    fn every_margin_gives_the_grid_of_the_site() {
        for seed in [0, 3] {
            let site = generate(seed);
            let cache = MarginCache::new(&site, 2.0, 3.5);
            for m in [
                0.0,
                -1.0,
                f64::NAN,
                0.5,
                0.73,
                1.0,
                1.5,
                2.0,
                2.61,
                3.0,
                3.5,
            ] {
                let want = Occupancy::from_site(
                    &site,
                    OccupancyConfig {
                        cell: 2.0,
                        margin: m,
                    },
                );
                assert!(cache.grid(m) == Some(want), "seed {seed}, margin {m}");
            }
            assert!(cache.grid(3.6).is_none());
        }
    }
}
