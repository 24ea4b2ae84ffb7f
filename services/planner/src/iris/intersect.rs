//! Does the polytope built so far still meet a box obstacle? Decided exactly in the box's
//! coordinates w (x = c + R diag(h) w): a cheap corner test first (one plane leaves every
//! corner outside: disjoint; every plane keeps the whole box: inside), then, when neither
//! settles it, vertex enumeration of {w in [-1, 1]^dim : G w <= e} over the planes that cut
//! the box (a bounded polyhedron is non-empty exactly when it has a vertex).

use super::problem::BoxObstacle;
use super::small::{dot, solve, M3, V3};

/// Relative tolerance: a plane that misses the box by less than this (times the plane's
/// scale) still counts as touching it, as an interior-point LP would report.
const TOL: f64 = 1e-9;

/// How the corner test ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Verdict {
    /// Some plane leaves every corner outside (the obstacle can be dropped).
    Separated,
    /// The polytope meets the obstacle.
    Intersects,
}

/// One plane g w <= e in the box's coordinates.
#[derive(Debug, Clone, Copy)]
struct Cut {
    g: V3,
    e: f64,
    tol: f64,
}

/// Decides whether {x : a_i x <= b_i for every row} meets the box.
pub(crate) fn intersects(dim: usize, rows: &[(V3, f64)], obstacle: &BoxObstacle) -> Verdict {
    let r = obstacle.rotation();
    let mut cuts: Vec<Cut> = Vec::new();
    for (a, b) in rows {
        let mut g = [0.0; 3];
        for (k, gk) in g.iter_mut().enumerate().take(dim) {
            let along: f64 = (0..dim).map(|j| r[j][k] * a[j]).sum();
            *gk = along * obstacle.half_extents[k];
        }
        let e = b - (0..dim).map(|j| a[j] * obstacle.center[j]).sum::<f64>();
        let reach: f64 = g.iter().take(dim).map(|v| v.abs()).sum();
        let tol = TOL * (reach + e.abs()).max(1.0);
        if -reach > e + tol {
            return Verdict::Separated;
        }
        if reach > e {
            cuts.push(Cut { g, e, tol });
        }
    }
    if cuts.is_empty() || feasible_corner(dim, &cuts) {
        return Verdict::Intersects;
    }
    if has_vertex(dim, &cuts) {
        Verdict::Intersects
    } else {
        Verdict::Separated
    }
}

fn satisfies(dim: usize, cuts: &[Cut], w: &V3) -> bool {
    (0..dim).all(|k| w[k].abs() <= 1.0 + TOL)
        && cuts.iter().all(|c| dot(dim, &c.g, w) <= c.e + c.tol)
}

fn feasible_corner(dim: usize, cuts: &[Cut]) -> bool {
    (0..1usize << dim).any(|mask| {
        let mut w = [0.0; 3];
        for (k, wk) in w.iter_mut().enumerate().take(dim) {
            *wk = if mask & (1 << k) != 0 { 1.0 } else { -1.0 };
        }
        satisfies(dim, cuts, &w)
    })
}

/// The constraint with index `i` among [cuts..., w_0 <= 1, -w_0 <= 1, w_1 <= 1, ...].
fn constraint(cuts: &[Cut], i: usize) -> (V3, f64) {
    if i < cuts.len() {
        (cuts[i].g, cuts[i].e)
    } else {
        let j = i - cuts.len();
        let mut g = [0.0; 3];
        g[j / 2] = if j.is_multiple_of(2) { 1.0 } else { -1.0 };
        (g, 1.0)
    }
}

/// True when some vertex of {G w <= e, |w|_inf <= 1} exists: a point where `dim` independent
/// constraints hold with equality and all hold (corners, with no cut active, are checked
/// before).
fn has_vertex(dim: usize, cuts: &[Cut]) -> bool {
    let total = cuts.len() + 2 * dim;
    let try_set = |set: &[usize]| -> bool {
        let mut g: M3 = [[0.0; 3]; 3];
        let mut e = [0.0; 3];
        for (row, &i) in set.iter().enumerate() {
            let (gi, ei) = constraint(cuts, i);
            g[row] = gi;
            e[row] = ei;
        }
        match solve(dim, g, e) {
            Some(w) => satisfies(dim, cuts, &w),
            None => false,
        }
    };
    match dim {
        2 => (0..cuts.len()).any(|i| (i + 1..total).any(|j| try_set(&[i, j]))),
        _ => (0..cuts.len())
            .any(|i| (i + 1..total).any(|j| (j + 1..total).any(|k| try_set(&[i, j, k])))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_box(dim: usize) -> BoxObstacle {
        BoxObstacle {
            center: vec![0.0; dim],
            half_extents: vec![1.0; dim],
            yaw: 0.0,
        }
    }

    #[test]
    fn corner_cases() {
        let b = unit_box(3);
        // x <= -2: separated by one plane.
        assert_eq!(
            intersects(3, &[([1.0, 0.0, 0.0], -2.0)], &b),
            Verdict::Separated
        );
        // x <= 0: a corner inside.
        assert_eq!(
            intersects(3, &[([1.0, 0.0, 0.0], 0.0)], &b),
            Verdict::Intersects
        );
        // x <= -1: touches a face.
        assert_eq!(
            intersects(3, &[([1.0, 0.0, 0.0], -1.0)], &b),
            Verdict::Intersects
        );
    }

    #[test]
    fn two_planes_cut_a_wedge_through_the_box_without_a_corner() {
        let b = unit_box(2);
        let s = std::f64::consts::FRAC_1_SQRT_2;
        // The strip |x - y| <= 0.1 ... written as x - y <= 0.1, y - x <= 0.1 contains corners
        // (1,1) and (-1,-1); make it through the middle with x + y in [-0.1, 0.1] as well:
        // only the centre region remains, no corner.
        let rows = [
            ([s, -s, 0.0], 0.1),
            ([-s, s, 0.0], 0.1),
            ([s, s, 0.0], 0.1),
            ([-s, -s, 0.0], 0.1),
        ];
        assert_eq!(intersects(2, &rows, &b), Verdict::Intersects);
        // Two half-planes whose intersection lies outside the box although neither alone
        // misses it: x + y >= 1.9 and x - y >= 1.2 (meet only beyond x = 1).
        let rows = [([-s, -s, 0.0], -1.9 * s), ([-s, s, 0.0], -1.2 * s)];
        assert_eq!(intersects(2, &rows, &b), Verdict::Separated);
    }

    /// Clarabel LP: max t s.t. a_i x + t <= b_i, x in the box; the sets meet when t >= 0.
    fn lp_margin(dim: usize, rows: &[(V3, f64)], b: &BoxObstacle) -> f64 {
        use clarabel::algebra::CscMatrix;
        use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SupportedConeT};
        let r = b.rotation();
        // Variables (w, t), x = c + R diag(h) w.
        let (mut ri, mut ci, mut vi, mut h) = (vec![], vec![], vec![], vec![]);
        let mut row = 0;
        for (a, bi) in rows {
            for (k, hk) in b.half_extents.iter().enumerate() {
                let g: f64 = (0..dim).map(|j| a[j] * r[j][k]).sum::<f64>() * hk;
                ri.push(row);
                ci.push(k);
                vi.push(g);
            }
            ri.push(row);
            ci.push(dim);
            vi.push(1.0);
            h.push(bi - (0..dim).map(|j| a[j] * b.center[j]).sum::<f64>());
            row += 1;
        }
        for k in 0..dim {
            for sign in [1.0, -1.0] {
                ri.push(row);
                ci.push(k);
                vi.push(sign);
                h.push(1.0);
                row += 1;
            }
        }
        let g = CscMatrix::new_from_triplets(row, dim + 1, ri, ci, vi);
        let p = CscMatrix::zeros((dim + 1, dim + 1));
        let mut q = vec![0.0; dim + 1];
        q[dim] = -1.0;
        let settings = DefaultSettings {
            verbose: false,
            ..Default::default()
        };
        let mut s = DefaultSolver::new(
            &p,
            &q,
            &g,
            &h,
            &[SupportedConeT::NonnegativeConeT(row)],
            settings,
        )
        .unwrap();
        s.solve();
        s.solution.x[dim]
    }

    fn random_case(rng: &mut rand_chacha::ChaCha8Rng, dim: usize) -> (Vec<(V3, f64)>, BoxObstacle) {
        use rand::Rng;
        let b = BoxObstacle {
            center: (0..dim).map(|_| rng.random_range(-2.0..2.0)).collect(),
            half_extents: (0..dim).map(|_| rng.random_range(0.3..2.0)).collect(),
            yaw: rng.random_range(-3.0..3.0),
        };
        let rows = (0..rng.random_range(1..8))
            .map(|_| {
                let mut a = [0.0; 3];
                for v in a.iter_mut().take(dim) {
                    *v = rng.random_range(-1.0..1.0);
                }
                let n = dot(dim, &a, &a).sqrt();
                for v in a.iter_mut().take(dim) {
                    *v /= n;
                }
                (a, rng.random_range(-1.5..1.5))
            })
            .collect();
        (rows, b)
    }

    /// The exact test agrees with an LP on random planes and boxes (cases within 1e-6 of
    /// touching are skipped: there the LP's own tolerance decides).
    #[test]
    fn agrees_with_an_lp() {
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let (mut meet, mut miss) = (0, 0);
        for case in 0..3000 {
            let dim = 2 + case % 2;
            let (rows, b) = random_case(&mut rng, dim);
            let margin = lp_margin(dim, &rows, &b);
            if margin.abs() < 1e-6 {
                continue;
            }
            let want = if margin > 0.0 {
                Verdict::Intersects
            } else {
                Verdict::Separated
            };
            assert_eq!(
                intersects(dim, &rows, &b),
                want,
                "case {case}: margin {margin}"
            );
            if margin > 0.0 {
                meet += 1;
            } else {
                miss += 1;
            }
        }
        assert!(meet > 300 && miss > 300, "{meet} {miss}");
    }

    /// Times the exact test against the clarabel LP on the same cases (run with --ignored
    /// --nocapture; not part of the suite since it measures time).
    #[test]
    #[ignore]
    fn speed_against_an_lp() {
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let cases: Vec<_> = (0..4000)
            .map(|i| random_case(&mut rng, 2 + i % 2))
            .collect();
        let t = std::time::Instant::now();
        let mut n = 0;
        for (i, (rows, b)) in cases.iter().enumerate() {
            n += (intersects(2 + i % 2, rows, b) == Verdict::Intersects) as usize;
        }
        let exact = t.elapsed().as_secs_f64() / cases.len() as f64;
        let t = std::time::Instant::now();
        let mut m = 0;
        for (i, (rows, b)) in cases.iter().enumerate() {
            m += (lp_margin(2 + i % 2, rows, b) >= 0.0) as usize;
        }
        let lp = t.elapsed().as_secs_f64() / cases.len() as f64;
        eprintln!(
            "exact test {:.3} us, clarabel LP {:.3} us per case ({n} / {m} meet)",
            exact * 1e6,
            lp * 1e6
        );
    }
}
