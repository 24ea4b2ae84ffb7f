//! IRIS (Deits & Tedrake 2014): a large convex obstacle-free region around a seed point,
//! alternating a hyperplane step (separate every box obstacle from the current ellipsoid by
//! the tangent plane at its closest point) with an ellipsoid step (the maximum-volume
//! ellipsoid inscribed in the polytope so far), in the order Drake's `Iris()` uses so that the
//! regions match the Drake peer (`shared/peers/iris`) face for face.

mod barrier;
mod closest;
mod intersect;
mod mvie;
mod polish;
mod problem;
mod region;
mod scene;
mod small;

use nalgebra::{DMatrix, DVector};
use thiserror::Error;

pub use mvie::max_volume_ellipsoid;
pub use problem::{BoxObstacle, Options, Problem};
pub use region::{Ellipsoid, Region};

use intersect::{intersects, Verdict};
use small::{M3, V3};

/// Radius of the ball around the seed that IRIS starts from (Drake's fixed choice).
pub const START_RADIUS: f64 = 0.01;

/// Why IRIS cannot run or did not finish.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum IrisError {
    /// The problem or the options break a rule: the field and what is allowed.
    #[error("{field}: {problem}")]
    Invalid {
        /// The offending field (a JSON path such as `boxes[3].half_extents[1]`).
        field: String,
        /// What is wrong and what is allowed.
        problem: String,
    },
    /// A scene file that cannot be used: the file, the field (empty for a JSON syntax error)
    /// and what is wrong.
    #[error("{file}: {}{message}", if field.is_empty() { String::new() } else { format!("{field}: ") })]
    Scene {
        /// The file name as given.
        file: String,
        /// JSON path of the offending value.
        field: String,
        /// What is wrong and what is allowed.
        message: String,
    },
    /// The conic solver did not reach a solution.
    #[error("the {step} program failed: clarabel says {status}")]
    Solver {
        /// Which program (`ellipsoid`, `Chebyshev centre`).
        step: &'static str,
        /// Clarabel's status or error.
        status: String,
    },
    /// A step produced a degenerate result (a zero normal, a singular ellipsoid).
    #[error("degenerate IRIS step: {0}")]
    Degenerate(String),
}

/// The domain as rows a x <= b, in Drake's `HPolyhedron::MakeBox` order (x <= upper rows, then
/// -x <= -lower rows).
fn domain_rows(problem: &Problem) -> Vec<(V3, f64)> {
    let dim = problem.dim();
    let mut rows = Vec::with_capacity(2 * dim);
    for k in 0..dim {
        let mut a = [0.0; 3];
        a[k] = 1.0;
        rows.push((a, problem.upper[k]));
    }
    for k in 0..dim {
        let mut a = [0.0; 3];
        a[k] = -1.0;
        rows.push((a, -problem.lower[k]));
    }
    rows
}

fn to_matrix(dim: usize, rows: &[(V3, f64)]) -> (DMatrix<f64>, DVector<f64>) {
    let a = DMatrix::from_fn(rows.len(), dim, |i, k| rows[i].0[k]);
    let b = DVector::from_fn(rows.len(), |i, _| rows[i].1);
    (a, b)
}

/// One hyperplane step: the domain rows plus one tangent plane per obstacle that the rows so
/// far still meet, obstacles taken nearest first in the ellipsoid's metric.
fn hyperplanes(problem: &Problem, e: &Ellipsoid) -> Result<Vec<(V3, f64)>, IrisError> {
    let dim = problem.dim();
    let inv =
        e.c.clone()
            .try_inverse()
            .ok_or_else(|| IrisError::Degenerate("the ellipsoid's C is singular".into()))?;
    let mut c_inv: M3 = [[0.0; 3]; 3];
    let mut d: V3 = [0.0; 3];
    for j in 0..dim {
        d[j] = e.d[j];
        for k in 0..dim {
            c_inv[j][k] = inv[(j, k)];
        }
    }
    let touches: Vec<closest::Touch> = problem
        .boxes
        .iter()
        .map(|b| closest::closest(dim, &c_inv, &d, b))
        .collect();
    let mut order: Vec<usize> = (0..touches.len()).collect();
    order.sort_by(|&i, &j| {
        touches[i]
            .scale
            .total_cmp(&touches[j].scale)
            .then(i.cmp(&j))
    });
    let mut rows = domain_rows(problem);
    for i in order {
        if intersects(dim, &rows, &problem.boxes[i]) == Verdict::Separated {
            continue;
        }
        let t = &touches[i];
        // normal ∝ (C C^T)^-1 (p - d) = C^-T y
        let mut n = [0.0; 3];
        for (k, nk) in n.iter_mut().enumerate().take(dim) {
            *nk = (0..dim).map(|j| c_inv[j][k] * t.y[j]).sum();
        }
        let norm = small::dot(dim, &n, &n).sqrt();
        if !(norm > 0.0 && norm.is_finite()) {
            return Err(IrisError::Degenerate(format!(
                "the ellipsoid touches boxes[{i}] at its centre (no separating plane)"
            )));
        }
        for nk in n.iter_mut().take(dim) {
            *nk /= norm;
        }
        let b = small::dot(dim, &n, &t.point);
        rows.push((n, b));
    }
    Ok(rows)
}

/// Runs IRIS from `problem.seed` and returns the last polytope with its inscribed ellipsoid.
///
/// Drake's loop: start from a ball of radius [`START_RADIUS`] around the seed; each pass
/// builds the polytope from the domain and the tangent planes (a pass counts as one
/// iteration), stops at `iteration_limit`, otherwise fits the maximum-volume ellipsoid and
/// stops when its volume grew by at most `termination_threshold` or by at most
/// `relative_termination_threshold` of the previous volume. With `keep_seed`, a pass whose
/// polytope would not hold the seed strictly inside ends the run and the previous polytope
/// is returned (Drake's `require_sample_point_is_contained`).
pub fn iris(problem: &Problem, options: &Options) -> Result<Region, IrisError> {
    problem.validate()?;
    options.validate()?;
    let dim = problem.dim();
    let seed = &problem.seed;
    let mut e = Ellipsoid::ball(seed, START_RADIUS);
    let mut best_volume = e.log_volume().exp();
    let mut polytope = domain_rows(problem);
    // The MVIE of `polytope` when it is known.
    let mut fitted: Option<Ellipsoid> = None;
    let mut iterations = 0u32;
    loop {
        let rows = hyperplanes(problem, &e)?;
        if options.keep_seed
            && rows
                .iter()
                .any(|(a, b)| (0..dim).map(|k| a[k] * seed[k]).sum::<f64>() >= *b)
        {
            break;
        }
        polytope = rows;
        fitted = None;
        iterations += 1;
        if iterations >= options.iteration_limit {
            break;
        }
        let (a, b) = to_matrix(dim, &polytope);
        let next = mvie::mvie_from(&a, &b, &e.d)?;
        let volume = next.log_volume().exp();
        let delta = volume - best_volume;
        e = next.clone();
        fitted = Some(next);
        if delta <= options.termination_threshold
            || delta / best_volume <= options.relative_termination_threshold
        {
            break;
        }
        best_volume = volume;
    }
    let (a, b) = to_matrix(dim, &polytope);
    let ellipsoid = match fitted {
        Some(f) => f,
        None => mvie::mvie_from(&a, &b, &e.d)?,
    };
    Ok(Region {
        a,
        b,
        ellipsoid,
        iterations,
    })
}
