//! The closest point of a box obstacle to the ellipsoid's centre, measured in the ellipsoid's
//! normalised space y = C^-1 (x - d): exact, by enumerating the 3^dim active sets of the
//! bound-constrained least squares min |y0 + M w|^2 over w in [-1, 1]^dim.

use super::problem::BoxObstacle;
use super::small::{dot, mul, solve, M3, V3};

/// The touching point of one obstacle: where the scaled ellipsoid first meets it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Touch {
    /// |y|: the uniform scaling of the ellipsoid that touches the obstacle (Drake's
    /// `MinimumUniformScalingToTouch`).
    pub scale: f64,
    /// The closest point x* in world coordinates.
    pub point: V3,
    /// y* = C^-1 (x* - d).
    pub y: V3,
}

/// The exact minimiser of |C^-1 (x - d)| over the box, given C^-1 (`c_inv`) and d.
pub(crate) fn closest(dim: usize, c_inv: &M3, d: &V3, obstacle: &BoxObstacle) -> Touch {
    let r = obstacle.rotation();
    let mut center = [0.0; 3];
    center[..dim].copy_from_slice(&obstacle.center[..dim]);
    let mut off = [0.0; 3];
    for k in 0..dim {
        off[k] = center[k] - d[k];
    }
    let y0 = mul(dim, c_inv, &off);
    // Columns of M = C^-1 R diag(h): m[k] is column k.
    let mut m: M3 = [[0.0; 3]; 3];
    for (k, col) in m.iter_mut().enumerate().take(dim) {
        let mut axis = [0.0; 3];
        for j in 0..dim {
            axis[j] = r[j][k] * obstacle.half_extents[k];
        }
        *col = mul(dim, c_inv, &axis);
    }
    let mut best_w = [0.0; 3];
    let mut best = f64::INFINITY;
    let sets = 3usize.pow(dim as u32);
    for code in 0..sets {
        // Digit k of `code` in base 3: 0 free, 1 at -1, 2 at +1.
        let mut w = [0.0; 3];
        let mut free = [0usize; 3];
        let mut nfree = 0;
        let mut rest = code;
        for (k, wk) in w.iter_mut().enumerate().take(dim) {
            match rest % 3 {
                0 => {
                    free[nfree] = k;
                    nfree += 1;
                }
                1 => *wk = -1.0,
                _ => *wk = 1.0,
            }
            rest /= 3;
        }
        if nfree > 0 {
            let mut resid = y0;
            for k in 0..dim {
                if w[k] != 0.0 {
                    for (j, rj) in resid.iter_mut().enumerate().take(dim) {
                        *rj += m[k][j] * w[k];
                    }
                }
            }
            let mut g: M3 = [[0.0; 3]; 3];
            let mut rhs = [0.0; 3];
            for a in 0..nfree {
                for b in 0..nfree {
                    g[a][b] = dot(dim, &m[free[a]], &m[free[b]]);
                }
                rhs[a] = -dot(dim, &m[free[a]], &resid);
            }
            let Some(sol) = solve(nfree, g, rhs) else {
                continue;
            };
            if (0..nfree).any(|a| sol[a].abs() > 1.0 + 1e-12) {
                continue;
            }
            for a in 0..nfree {
                w[free[a]] = sol[a].clamp(-1.0, 1.0);
            }
        }
        let mut y = y0;
        for k in 0..dim {
            for (j, yj) in y.iter_mut().enumerate().take(dim) {
                *yj += m[k][j] * w[k];
            }
        }
        let value = dot(dim, &y, &y);
        if value < best {
            best = value;
            best_w = w;
        }
    }
    let mut y = y0;
    let mut point = center;
    for k in 0..dim {
        for j in 0..dim {
            y[j] += m[k][j] * best_w[k];
            point[j] += r[j][k] * obstacle.half_extents[k] * best_w[k];
        }
    }
    Touch {
        scale: dot(dim, &y, &y).sqrt(),
        point,
        y,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit() -> M3 {
        [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    }

    #[test]
    fn euclidean_closest_points_of_an_axis_box() {
        let b = BoxObstacle {
            center: vec![5.0, 0.0, 0.0],
            half_extents: vec![1.0, 2.0, 3.0],
            yaw: 0.0,
        };
        // face
        let t = closest(3, &unit(), &[0.0, 0.0, 0.0], &b);
        assert!((t.scale - 4.0).abs() < 1e-12);
        assert_eq!(t.point, [4.0, 0.0, 0.0]);
        // corner
        let t = closest(3, &unit(), &[0.0, 10.0, 10.0], &b);
        assert!((t.point[0] - 4.0).abs() < 1e-12);
        assert!((t.point[1] - 2.0).abs() < 1e-12);
        assert!((t.point[2] - 3.0).abs() < 1e-12);
    }

    #[test]
    fn two_d_rotated_box_edge() {
        let b = BoxObstacle {
            center: vec![0.0, 0.0],
            half_extents: vec![1.0, 1.0],
            yaw: std::f64::consts::FRAC_PI_4,
        };
        // The corner of the diamond on +x is at sqrt(2).
        let t = closest(2, &unit(), &[3.0, 0.0, 0.0], &b);
        assert!((t.point[0] - 2f64.sqrt()).abs() < 1e-12, "{t:?}");
        assert!(t.point[1].abs() < 1e-12);
    }

    /// The exact minimum is below every sample of the box and within the grid's reach of the
    /// best one, for random ellipsoids (C = L L^T + I/4) and rotated boxes.
    #[test]
    fn matches_dense_sampling() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for case in 0..40 {
            let dim = 2 + case % 2;
            let mut l = [[0.0; 3]; 3];
            for row in l.iter_mut().take(dim) {
                for v in row.iter_mut().take(dim) {
                    *v = rng.random_range(-1.0..1.0);
                }
            }
            let c = nalgebra::DMatrix::from_fn(dim, dim, |j, k| {
                (0..dim).map(|q| l[j][q] * l[k][q]).sum::<f64>() + if j == k { 0.25 } else { 0.0 }
            });
            let inv = c.try_inverse().unwrap();
            let mut c_inv = [[0.0; 3]; 3];
            for j in 0..dim {
                for k in 0..dim {
                    c_inv[j][k] = inv[(j, k)];
                }
            }
            let d = [
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
            ];
            let b = BoxObstacle {
                center: (0..dim).map(|_| rng.random_range(-6.0..6.0)).collect(),
                half_extents: (0..dim).map(|_| rng.random_range(0.2..2.0)).collect(),
                yaw: rng.random_range(-3.0..3.0),
            };
            if b.contains(&d[..dim]) {
                continue;
            }
            let t = closest(dim, &c_inv, &d, &b);
            assert!(
                b.contains(&t.point[..dim])
                    || b.local(&t.point).iter().all(|w| w.abs() <= 1.0 + 1e-9)
            );
            let r = b.rotation();
            let steps = if dim == 2 { 400 } else { 60 };
            let mut best = f64::INFINITY;
            let grid = |i: usize| -1.0 + 2.0 * i as f64 / steps as f64;
            let n3 = if dim == 3 { steps + 1 } else { 1 };
            for i in 0..=steps {
                for j in 0..=steps {
                    for k in 0..n3 {
                        let w = [grid(i), grid(j), if dim == 3 { grid(k) } else { 0.0 }];
                        let mut x = [0.0; 3];
                        for a in 0..dim {
                            x[a] = b.center[a]
                                + (0..dim)
                                    .map(|q| r[a][q] * b.half_extents[q] * w[q])
                                    .sum::<f64>()
                                - d[a];
                        }
                        let y = mul(dim, &c_inv, &x);
                        best = best.min(dot(dim, &y, &y).sqrt());
                    }
                }
            }
            assert!(
                t.scale <= best + 1e-9,
                "case {case}: exact {} above sampled {best}",
                t.scale
            );
            assert!(
                best - t.scale < 0.05 * best.max(1.0),
                "case {case}: exact {} far below sampled {best}",
                t.scale
            );
        }
    }
}
