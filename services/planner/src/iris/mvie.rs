//! The ellipsoid step: the maximum-volume ellipsoid {C u + d : |u| <= 1} inscribed in
//! {x : A x <= b}, as one conic program for clarabel:
//!
//! max sum_i t_i  s.t.  |C a_i| + a_i . d <= b_i           (a second-order cone per face)
//!                      [C Z; Z^T diag(Z)] is PSD, Z lower triangular   (a PSD cone)
//!                      t_i <= log Z_ii                     (an exponential cone each)
//!
//! whose optimum has sum_i log Z_ii = log det C. The polytope is first shifted to a point
//! inside it and scaled so that the unknowns are of order one. The program is first solved by
//! a barrier method on the same objective and faces ([`super::barrier`], much faster on these
//! small problems); clarabel solves it when that method does not converge. Either optimum is
//! refined by a Newton polish on the optimality conditions ([`super::polish`]).

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::{DMatrix, DVector};

use super::barrier;
use super::polish::polish;
use super::region::Ellipsoid;
use super::IrisError;

/// Clarabel's gap and feasibility tolerances (its defaults). Its C is then good to ~1e-5
/// (tighter tolerances cost 2-3x the iterations and often end `AlmostSolved`); the Newton
/// polish ([`polish`]) takes it to rounding.
const TOL: f64 = 1e-8;

/// The maximum-volume ellipsoid inscribed in {x : A x <= b} (bounded, with an interior).
pub fn max_volume_ellipsoid(a: &DMatrix<f64>, b: &DVector<f64>) -> Result<Ellipsoid, IrisError> {
    check_shape(a, b)?;
    let center = chebyshev_center(a, b)?;
    mvie_from(a, b, &center)
}

fn check_shape(a: &DMatrix<f64>, b: &DVector<f64>) -> Result<(), IrisError> {
    if a.nrows() != b.len() || a.ncols() == 0 {
        return Err(IrisError::Invalid {
            field: "A, b".into(),
            problem: format!(
                "A is {}x{} and b has {} entries; allowed: A faces x dim (dim >= 1), b one entry per face",
                a.nrows(),
                a.ncols(),
                b.len()
            ),
        });
    }
    if a.iter().chain(b.iter()).any(|v| !v.is_finite()) {
        return Err(IrisError::Invalid {
            field: "A, b".into(),
            problem: "a number is not finite".into(),
        });
    }
    Ok(())
}

fn solve_conic(
    p: &CscMatrix<f64>,
    q: &[f64],
    g: &CscMatrix<f64>,
    h: &[f64],
    cones: &[SupportedConeT<f64>],
    what: &'static str,
) -> Result<Vec<f64>, IrisError> {
    let settings = DefaultSettings {
        verbose: false,
        tol_gap_abs: TOL,
        tol_gap_rel: TOL,
        tol_feas: TOL,
        ..Default::default()
    };
    let mut solver =
        DefaultSolver::new(p, q, g, h, cones, settings).map_err(|e| IrisError::Solver {
            step: what,
            status: format!("{e:?}"),
        })?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => Ok(solver.solution.x.clone()),
        other => Err(IrisError::Solver {
            step: what,
            status: format!("{other:?}"),
        }),
    }
}

/// The centre of the largest ball inside {A x <= b} (an LP); an error when the polytope is
/// empty, flat or unbounded.
pub(crate) fn chebyshev_center(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
) -> Result<DVector<f64>, IrisError> {
    let (m, n) = a.shape();
    // Variables (x, r): min -r s.t. a_i x + |a_i| r <= b_i.
    let (mut ri, mut ci, mut vi) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..m {
        for k in 0..n {
            if a[(i, k)] != 0.0 {
                ri.push(i);
                ci.push(k);
                vi.push(a[(i, k)]);
            }
        }
        ri.push(i);
        ci.push(n);
        vi.push(a.row(i).norm());
    }
    let g = CscMatrix::new_from_triplets(m, n + 1, ri, ci, vi);
    let p = CscMatrix::zeros((n + 1, n + 1));
    let mut q = vec![0.0; n + 1];
    q[n] = -1.0;
    let x = solve_conic(
        &p,
        &q,
        &g,
        b.as_slice(),
        &[SupportedConeT::NonnegativeConeT(m)],
        "Chebyshev centre",
    )?;
    if x[n] <= 0.0 {
        return Err(IrisError::Solver {
            step: "Chebyshev centre",
            status: format!("the polytope has no interior (inscribed radius {})", x[n]),
        });
    }
    Ok(DVector::from_column_slice(&x[..n]))
}

/// The MVIE, with the problem shifted to `center` (a point inside the polytope) and scaled.
pub(crate) fn mvie_from(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    center: &DVector<f64>,
) -> Result<Ellipsoid, IrisError> {
    let n = a.ncols();
    let mut center = center.clone();
    let mut rows = unit_rows(a, b, &center)?;
    if rows.iter().any(|(_, s)| *s <= 0.0) {
        // The point is not strictly inside: start from the Chebyshev centre instead.
        center = chebyshev_center(a, b)?;
        rows = unit_rows(a, b, &center)?;
        if rows.iter().any(|(_, s)| *s <= 0.0) {
            return Err(IrisError::Solver {
                step: "ellipsoid",
                status: "the polytope has no interior point".into(),
            });
        }
    }
    // Scale: the geometric mean of the slacks.
    let scale = (rows.iter().map(|(_, s)| s.ln()).sum::<f64>() / rows.len().max(1) as f64).exp();
    let scaled: Vec<(Vec<f64>, f64)> = rows.iter().map(|(a, s)| (a.clone(), s / scale)).collect();
    // The barrier method first (a tenth of the time); the conic program when it gives up.
    let (mut cmat, mut dvec) = match barrier::solve(n, &scaled) {
        Some(found) => found,
        None => {
            let (c, d, _) = solve_scaled(n, &rows, scale)?;
            (c, d)
        }
    };
    if let Some((pc, pd)) = polish(&scaled, &cmat, &dvec) {
        cmat = pc;
        dvec = pd;
    }
    Ok(Ellipsoid {
        c: cmat * scale,
        d: center + dvec * scale,
    })
}

/// The rows a_i / |a_i| with their slacks (b_i - a_i . center) / |a_i| (zero rows dropped
/// when they hold, an error when they do not).
fn unit_rows(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    center: &DVector<f64>,
) -> Result<Vec<(Vec<f64>, f64)>, IrisError> {
    let (m, n) = a.shape();
    let mut rows = Vec::with_capacity(m);
    for i in 0..m {
        let norm = a.row(i).norm();
        let slack = b[i] - (0..n).map(|k| a[(i, k)] * center[k]).sum::<f64>();
        if norm == 0.0 {
            if slack < 0.0 {
                return Err(IrisError::Solver {
                    step: "ellipsoid",
                    status: format!("row {i} reads 0 <= {} (empty polytope)", b[i]),
                });
            }
            continue;
        }
        rows.push(((0..n).map(|k| a[(i, k)] / norm).collect(), slack / norm));
    }
    Ok(rows)
}

/// Index of the symmetric variable C_jk (j <= k or not) in the upper triangle, column by
/// column (the packing of the conic program and of the barrier method).
pub(super) fn c_index(j: usize, k: usize) -> usize {
    let (lo, hi) = if j <= k { (j, k) } else { (k, j) };
    // Upper triangle, column by column: column hi holds rows 0..=hi.
    hi * (hi + 1) / 2 + lo
}

/// Solves the scaled MVIE: rows a_i . x' <= s_i / scale; returns C', d' and sum t_i.
fn solve_scaled(
    n: usize,
    rows: &[(Vec<f64>, f64)],
    scale: f64,
) -> Result<(DMatrix<f64>, DVector<f64>, f64), IrisError> {
    let tri = n * (n + 1) / 2;
    let c0 = 0;
    let d0 = tri;
    let z0 = tri + n;
    let t0 = 2 * tri + n;
    let nvar = 2 * tri + 2 * n;
    // Z_jk (j >= k), column by column of the lower triangle.
    let z_index = |j: usize, k: usize| -> usize {
        // Offsets of column k in the lower triangle: sum_{q<k} (n - q).
        let col_start: usize = (0..k).map(|q| n - q).sum();
        z0 + col_start + (j - k)
    };
    let (mut ri, mut ci, mut vi) = (Vec::new(), Vec::new(), Vec::new());
    let mut h = Vec::new();
    let mut cones = Vec::new();
    let mut row = 0;
    for (a, s) in rows {
        // s0 = b' - a . d
        for (k, ak) in a.iter().enumerate() {
            ri.push(row);
            ci.push(d0 + k);
            vi.push(*ak);
        }
        h.push(s / scale);
        // s_{1+j} = (C a)_j
        for j in 0..n {
            for (k, ak) in a.iter().enumerate() {
                ri.push(row + 1 + j);
                ci.push(c0 + c_index(j, k));
                vi.push(-ak);
            }
            h.push(0.0);
        }
        row += n + 1;
        cones.push(SupportedConeT::SecondOrderConeT(n + 1));
    }
    // PSD: M = [C Z; Z^T diag(Z)], upper triangle column by column, off-diagonal * sqrt(2).
    let big = 2 * n;
    for qcol in 0..big {
        for prow in 0..=qcol {
            let w = if prow == qcol {
                1.0
            } else {
                std::f64::consts::SQRT_2
            };
            let var = if qcol < n {
                Some(c0 + c_index(prow, qcol))
            } else if prow < n {
                let k = qcol - n;
                (prow >= k).then(|| z_index(prow, k))
            } else if prow == qcol {
                Some(z_index(prow - n, prow - n))
            } else {
                None
            };
            if let Some(var) = var {
                ri.push(row);
                ci.push(var);
                vi.push(-w);
            }
            h.push(0.0);
            row += 1;
        }
    }
    cones.push(SupportedConeT::PSDTriangleConeT(big));
    // Exponential cones (t_i, 1, Z_ii).
    for i in 0..n {
        ri.push(row);
        ci.push(t0 + i);
        vi.push(-1.0);
        ri.push(row + 2);
        ci.push(z_index(i, i));
        vi.push(-1.0);
        h.extend_from_slice(&[0.0, 1.0, 0.0]);
        row += 3;
        cones.push(SupportedConeT::ExponentialConeT());
    }
    let g = CscMatrix::new_from_triplets(row, nvar, ri, ci, vi);
    let p = CscMatrix::zeros((nvar, nvar));
    let mut q = vec![0.0; nvar];
    for qi in q.iter_mut().skip(t0).take(n) {
        *qi = -1.0;
    }
    let x = solve_conic(&p, &q, &g, &h, &cones, "ellipsoid")?;
    let cmat = DMatrix::from_fn(n, n, |j, k| x[c0 + c_index(j, k)]);
    let dvec = DVector::from_fn(n, |k, _| x[d0 + k]);
    let logdet = x[t0..t0 + n].iter().sum();
    Ok((cmat, dvec, logdet))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A random polytope about the origin in dimension `n`: `m` unit rows with slacks in
    /// [0.2, 3] (bounded: the rows include +-e_k), shifted into the form the solvers take.
    fn random_rows(n: usize, m: usize, seed: u64) -> Vec<(Vec<f64>, f64)> {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut rows = Vec::new();
        for k in 0..n {
            for sign in [1.0, -1.0] {
                let mut a = vec![0.0; n];
                a[k] = sign;
                rows.push((a, rng.random_range(0.5..3.0)));
            }
        }
        while rows.len() < m {
            let a: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
            let norm = a.iter().map(|v| v * v).sum::<f64>().sqrt();
            if norm < 0.1 {
                continue;
            }
            rows.push((
                a.iter().map(|v| v / norm).collect(),
                rng.random_range(0.2..3.0),
            ));
        }
        rows
    }

    /// The barrier method against clarabel on the conic form, the independent oracle: on 60
    /// random polytopes in 2-D and 3-D both reach the same log det C (to 1e-6) and, polished,
    /// the same ellipsoid (to 1e-8).
    #[test]
    fn the_barrier_method_finds_clarabels_ellipsoid() {
        let mut polished = 0;
        for seed in 0..60u64 {
            let n = 2 + (seed % 2) as usize;
            let rows = random_rows(n, 6 + (seed % 15) as usize, seed);
            let (cb, db) = barrier::solve(n, &rows).expect("the barrier method converges");
            let (cc, dc, logdet) = solve_scaled(n, &rows, 1.0).unwrap();
            let ld_barrier = cb.determinant().ln();
            assert!(
                (ld_barrier - logdet).abs() < 1e-6,
                "seed {seed}: log det {ld_barrier} (barrier) vs {logdet} (clarabel)"
            );
            assert!(
                (&cb - &cc).abs().max() < 1e-3,
                "seed {seed}: C {cb} vs {cc}"
            );
            assert!((&db - &dc).norm() < 1e-3, "seed {seed}: d {db} vs {dc}");
            if let (Some((pb, qb)), Some((pc, qc))) =
                (polish(&rows, &cb, &db), polish(&rows, &cc, &dc))
            {
                polished += 1;
                assert!((&pb - &pc).abs().max() < 1e-8, "seed {seed}: {pb} vs {pc}");
                assert!((&qb - &qc).norm() < 1e-8, "seed {seed}");
            }
        }
        assert!(polished >= 40, "only {polished} of 60 polished both ways");
    }

    #[test]
    fn the_unit_square_holds_the_unit_disc() {
        let a = DMatrix::from_row_slice(4, 2, &[1.0, 0.0, -1.0, 0.0, 0.0, 1.0, 0.0, -1.0]);
        let b = DVector::from_vec(vec![1.0, 1.0, 1.0, 1.0]);
        let e = max_volume_ellipsoid(&a, &b).unwrap();
        assert!((&e.c - DMatrix::identity(2, 2)).norm() < 1e-6, "{}", e.c);
        assert!(e.d.norm() < 1e-6);
    }

    #[test]
    fn a_triangle_holds_its_steiner_inellipse() {
        // The MVIE of a triangle is its Steiner inellipse; for the equilateral triangle with
        // inradius 1 it is the incircle, centred at the centroid.
        let s3 = 3f64.sqrt();
        let a = DMatrix::from_row_slice(3, 2, &[0.0, -1.0, s3 / 2.0, 0.5, -s3 / 2.0, 0.5]);
        let b = DVector::from_vec(vec![1.0, 1.0, 1.0]);
        let e = max_volume_ellipsoid(&a, &b).unwrap();
        assert!((&e.c - DMatrix::identity(2, 2)).norm() < 1e-6, "{}", e.c);
        assert!(e.d.norm() < 1e-6);
    }
}
