//! Newton polish of the ellipsoid step. The interior-point optimum of max log det C is only
//! accurate to about the square root of the solver's tolerance (the PSD block of the log-det
//! cone is rank deficient at the optimum), so the solution is refined on the optimality
//! conditions of the faces that touch it:
//!
//! C^-1 = sum_i λ_i (u_i a_i^T + a_i u_i^T) / 2,  u_i = C a_i / |C a_i|
//! sum_i λ_i a_i = 0,   |C a_i| + a_i . d = b_i  (i touching),   λ_i >= 0.
//!
//! The refined point is kept only when it solves these to rounding, keeps every face and is no
//! smaller; otherwise the solver's own point stands.

use nalgebra::{DMatrix, DVector};

/// Slack below which a face counts as touching the solver's ellipsoid (scaled units).
const TOUCH: f64 = 1e-5;

/// A face's normal a, ρ = |C a| and u = C a / ρ (None when C a = 0).
fn touch(c: &DMatrix<f64>, a: &[f64]) -> Option<(DVector<f64>, f64, DVector<f64>)> {
    let a = DVector::from_column_slice(a);
    let w = c * &a;
    let rho = w.norm();
    if rho == 0.0 {
        return None;
    }
    let u = w / rho;
    Some((a, rho, u))
}

struct Kkt<'a> {
    n: usize,
    rows: Vec<&'a (Vec<f64>, f64)>,
}

impl Kkt<'_> {
    fn tri(&self) -> usize {
        self.n * (self.n + 1) / 2
    }

    fn unpack(&self, x: &DVector<f64>) -> (DMatrix<f64>, DVector<f64>) {
        let n = self.n;
        let mut c = DMatrix::zeros(n, n);
        let mut at = 0;
        for k in 0..n {
            for j in 0..=k {
                c[(j, k)] = x[at];
                c[(k, j)] = x[at];
                at += 1;
            }
        }
        let d = DVector::from_fn(n, |k, _| x[self.tri() + k]);
        (c, d)
    }

    /// Writes the upper triangle of `c` and then `d` into the front of `x` (the inverse of
    /// [`Kkt::unpack`]).
    fn pack(&self, c: &DMatrix<f64>, d: &DVector<f64>, x: &mut DVector<f64>) {
        let mut at = 0;
        for k in 0..self.n {
            for j in 0..=k {
                x[at] = c[(j, k)];
                at += 1;
            }
        }
        for k in 0..self.n {
            x[self.tri() + k] = d[k];
        }
    }

    /// The residual of the optimality conditions at x = (C upper triangle, d, λ).
    fn residual(&self, x: &DVector<f64>) -> Option<DVector<f64>> {
        let n = self.n;
        let tri = self.tri();
        let (c, d) = self.unpack(x);
        let c_inv = c.clone().try_inverse()?;
        let mut grad = c_inv;
        let mut balance = DVector::zeros(n);
        let mut out = DVector::zeros(tri + n + self.rows.len());
        for (i, (a, b)) in self.rows.iter().enumerate() {
            let (a, norm, u) = touch(&c, a)?;
            let lam = x[tri + n + i];
            grad -= (&u * a.transpose() + &a * u.transpose()) * (lam / 2.0);
            balance += &a * lam;
            out[tri + n + i] = norm + a.dot(&d) - b;
        }
        self.pack(&grad, &balance, &mut out);
        Some(out)
    }

    /// The Jacobian of [`Kkt::residual`] at x, exact: with G = C^-1, w_i = C a_i, ρ_i = |w_i|
    /// and u_i = w_i / ρ_i, dG = -G E_q G, du_i = (I - u_i u_i^T) E_q a_i / ρ_i and
    /// dρ_i = u_i . E_q a_i for the symmetric basis matrix E_q of C's entry q.
    fn jacobian(&self, x: &DVector<f64>) -> Option<DMatrix<f64>> {
        let n = self.n;
        let tri = self.tri();
        let m = x.len();
        let (c, _) = self.unpack(x);
        let g = c.clone().try_inverse()?;
        let mut jac = DMatrix::zeros(m, m);
        // The entries (j, k), j <= k, of the basis matrices in packing order.
        let entries: Vec<(usize, usize)> =
            (0..n).flat_map(|k| (0..=k).map(move |j| (j, k))).collect();
        let basis_times = |q: usize, v: &DVector<f64>| {
            // E_q v for E_q = e_j e_k^T + e_k e_j^T (e_j e_j^T on the diagonal).
            let (j, k) = entries[q];
            let mut out = DVector::zeros(n);
            out[j] += v[k];
            if j != k {
                out[k] += v[j];
            }
            out
        };
        for q in 0..tri {
            let (j, k) = entries[q];
            // d(C^-1)/dC_q = -G E_q G = -(g_j g_k^T + g_k g_j^T) (halved on the diagonal).
            for (row, &(r, s)) in entries.iter().enumerate() {
                let mut v = g[(r, j)] * g[(k, s)] + g[(r, k)] * g[(j, s)];
                if j == k {
                    v /= 2.0;
                }
                jac[(row, q)] -= v;
            }
        }
        for (i, (a, _)) in self.rows.iter().enumerate() {
            let (a, rho, u) = touch(&c, a)?;
            let lam = x[tri + n + i];
            let face = tri + n + i;
            for q in 0..tri {
                let ea = basis_times(q, &a);
                let du = (&ea - &u * u.dot(&ea)) / rho;
                // Stationarity: -λ_i (du a^T + a du^T) / 2.
                for (row, &(r, s)) in entries.iter().enumerate() {
                    jac[(row, q)] -= lam * (du[r] * a[s] + a[r] * du[s]) / 2.0;
                }
                jac[(face, q)] = u.dot(&ea);
            }
            for (row, &(r, s)) in entries.iter().enumerate() {
                jac[(row, face)] = -(u[r] * a[s] + a[r] * u[s]) / 2.0;
            }
            for k in 0..n {
                jac[(tri + k, face)] = a[k];
                jac[(face, tri + k)] = a[k];
            }
        }
        Some(jac)
    }
}

/// Refines (C, d) of the scaled problem `rows` (unit a_i, offsets b_i); None when the polish
/// does not certify a better point.
pub(crate) fn polish(
    rows: &[(Vec<f64>, f64)],
    c: &DMatrix<f64>,
    d: &DVector<f64>,
) -> Option<(DMatrix<f64>, DVector<f64>)> {
    let n = d.len();
    let slack = |c: &DMatrix<f64>, d: &DVector<f64>, (a, b): &(Vec<f64>, f64)| {
        let a = DVector::from_column_slice(a);
        b - a.dot(d) - (c * &a).norm()
    };
    let touching: Vec<&(Vec<f64>, f64)> = rows.iter().filter(|r| slack(c, d, r) < TOUCH).collect();
    if touching.len() <= n {
        return None;
    }
    let kkt = Kkt { n, rows: touching };
    let tri = kkt.tri();
    let mut x = DVector::zeros(tri + n + kkt.rows.len());
    kkt.pack(c, d, &mut x);
    // λ by least squares on the stationarity rows, at the solver's (C, d).
    let c_inv = c.clone().try_inverse()?;
    let mut design = DMatrix::zeros(tri + n, kkt.rows.len());
    let mut target = DVector::zeros(tri + n);
    for (i, (a, _)) in kkt.rows.iter().enumerate() {
        let a = DVector::from_column_slice(a);
        let u = (c * &a).normalize();
        let g = (&u * a.transpose() + &a * u.transpose()) / 2.0;
        let mut at = 0;
        for k in 0..n {
            for j in 0..=k {
                design[(at, i)] = g[(j, k)];
                at += 1;
            }
        }
        for k in 0..n {
            design[(tri + k, i)] = a[k];
        }
    }
    let mut at = 0;
    for k in 0..n {
        for j in 0..=k {
            target[at] = c_inv[(j, k)];
            at += 1;
        }
    }
    let lam = design.svd(true, true).solve(&target, 1e-12).ok()?;
    for i in 0..kkt.rows.len() {
        x[tri + n + i] = lam[i];
    }
    let mut res = kkt.residual(&x)?;
    for _ in 0..8 {
        if res.norm() < 1e-13 {
            break;
        }
        let jac = kkt.jacobian(&x)?;
        let step = jac.svd(true, true).solve(&res, 1e-12).ok()?;
        let next = &x - step;
        let next_res = kkt.residual(&next)?;
        if next_res.norm() >= res.norm() {
            break;
        }
        x = next;
        res = next_res;
    }
    if res.norm() > 1e-10 || (0..kkt.rows.len()).any(|i| x[tri + n + i] < -1e-9) {
        return None;
    }
    let (pc, pd) = kkt.unpack(&x);
    let cholesky_ok = pc.clone().cholesky().is_some();
    let feasible = rows.iter().all(|r| slack(&pc, &pd, r) >= -1e-12);
    let no_smaller = pc.determinant() >= c.determinant() * (1.0 - 1e-9);
    (cholesky_ok && feasible && no_smaller).then_some((pc, pd))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Jacobian of the residual by central differences (the oracle of the exact one).
    fn jacobian_by_differences(kkt: &Kkt, x: &DVector<f64>) -> DMatrix<f64> {
        let m = x.len();
        let mut jac = DMatrix::zeros(m, m);
        for col in 0..m {
            let h = 1e-6 * (1.0 + x[col].abs());
            let (mut hi, mut lo) = (x.clone(), x.clone());
            hi[col] += h;
            lo[col] -= h;
            let diff = (kkt.residual(&hi).unwrap() - kkt.residual(&lo).unwrap()) / (2.0 * h);
            jac.set_column(col, &diff);
        }
        jac
    }

    /// The exact Jacobian equals central differences of the residual at off-optimum points in
    /// 2-D and 3-D.
    #[test]
    fn the_jacobian_is_that_of_the_residual() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for n in [2usize, 3] {
            for _ in 0..20 {
                let rows: Vec<(Vec<f64>, f64)> = (0..n + 3)
                    .map(|_| {
                        let a: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
                        let norm = a.iter().map(|v| v * v).sum::<f64>().sqrt();
                        (
                            a.iter().map(|v| v / norm).collect(),
                            rng.random_range(0.5..2.0),
                        )
                    })
                    .collect();
                let kkt = Kkt {
                    n,
                    rows: rows.iter().collect(),
                };
                let tri = kkt.tri();
                // C = diagonal dominant symmetric, d and λ random.
                let mut c = DMatrix::from_fn(n, n, |_, _| rng.random_range(-0.1..0.1));
                c = (&c + c.transpose()) / 2.0 + DMatrix::identity(n, n) * 0.8;
                let d = DVector::from_fn(n, |_, _| rng.random_range(-0.2..0.2));
                let mut x = DVector::zeros(tri + n + rows.len());
                kkt.pack(&c, &d, &mut x);
                for i in 0..rows.len() {
                    x[tri + n + i] = rng.random_range(0.1..2.0);
                }
                let exact = kkt.jacobian(&x).unwrap();
                let fd = jacobian_by_differences(&kkt, &x);
                let err = (&exact - &fd).abs().max();
                assert!(
                    err < 1e-7,
                    "n = {n}: exact and differenced Jacobians differ by {err}"
                );
            }
        }
    }

    /// A rotated 2 x 0.5 rectangle: a perturbed solver point is polished to the exact MVIE
    /// C = R diag(2, 0.5) R^T, d = 0.
    #[test]
    fn a_perturbed_box_ellipsoid_is_polished_to_rounding() {
        let (s, c) = 0.7f64.sin_cos();
        let r = DMatrix::from_row_slice(2, 2, &[c, -s, s, c]);
        let half = [2.0, 0.5];
        let mut rows = Vec::new();
        for (k, h) in half.iter().enumerate() {
            for sign in [1.0, -1.0] {
                let a = r.column(k) * sign;
                rows.push((vec![a[0], a[1]], *h));
            }
        }
        let exact = &r * DMatrix::from_diagonal(&DVector::from_vec(half.to_vec())) * r.transpose();
        let rough = &exact * (1.0 - 3e-6) + DMatrix::from_row_slice(2, 2, &[0.0, 1e-6, 1e-6, 0.0]);
        let (pc, pd) = polish(&rows, &rough, &DVector::from_vec(vec![1e-7, -1e-7])).unwrap();
        assert!((&pc - &exact).abs().max() < 1e-10, "{pc}");
        assert!(pd.norm() < 1e-10);
        // A point that is not near the optimum is not certified.
        assert!(polish(&rows, &(&exact * 0.5), &DVector::zeros(2)).is_none());
    }
}
