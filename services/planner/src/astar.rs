//! A* over the occupancy grid at one flight altitude: 8-connected (a diagonal step needs both
//! cells beside it free, so no step cuts a blocked corner), octile heuristic, deterministic
//! ties. A start inside the clearance margin moves to the nearest free cell; a blocked or
//! unreachable goal is an error that says why.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use thiserror::Error;

use crate::occupancy::{Cell, Occupancy};

/// Why no path was found.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PathError {
    /// A coordinate or the altitude is not a finite number.
    #[error("the {what} is not finite: {value:?}")]
    NotFinite {
        /// Which input ("start", "goal", "altitude").
        what: &'static str,
        /// The values given.
        value: Vec<f64>,
    },
    /// The goal lies outside the site's grid.
    #[error(
        "the goal ({:.1}, {:.1}) lies outside the site's grid {bounds:?}",
        goal[0],
        goal[1]
    )]
    GoalOutside {
        /// The goal, m.
        goal: [f64; 2],
        /// Grid bounds `[x_min, y_min, x_max, y_max]`, m.
        bounds: [f64; 4],
    },
    /// The goal's cell is blocked at the flight altitude.
    #[error(
        "the goal ({:.1}, {:.1}) lies in a blocked cell at altitude {altitude:.1} m (within \
         {margin:.1} m of an obstacle or the domain edge, or below a top + {margin:.1} m); {}",
        goal[0],
        goal[1],
        nearest_text(nearest)
    )]
    GoalBlocked {
        /// The goal, m.
        goal: [f64; 2],
        /// Flight altitude, m.
        altitude: f64,
        /// The grid's clearance margin, m.
        margin: f64,
        /// Centre of the nearest free cell, m (None: no cell is free at this altitude).
        nearest: Option<[f64; 2]>,
    },
    /// No cell at all is free at the flight altitude (the start cannot move out of the margin).
    #[error("no cell of the grid is free at altitude {altitude:.1} m")]
    NothingFree {
        /// Flight altitude, m.
        altitude: f64,
    },
    /// Start and goal are free but not connected.
    #[error(
        "the goal ({:.1}, {:.1}) cannot be reached from ({:.1}, {:.1}) at altitude {altitude:.1} \
         m: every 8-connected path is blocked ({explored} free cells reachable)",
        goal[0],
        goal[1],
        start[0],
        start[1]
    )]
    Unreachable {
        /// Where the search started (the free start cell's centre when the start moved), m.
        start: [f64; 2],
        /// The goal, m.
        goal: [f64; 2],
        /// Flight altitude, m.
        altitude: f64,
        /// Number of free cells reachable from the start.
        explored: usize,
    },
}

fn nearest_text(nearest: &Option<[f64; 2]>) -> String {
    match nearest {
        Some(p) => format!(
            "the nearest free cell is centred at ({:.1}, {:.1})",
            p[0], p[1]
        ),
        None => "no cell is free at this altitude".to_string(),
    }
}

/// The start lay in a blocked cell; the search began at the nearest free cell instead.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MovedStart {
    /// The requested start, m.
    pub requested: [f64; 2],
    /// The free cell the search began at.
    pub cell: Cell,
    /// Horizontal distance from the requested start to that cell's centre, m.
    pub distance: f64,
}

/// A path found by [`find_path`].
#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    /// The requested start, m.
    pub from: [f64; 2],
    /// The goal, m.
    pub to: [f64; 2],
    /// Flight altitude, m.
    pub altitude: f64,
    /// Cells from the start cell to the goal cell (consecutive cells are 8-neighbours).
    pub cells: Vec<Cell>,
    /// Length through the cell centres, m.
    pub length: f64,
    /// Set when the start lay in a blocked cell.
    pub moved_start: Option<MovedStart>,
    /// Cells expanded by the search.
    pub expanded: usize,
}

/// The eight steps: (dcol, drow).
pub const STEPS: [(i64, i64); 8] = [
    (1, 0),
    (0, 1),
    (-1, 0),
    (0, -1),
    (1, 1),
    (-1, 1),
    (-1, -1),
    (1, -1),
];

/// The free 8-neighbours of `c` at `altitude` and their step lengths in cells (1 or sqrt 2);
/// a diagonal step needs both orthogonal cells beside it free.
pub fn neighbours(g: &Occupancy, c: Cell, altitude: f64) -> impl Iterator<Item = (Cell, f64)> + '_ {
    let (cols, rows) = g.dims();
    let at = move |dc: i64, dr: i64| -> Option<Cell> {
        let (col, row) = (c.col as i64 + dc, c.row as i64 + dr);
        (col >= 0 && row >= 0 && (col as usize) < cols && (row as usize) < rows).then_some(Cell {
            col: col as usize,
            row: row as usize,
        })
    };
    let free = move |dc: i64, dr: i64| at(dc, dr).is_some_and(|n| g.is_free(n, altitude));
    STEPS.iter().filter_map(move |&(dc, dr)| {
        let n = at(dc, dr)?;
        if !g.is_free(n, altitude) {
            return None;
        }
        if dc != 0 && dr != 0 {
            (free(dc, 0) && free(0, dr)).then_some((n, std::f64::consts::SQRT_2))
        } else {
            Some((n, 1.0))
        }
    })
}

/// Octile distance between two cells, in cells (exact on an empty 8-connected grid).
pub fn octile(a: Cell, b: Cell) -> f64 {
    let dx = a.col.abs_diff(b.col) as f64;
    let dy = a.row.abs_diff(b.row) as f64;
    dx.max(dy) + (std::f64::consts::SQRT_2 - 1.0) * dx.min(dy)
}

/// The cells at Chebyshev distance `ring` from `c` that lie within `cols` x `rows`.
fn ring_cells(c: Cell, ring: usize, cols: usize, rows: usize) -> impl Iterator<Item = Cell> {
    let (c0, r0) = (c.col as i64 - ring as i64, c.row as i64 - ring as i64);
    let (c1, r1) = (c.col as i64 + ring as i64, c.row as i64 + ring as i64);
    let rows_tb = (c0..=c1).flat_map(move |col| [(col, r0), (col, r1)]);
    let cols_lr = (r0 + 1..r1).flat_map(move |row| [(c0, row), (c1, row)]);
    rows_tb
        .chain(cols_lr)
        .filter(move |&(col, row)| {
            col >= 0 && row >= 0 && (col as usize) < cols && (row as usize) < rows
        })
        .map(|(col, row)| Cell {
            col: col as usize,
            row: row as usize,
        })
}

/// The free cell whose centre is nearest to `xy` (ties: lowest row, then column); None when no
/// cell is free at `altitude`.
pub fn nearest_free(g: &Occupancy, xy: [f64; 2], altitude: f64) -> Option<Cell> {
    let c = g.clamped_cell_of(xy)?;
    if g.is_free(c, altitude) {
        return Some(c);
    }
    let (cols, rows) = g.dims();
    let dist = |n: Cell| {
        let p = g.center_of(n);
        (p[0] - xy[0]).hypot(p[1] - xy[1])
    };
    let mut best: Option<(f64, Cell)> = None;
    for ring in 1..cols.max(rows) {
        // Every cell of this ring is at least (ring - 1) cells away from the point.
        if best.is_some_and(|(d, _)| d < (ring as f64 - 1.0) * g.cell_size()) {
            break;
        }
        for n in ring_cells(c, ring, cols, rows) {
            if g.is_free(n, altitude) {
                let d = dist(n);
                if best.is_none_or(|(b, bc)| d < b || (d == b && n < bc)) {
                    best = Some((d, n));
                }
            }
        }
    }
    best.map(|(_, n)| n)
}

/// A queue entry: ordered so that the heap pops the lowest f, then the lowest h (deepest),
/// then the lowest cell index.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Entry {
    f: f64,
    h: f64,
    index: usize,
}

impl Eq for Entry {}

impl Ord for Entry {
    fn cmp(&self, o: &Self) -> Ordering {
        o.f.total_cmp(&self.f)
            .then(o.h.total_cmp(&self.h))
            .then(o.index.cmp(&self.index))
    }
}

impl PartialOrd for Entry {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

fn finite(what: &'static str, v: &[f64]) -> Result<(), PathError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(PathError::NotFinite {
            what,
            value: v.to_vec(),
        })
    }
}

/// The free cell to start from: the cell of `from` when free, else the nearest free cell.
pub fn start_cell(
    g: &Occupancy,
    from: [f64; 2],
    altitude: f64,
) -> Result<(Cell, Option<MovedStart>), PathError> {
    finite("start", &from)?;
    finite("altitude", &[altitude])?;
    if let Some(c) = g.cell_of(from).filter(|c| g.is_free(*c, altitude)) {
        return Ok((c, None));
    }
    let c = nearest_free(g, from, altitude).ok_or(PathError::NothingFree { altitude })?;
    let p = g.center_of(c);
    Ok((
        c,
        Some(MovedStart {
            requested: from,
            cell: c,
            distance: (p[0] - from[0]).hypot(p[1] - from[1]),
        }),
    ))
}

/// The goal's cell when it is free at `altitude`, else the error that says why.
pub fn goal_cell(g: &Occupancy, to: [f64; 2], altitude: f64) -> Result<Cell, PathError> {
    finite("goal", &to)?;
    finite("altitude", &[altitude])?;
    let Some(c) = g.cell_of(to) else {
        let (cols, rows) = g.dims();
        let lo = g.square(Cell { col: 0, row: 0 });
        let hi = g.square(Cell {
            col: cols - 1,
            row: rows - 1,
        });
        return Err(PathError::GoalOutside {
            goal: to,
            bounds: [lo[0], lo[1], hi[2], hi[3]],
        });
    };
    if !g.is_free(c, altitude) {
        return Err(PathError::GoalBlocked {
            goal: to,
            altitude,
            margin: g.margin(),
            nearest: nearest_free(g, to, altitude).map(|n| g.center_of(n)),
        });
    }
    Ok(c)
}

/// The shortest 8-connected path from `from` to `to` at `altitude` (A*, octile heuristic).
/// A start in a blocked cell moves to the nearest free cell ([`Path::moved_start`]).
pub fn find_path(
    g: &Occupancy,
    from: [f64; 2],
    to: [f64; 2],
    altitude: f64,
) -> Result<Path, PathError> {
    let (start, moved_start) = start_cell(g, from, altitude)?;
    let goal = goal_cell(g, to, altitude)?;
    let n = g.dims().0 * g.dims().1;
    SEARCH.with_borrow_mut(|search| {
        search.begin(n);
        let (si, gi) = (g.index(start), g.index(goal));
        search.relax(si, 0.0, usize::MAX);
        let h0 = octile(start, goal);
        search.heap.push(Entry {
            f: h0,
            h: h0,
            index: si,
        });
        let mut expanded = 0;
        while let Some(Entry { index, .. }) = search.heap.pop() {
            if search.closed(index) {
                continue;
            }
            search.close(index);
            expanded += 1;
            if index == gi {
                break;
            }
            let c = g.cell_at(index);
            for (nb, step) in neighbours(g, c, altitude) {
                let j = g.index(nb);
                let new = search.cost(index) + step;
                if !search.closed(j) && new < search.cost(j) {
                    search.relax(j, new, index);
                    let h = octile(nb, goal);
                    search.heap.push(Entry {
                        f: new + h,
                        h,
                        index: j,
                    });
                }
            }
        }
        if !search.closed(gi) {
            return Err(PathError::Unreachable {
                start: moved_start.map_or(from, |_| g.center_of(start)),
                goal: to,
                altitude,
                explored: expanded,
            });
        }
        let mut cells = vec![goal];
        let mut at = gi;
        while at != si {
            at = search.parent[at];
            cells.push(g.cell_at(at));
        }
        cells.reverse();
        Ok(Path {
            from,
            to,
            altitude,
            cells,
            length: search.cost(gi) * g.cell_size(),
            moved_start,
            expanded,
        })
    })
}

thread_local! {
    /// The search arrays, kept between calls on this thread (a grid has 40,000 cells).
    static SEARCH: std::cell::RefCell<Search> = std::cell::RefCell::new(Search::default());
}

/// Per-cell cost g, parent and closed flag of one search, valid for the cells stamped with
/// the current generation (the others read as unreached), so a search starts without
/// clearing the grid.
#[derive(Debug, Default)]
struct Search {
    generation: u32,
    stamp: Vec<u32>,
    cost: Vec<f64>,
    parent: Vec<usize>,
    closed: Vec<bool>,
    heap: BinaryHeap<Entry>,
}

impl Search {
    /// Starts a search over `n` cells.
    fn begin(&mut self, n: usize) {
        self.heap.clear();
        if self.stamp.len() != n || self.generation == u32::MAX {
            self.stamp = vec![0; n];
            self.cost = vec![f64::INFINITY; n];
            self.parent = vec![usize::MAX; n];
            self.closed = vec![false; n];
            self.generation = 0;
        }
        self.generation += 1;
    }

    fn reached(&self, i: usize) -> bool {
        self.stamp[i] == self.generation
    }

    fn cost(&self, i: usize) -> f64 {
        if self.reached(i) {
            self.cost[i]
        } else {
            f64::INFINITY
        }
    }

    fn closed(&self, i: usize) -> bool {
        self.reached(i) && self.closed[i]
    }

    /// Cell `i` reached at cost `g` from `parent`.
    fn relax(&mut self, i: usize, g: f64, parent: usize) {
        if !self.reached(i) {
            self.stamp[i] = self.generation;
            self.closed[i] = false;
        }
        self.cost[i] = g;
        self.parent[i] = parent;
    }

    /// Closes a reached cell.
    fn close(&mut self, i: usize) {
        self.closed[i] = true;
    }
}

/// Path lengths (m) from the free cell `source` to every cell at `altitude` over the same
/// 8-connected graph as [`find_path`] (Dijkstra; +inf where unreachable or blocked).
pub fn distance_field(g: &Occupancy, source: Cell, altitude: f64) -> Vec<f64> {
    let n = g.dims().0 * g.dims().1;
    let mut cost = vec![f64::INFINITY; n];
    if !g.is_free(source, altitude) {
        return cost;
    }
    let mut heap = BinaryHeap::new();
    let si = g.index(source);
    cost[si] = 0.0;
    heap.push(Entry {
        f: 0.0,
        h: 0.0,
        index: si,
    });
    while let Some(Entry { f, index, .. }) = heap.pop() {
        if f > cost[index] {
            continue;
        }
        for (nb, step) in neighbours(g, g.cell_at(index), altitude) {
            let j = g.index(nb);
            let new = f + step;
            if new < cost[j] {
                cost[j] = new;
                heap.push(Entry {
                    f: new,
                    h: 0.0,
                    index: j,
                });
            }
        }
    }
    let s = g.cell_size();
    cost.iter_mut().for_each(|c| *c *= s);
    cost
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::occupancy::OccupancyConfig;
    use mpl_physics::site::generate::generate;

    /// Searches across the wrap of the generation counter find what searches on a fresh
    /// thread find.
    #[test]
    fn searches_across_the_generation_wrap_are_unchanged() {
        let site = generate(0);
        let g = Occupancy::from_site(&site, OccupancyConfig::for_safety(1.0, 2.0));
        let pairs = [
            ([150.0, 150.0], [250.0, 250.0]),
            ([120.0, 300.0], [300.0, 120.0]),
            ([200.0, 60.0], [60.0, 200.0]),
        ];
        let fresh: Vec<_> = {
            let g = g.clone();
            std::thread::spawn(move || {
                pairs
                    .iter()
                    .map(|(a, b)| find_path(&g, *a, *b, 12.0))
                    .collect::<Vec<_>>()
            })
            .join()
            .unwrap()
        };
        let _ = find_path(&g, pairs[0].0, pairs[0].1, 12.0);
        SEARCH.with_borrow_mut(|s| s.generation = u32::MAX - 1);
        let wrapped: Vec<_> = pairs
            .iter()
            .map(|(a, b)| find_path(&g, *a, *b, 12.0))
            .collect();
        SEARCH.with_borrow(|s| assert!(s.generation < 3, "{}", s.generation));
        assert_eq!(wrapped, fresh);
        assert!(fresh.iter().filter(|p| p.is_ok()).count() >= 2, "{fresh:?}");
    }
}
