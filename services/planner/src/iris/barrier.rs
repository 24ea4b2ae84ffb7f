//! The ellipsoid step by a primal barrier method: the same program as the conic one in
//! [`super::mvie`], max log det C s.t. |C a_i| + a_i . d <= s_i, solved by Newton's method on
//!
//! F_t(C, d) = -log det C - (1/t) sum_i log((s_i - a_i . d)^2 - |C a_i|^2)
//!
//! (the second-order cone's own barrier per face, parameter 2) along the central path, t
//! growing by [`GROWTH`] until the duality bound 2m / t is below [`GAP`]. The unknowns are the
//! n (n + 1) / 2 entries of C's upper triangle and d: at most 9, so a step is a 9 x 9
//! Cholesky solve. For the IRIS polytopes (10 to 20 faces in 3-D) this takes a tenth of the
//! time of clarabel's interior-point run on the conic form, which stays the reference (the
//! tests compare the two) and the fallback when this one does not converge.

use nalgebra::{DMatrix, DVector, SMatrix, SVector};

use super::mvie::c_index;

/// Upper bound on the optimality gap in log det C at which the path is left (2m / t).
const GAP: f64 = 1e-10;
/// Factor by which t grows between centring steps.
const GROWTH: f64 = 20.0;
/// Newton decrement λ²/2 (of F_t, in units of log det C) below which a point counts as
/// centred.
const CENTRED: f64 = 1e-12;
/// Newton steps allowed in all before giving up (the conic solver then runs instead).
const MAX_STEPS: usize = 200;

/// The problem in dimension N with P = N (N + 1) / 2 + N unknowns, in the scaled frame: unit
/// rows a_i with slacks s_i > 0 at d = 0.
struct Faces<const N: usize, const P: usize> {
    rows: Vec<(SVector<f64, N>, f64)>,
}

impl<const N: usize, const P: usize> Faces<N, P> {
    const TRI: usize = N * (N + 1) / 2;

    fn new(rows: &[(Vec<f64>, f64)]) -> Self {
        Self {
            rows: rows
                .iter()
                .map(|(a, s)| (SVector::from_column_slice(a), *s))
                .collect(),
        }
    }

    fn unpack(x: &SVector<f64, P>) -> (SMatrix<f64, N, N>, SVector<f64, N>) {
        let c = SMatrix::from_fn(|j, k| x[c_index(j, k)]);
        let d = SVector::from_fn(|k, _| x[Self::TRI + k]);
        (c, d)
    }

    /// F_t at x (the barrier weighted by 1/t, so that F stays of order one), or None outside
    /// the domain (C not positive definite, a face crossed).
    fn value(&self, t: f64, x: &SVector<f64, P>) -> Option<f64> {
        let (c, d) = Self::unpack(x);
        let chol = c.cholesky()?;
        let logdet = 2.0
            * chol
                .l_dirty()
                .diagonal()
                .iter()
                .map(|v| v.ln())
                .sum::<f64>();
        let mut barrier = 0.0;
        for (a, s) in &self.rows {
            let u = s - a.dot(&d);
            let g = u * u - (c * a).norm_squared();
            if u <= 0.0 || g <= 0.0 || !g.is_finite() {
                return None;
            }
            barrier -= g.ln();
        }
        Some(-logdet + barrier / t)
    }

    /// Gradient and Hessian of F_t at x (inside the domain).
    fn derivatives(
        &self,
        t: f64,
        x: &SVector<f64, P>,
    ) -> Option<(SVector<f64, P>, SMatrix<f64, P, P>)> {
        let (c, d) = Self::unpack(x);
        let g_inv = c.cholesky()?.inverse();
        let mut grad = SVector::<f64, P>::zeros();
        let mut hess = SMatrix::<f64, P, P>::zeros();
        // -log det C: gradient -tr(C^-1 E_q), Hessian tr(C^-1 E_q C^-1 E_r), where E_q is
        // e_j e_k^T + e_k e_j^T (or e_j e_j^T on the diagonal) and
        // tr(G e_a e_b^T G e_c e_d^T) = G_da G_bc.
        for k in 0..N {
            for j in 0..=k {
                let q = c_index(j, k);
                grad[q] = if j == k {
                    -g_inv[(j, j)]
                } else {
                    -2.0 * g_inv[(j, k)]
                };
                for l in 0..N {
                    for i in 0..=l {
                        let r = c_index(i, l);
                        if r > q {
                            continue;
                        }
                        let h = match (j == k, i == l) {
                            (true, true) => g_inv[(j, i)] * g_inv[(j, i)],
                            (true, false) => 2.0 * g_inv[(j, i)] * g_inv[(j, l)],
                            (false, true) => 2.0 * g_inv[(i, j)] * g_inv[(i, k)],
                            (false, false) => {
                                2.0 * (g_inv[(k, i)] * g_inv[(j, l)]
                                    + g_inv[(k, l)] * g_inv[(j, i)])
                            }
                        };
                        hess[(q, r)] = h;
                    }
                }
            }
        }
        // Each face: u = s - a.d and w = C a, barrier -log(u^2 - |w|^2) / t. With z = (u, w),
        // Q = diag(1, -1, ..., -1) and J = dz/dx: gradient -2 J^T Q z / g, Hessian
        // 4 (J^T Q z)(J^T Q z)^T / g^2 - 2 J^T Q J / g. J is sparse: du/dd_k = -a_k and
        // dw_j/dC_jk = a_k, so J^T Q z and J^T Q J are formed entry by entry.
        let tri = Self::TRI;
        for (a, s) in &self.rows {
            let w = c * a;
            let u = s - a.dot(&d);
            let g = u * u - w.norm_squared();
            if u <= 0.0 || g <= 0.0 {
                return None;
            }
            let mut v = SVector::<f64, P>::zeros();
            for k in 0..N {
                v[tri + k] = -a[k] * u;
                for j in 0..N {
                    v[c_index(j, k)] -= a[k] * w[j];
                }
            }
            let outer = 4.0 / (g * g * t);
            let inner = 2.0 / (g * t);
            grad -= v * inner;
            for q in 0..P {
                for r in 0..=q {
                    hess[(q, r)] += outer * v[q] * v[r];
                }
            }
            // -(2 / g t) (ju ju^T - jw^T jw): the d block a a^T, the C block sum over rows j.
            for k in 0..N {
                for l in 0..=k {
                    hess[(tri + k, tri + l)] -= inner * a[k] * a[l];
                }
            }
            for j in 0..N {
                for k in 0..N {
                    let q = c_index(j, k);
                    for l in 0..N {
                        let r = c_index(j, l);
                        if r <= q {
                            hess[(q, r)] += inner * a[k] * a[l];
                        }
                    }
                }
            }
        }
        hess.fill_upper_triangle_with_lower_triangle();
        Some((grad, hess))
    }

    /// Follows the central path from the ball of half the smallest slack about the origin.
    fn solve(&self) -> Option<(SMatrix<f64, N, N>, SVector<f64, N>)> {
        let r = 0.5
            * self
                .rows
                .iter()
                .map(|(_, s)| *s)
                .fold(f64::INFINITY, f64::min);
        let mut x = SVector::<f64, P>::zeros();
        for j in 0..N {
            x[c_index(j, j)] = r;
        }
        let m = self.rows.len() as f64;
        let mut t = 1.0;
        let mut steps = 0;
        loop {
            // Centre for this t (F_t at x, once known, is kept for the line search).
            let mut f_x = None;
            loop {
                let (grad, hess) = self.derivatives(t, &x)?;
                let step = hess.cholesky()?.solve(&(-grad));
                let decrement = -grad.dot(&step);
                if !decrement.is_finite() {
                    return None;
                }
                if decrement / 2.0 <= CENTRED {
                    break;
                }
                steps += 1;
                if steps > MAX_STEPS {
                    return None;
                }
                // Backtracking: stay inside, then ask for an Armijo decrease.
                let f0 = match f_x {
                    Some(f) => f,
                    None => self.value(t, &x)?,
                };
                let mut alpha = 1.0;
                loop {
                    let next = x + step * alpha;
                    if let Some(f) = self.value(t, &next) {
                        if f <= f0 - 0.25 * alpha * decrement {
                            x = next;
                            f_x = Some(f);
                            break;
                        }
                    }
                    alpha *= 0.5;
                    if alpha < 1e-12 {
                        return None;
                    }
                }
            }
            if 2.0 * m / t <= GAP {
                break;
            }
            t *= GROWTH;
        }
        Some(Self::unpack(&x))
    }
}

/// The MVIE (C, d) of the scaled rows (unit a_i of dimension `n` <= 3, slacks s_i > 0 at the
/// origin) by the barrier method; None when it does not converge within [`MAX_STEPS`]
/// Newton steps (or n > 3).
pub(crate) fn solve(n: usize, rows: &[(Vec<f64>, f64)]) -> Option<(DMatrix<f64>, DVector<f64>)> {
    if rows.is_empty()
        || rows
            .iter()
            .any(|(a, s)| a.len() != n || s.is_nan() || *s <= 0.0)
    {
        return None;
    }
    fn dynamic<const N: usize, const P: usize>(
        rows: &[(Vec<f64>, f64)],
    ) -> Option<(DMatrix<f64>, DVector<f64>)> {
        let (c, d) = Faces::<N, P>::new(rows).solve()?;
        Some((
            DMatrix::from_column_slice(N, N, c.as_slice()),
            DVector::from_column_slice(d.as_slice()),
        ))
    }
    match n {
        1 => dynamic::<1, 2>(rows),
        2 => dynamic::<2, 5>(rows),
        3 => dynamic::<3, 9>(rows),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The rows of the box |x_k| <= h_k (unit normals, slacks h_k at the origin).
    fn box_rows(half: &[f64]) -> Vec<(Vec<f64>, f64)> {
        let n = half.len();
        let mut rows = Vec::new();
        for (k, h) in half.iter().enumerate() {
            for sign in [1.0, -1.0] {
                let mut a = vec![0.0; n];
                a[k] = sign;
                rows.push((a, *h));
            }
        }
        rows
    }

    #[test]
    fn the_mvie_of_a_box_is_its_half_extents() {
        let (c, d) = solve(3, &box_rows(&[2.0, 0.5, 1.0])).unwrap();
        let want = DMatrix::from_diagonal(&DVector::from_vec(vec![2.0, 0.5, 1.0]));
        assert!((&c - &want).abs().max() < 1e-4, "{c}");
        assert!(d.norm() < 1e-4, "{d}");
    }

    #[test]
    fn an_off_centre_triangle_holds_its_steiner_inellipse() {
        // Triangle (0,0), (4,0), (0,3) shifted so the origin (1,1) is inside: its MVIE is the
        // Steiner inellipse, centred at the centroid (4/3, 1) and of area pi/(3 sqrt 3) x the
        // triangle's (det C = 6 / (3 sqrt 3)).
        let raw = [([0.0, -1.0], 0.0), ([-1.0, 0.0], 0.0), ([3.0, 4.0], 12.0)];
        let origin = [1.0, 1.0];
        let rows: Vec<(Vec<f64>, f64)> = raw
            .iter()
            .map(|(a, b): &([f64; 2], f64)| {
                let norm = (a[0] * a[0] + a[1] * a[1]).sqrt();
                let slack = (b - a[0] * origin[0] - a[1] * origin[1]) / norm;
                (vec![a[0] / norm, a[1] / norm], slack)
            })
            .collect();
        let (c, d) = solve(2, &rows).unwrap();
        assert!((d[0] + origin[0] - 4.0 / 3.0).abs() < 1e-4, "{d}");
        assert!((d[1] + origin[1] - 1.0).abs() < 1e-4, "{d}");
        let want = 6.0 / (3.0 * 3f64.sqrt());
        assert!(
            (c.determinant() - want).abs() < 1e-4 * want,
            "{}",
            c.determinant()
        );
    }

    /// The gradient and Hessian against central differences of F_t and of the gradient, in
    /// 2-D and 3-D at points off the central path.
    #[test]
    fn the_derivatives_are_those_of_the_barrier() {
        fn check<const N: usize, const P: usize>(rows: &[(Vec<f64>, f64)], x: SVector<f64, P>) {
            let faces = Faces::<N, P>::new(rows);
            let t = 3.7;
            let (grad, hess) = faces.derivatives(t, &x).expect("x is inside");
            let h = 1e-6;
            for q in 0..P {
                let mut up = x;
                let mut down = x;
                up[q] += h;
                down[q] -= h;
                let fd =
                    (faces.value(t, &up).unwrap() - faces.value(t, &down).unwrap()) / (2.0 * h);
                assert!(
                    (fd - grad[q]).abs() < 1e-6 * (1.0 + fd.abs()),
                    "grad[{q}]: {} vs {fd}",
                    grad[q]
                );
                let (g_up, _) = faces.derivatives(t, &up).unwrap();
                let (g_down, _) = faces.derivatives(t, &down).unwrap();
                for r in 0..P {
                    let fd = (g_up[r] - g_down[r]) / (2.0 * h);
                    let got = hess[(r, q)];
                    assert!(
                        (fd - got).abs() < 1e-5 * (1.0 + fd.abs()),
                        "hess[{r},{q}]: {got} vs {fd}"
                    );
                }
            }
        }
        let s3 = 3f64.sqrt();
        let tetra = [
            (vec![0.0, 0.0, -1.0], 1.0),
            (vec![2.0 * 2f64.sqrt() / 3.0, 0.0, 1.0 / 3.0], 1.2),
            (vec![-2f64.sqrt() / 3.0, 2f64.sqrt() / s3, 1.0 / 3.0], 0.9),
            (vec![-2f64.sqrt() / 3.0, -2f64.sqrt() / s3, 1.0 / 3.0], 1.1),
        ];
        // C = [[0.3, 0.05, -0.02], [0.05, 0.25, 0.04], [-0.02, 0.04, 0.2]], d = (0.05, -0.03, 0.02).
        let x3 = SVector::<f64, 9>::from_column_slice(&[
            0.3, 0.05, 0.25, -0.02, 0.04, 0.2, 0.05, -0.03, 0.02,
        ]);
        check::<3, 9>(&tetra, x3);
        let square = box_rows(&[1.0, 0.7]);
        let x2 = SVector::<f64, 5>::from_column_slice(&[0.4, 0.1, 0.3, 0.1, -0.05]);
        check::<2, 5>(&square, x2);
    }

    #[test]
    fn rows_without_an_interior_at_the_origin_are_refused() {
        assert!(solve(2, &[(vec![1.0, 0.0], 0.0)]).is_none());
        assert!(solve(2, &[]).is_none());
    }
}
