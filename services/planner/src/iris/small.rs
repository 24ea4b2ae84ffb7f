//! Stack-allocated linear algebra for dimension <= 3: the kernels of the per-obstacle steps.

/// A vector of dimension <= 3 (unused entries are zero).
pub(crate) type V3 = [f64; 3];
/// A matrix of dimension <= 3, row-major (unused entries are zero).
pub(crate) type M3 = [[f64; 3]; 3];

/// Dot product of the first `dim` entries.
pub(crate) fn dot(dim: usize, a: &V3, b: &V3) -> f64 {
    (0..dim).map(|k| a[k] * b[k]).sum()
}

/// m x (first `dim` entries).
pub(crate) fn mul(dim: usize, m: &M3, x: &V3) -> V3 {
    let mut y = [0.0; 3];
    for (j, yj) in y.iter_mut().enumerate().take(dim) {
        *yj = dot(dim, &m[j], x);
    }
    y
}

/// Solves g x = r for the leading k x k block (k <= 3) by Gaussian elimination with partial
/// pivoting; None when the block is singular relative to its size.
pub(crate) fn solve(k: usize, mut g: M3, mut r: V3) -> Option<V3> {
    let scale = (0..k)
        .flat_map(|i| (0..k).map(move |j| (i, j)))
        .map(|(i, j)| g[i][j].abs())
        .fold(0.0, f64::max);
    if scale == 0.0 {
        return None;
    }
    for col in 0..k {
        let piv = (col..k)
            .max_by(|a, b| g[*a][col].abs().total_cmp(&g[*b][col].abs()))
            .unwrap_or(col);
        if g[piv][col].abs() <= 1e-13 * scale {
            return None;
        }
        g.swap(col, piv);
        r.swap(col, piv);
        for row in col + 1..k {
            let f = g[row][col] / g[col][col];
            let pivot_row = g[col];
            for (gj, pj) in g[row][col..k].iter_mut().zip(&pivot_row[col..k]) {
                *gj -= f * pj;
            }
            r[row] -= f * r[col];
        }
    }
    let mut x = [0.0; 3];
    for row in (0..k).rev() {
        let s: f64 = (row + 1..k).map(|j| g[row][j] * x[j]).sum();
        x[row] = (r[row] - s) / g[row][row];
    }
    Some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_a_pivoting_system() {
        let g = [[0.0, 2.0, 1.0], [1.0, 1.0, 0.0], [3.0, 0.0, 1.0]];
        let x = [1.0, -2.0, 0.5];
        let r = mul(3, &g, &x);
        let s = solve(3, g, r).unwrap();
        for k in 0..3 {
            assert!((s[k] - x[k]).abs() < 1e-12);
        }
        assert!(solve(
            2,
            [[1.0, 2.0, 0.0], [2.0, 4.0, 0.0], [0.0; 3]],
            [1.0, 1.0, 0.0]
        )
        .is_none());
    }
}
