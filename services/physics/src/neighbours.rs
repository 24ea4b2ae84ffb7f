//! A uniform grid over the robots' horizontal positions, rebuilt every tick (counting sort,
//! buffers reused): nearest neighbour and close pairs in time linear in N for a team of
//! roughly uniform density.

/// The robots' horizontal positions bucketed into square cells of about one robot each.
#[derive(Debug, Clone, Default)]
pub struct NeighbourGrid {
    pos: Vec<[f64; 2]>,
    cell: f64,
    origin: [f64; 2],
    cols: usize,
    rows: usize,
    starts: Vec<u32>,
    order: Vec<u32>,
    keys: Vec<u32>,
    fill: Vec<u32>,
}

impl NeighbourGrid {
    /// An empty grid.
    pub fn new() -> Self {
        Self::default()
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    /// True with no points.
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// Re-buckets the points `pts` (reusing every buffer).
    pub fn rebuild(&mut self, pts: impl Iterator<Item = [f64; 2]>) {
        self.pos.clear();
        self.pos.extend(pts);
        let n = self.pos.len();
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in &self.pos {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        if n == 0 {
            lo = [0.0; 2];
            hi = [0.0; 2];
        }
        let (w, h) = (hi[0] - lo[0], hi[1] - lo[1]);
        // About one point per cell.
        self.cell = ((w * h / n.max(1) as f64).sqrt())
            .max(w.max(h) / n.max(1) as f64)
            .max(1e-3);
        self.origin = lo;
        self.cols = (w / self.cell).floor() as usize + 1;
        self.rows = (h / self.cell).floor() as usize + 1;
        let cells = self.cols * self.rows;
        self.keys.clear();
        for p in &self.pos {
            let (c, r) = (
                ((p[0] - lo[0]) / self.cell) as usize,
                ((p[1] - lo[1]) / self.cell) as usize,
            );
            self.keys
                .push((r.min(self.rows - 1) * self.cols + c.min(self.cols - 1)) as u32);
        }
        self.starts.clear();
        self.starts.resize(cells + 1, 0);
        for k in &self.keys {
            self.starts[*k as usize + 1] += 1;
        }
        for i in 0..cells {
            self.starts[i + 1] += self.starts[i];
        }
        self.order.clear();
        self.order.resize(n, 0);
        self.fill.clear();
        self.fill.extend_from_slice(&self.starts[..cells]);
        for (i, k) in self.keys.iter().enumerate() {
            self.order[self.fill[*k as usize] as usize] = i as u32;
            self.fill[*k as usize] += 1;
        }
    }

    fn cell_members(&self, c: usize, r: usize) -> &[u32] {
        let i = r * self.cols + c;
        &self.order[self.starts[i] as usize..self.starts[i + 1] as usize]
    }

    /// Calls `f(j)` for every point in the Chebyshev ring `ring` of cells around the cell of
    /// point `i`.
    fn ring(&self, i: usize, ring: usize, mut f: impl FnMut(usize)) {
        let k = self.keys[i] as usize;
        let (c0, r0) = ((k % self.cols) as isize, (k / self.cols) as isize);
        let g = ring as isize;
        for r in (r0 - g)..=(r0 + g) {
            if r < 0 || r >= self.rows as isize {
                continue;
            }
            let edge = r == r0 - g || r == r0 + g;
            let step = if edge { 1 } else { (2 * g).max(1) };
            let mut c = c0 - g;
            while c <= c0 + g {
                if c >= 0 && c < self.cols as isize {
                    for &j in self.cell_members(c as usize, r as usize) {
                        f(j as usize);
                    }
                }
                c += step;
            }
        }
    }

    /// Horizontal distance between points `i` and `j`, m.
    pub fn distance(&self, i: usize, j: usize) -> f64 {
        (self.pos[i][0] - self.pos[j][0]).hypot(self.pos[i][1] - self.pos[j][1])
    }

    /// The nearest other point to point `i` and its horizontal distance (None for one point).
    pub fn nearest(&self, i: usize) -> Option<(usize, f64)> {
        let mut best: Option<(usize, f64)> = None;
        for ring in 0..=self.cols.max(self.rows) {
            self.ring(i, ring, |j| {
                if j != i {
                    let d = self.distance(i, j);
                    if best.is_none_or(|(bj, bd)| d < bd || (d == bd && j < bj)) {
                        best = Some((j, d));
                    }
                }
            });
            // Points beyond this ring are at least ring * cell away.
            if best.is_some_and(|(_, d)| d <= ring as f64 * self.cell) {
                break;
            }
        }
        best
    }

    /// Mean over points of the horizontal distance to the nearest other point (0 for fewer
    /// than two points).
    pub fn mean_nearest(&self) -> f64 {
        if self.len() < 2 {
            return 0.0;
        }
        let sum: f64 = (0..self.len())
            .map(|i| self.nearest(i).map_or(0.0, |(_, d)| d))
            .sum();
        sum / self.len() as f64
    }

    /// Calls `f(i, j)` once for every pair i < j whose horizontal distance is below `r`.
    pub fn pairs_within(&self, r: f64, mut f: impl FnMut(usize, usize)) {
        let rings = (r / self.cell).ceil() as usize;
        for i in 0..self.len() {
            for ring in 0..=rings {
                self.ring(i, ring, |j| {
                    if j > i && self.distance(i, j) < r {
                        f(i, j);
                    }
                });
            }
        }
    }
}

/// Mean horizontal nearest-neighbour distance checking every pair (the O(N²) reference).
pub fn mean_nearest_brute(pts: &[[f64; 2]]) -> f64 {
    if pts.len() < 2 {
        return 0.0;
    }
    let mut sum = 0.0;
    for (i, a) in pts.iter().enumerate() {
        let mut best = f64::INFINITY;
        for (j, b) in pts.iter().enumerate() {
            if i != j {
                best = best.min((a[0] - b[0]).hypot(a[1] - b[1]));
            }
        }
        sum += best;
    }
    sum / pts.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn grid_equals_brute_force_on_random_teams() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let mut g = NeighbourGrid::new();
        for case in 0..200 {
            let n = rng.random_range(1..300);
            let spread = rng.random_range(0.5..200.0);
            let mut pts: Vec<[f64; 2]> = (0..n)
                .map(|_| [rng.random_range(0.0..spread), rng.random_range(0.0..spread)])
                .collect();
            if case % 7 == 0 {
                // A far straggler and a line: uneven density.
                pts.push([spread * 50.0, -3.0]);
                pts.extend((0..10).map(|k| [k as f64, 0.0]));
            }
            g.rebuild(pts.iter().copied());
            let brute = mean_nearest_brute(&pts);
            assert!((g.mean_nearest() - brute).abs() < 1e-9, "case {case}");
            let r = rng.random_range(0.1..5.0);
            let mut fast = Vec::new();
            g.pairs_within(r, |i, j| fast.push((i, j)));
            fast.sort();
            let mut slow = Vec::new();
            for i in 0..pts.len() {
                for j in (i + 1)..pts.len() {
                    if g.distance(i, j) < r {
                        slow.push((i, j));
                    }
                }
            }
            assert_eq!(fast, slow, "case {case}");
        }
    }
}
