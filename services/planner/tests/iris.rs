//! IRIS against the Drake peer's reference numbers and the geometric guarantees: the ellipsoid
//! inside the polytope, the polytope clear of every obstacle (proved by an LP per obstacle,
//! independent of the library's own test), volumes that never shrink, and clear errors for
//! malformed scenes.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use mpl_planner::iris::{
    iris, max_volume_ellipsoid, BoxObstacle, IrisError, Options, Problem, Region,
};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const PEERS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/peers/iris");

fn peer_scene(name: &str) -> Option<(Problem, Options)> {
    let path = format!("{PEERS}/{name}");
    let text = std::fs::read_to_string(&path).ok()?;
    Some(Problem::from_scene_json(&text, &path).unwrap())
}

#[test]
fn peer_scenes_match_drake() {
    // shared/peers/iris/README.md, "Reference results (drake 1.58.0, ...)": iterations,
    // faces (domain and redundant rows included) and log_volume of the inscribed ellipsoid.
    for (name, iterations, faces, log_volume) in [
        ("scene_small_20.json", 6, 15, 13.85797),
        ("scene_large_200.json", 4, 11, 10.62943),
    ] {
        let Some((p, o)) = peer_scene(name) else {
            eprintln!("{name} not found under {PEERS}; skipped");
            continue;
        };
        let r = iris(&p, &o).unwrap();
        assert_eq!(r.iterations, iterations, "{name}");
        assert_eq!(r.faces(), faces, "{name}");
        assert!(
            (r.log_volume() - log_volume).abs() < 1e-4,
            "{name}: {}",
            r.log_volume()
        );
        check_region(&p, &r);
    }
}

fn rotation(dim: usize, yaw: f64) -> DMatrix<f64> {
    let (s, c) = yaw.sin_cos();
    let mut r = DMatrix::identity(dim, dim);
    r[(0, 0)] = c;
    r[(0, 1)] = -s;
    r[(1, 0)] = s;
    r[(1, 1)] = c;
    r
}

/// The box as rows A x <= b: ±R^T (x - c) <= h.
fn box_rows(b: &BoxObstacle) -> (DMatrix<f64>, DVector<f64>) {
    let dim = b.center.len();
    let r = rotation(dim, b.yaw);
    let c = DVector::from_column_slice(&b.center);
    let mut a = DMatrix::zeros(2 * dim, dim);
    let mut rhs = DVector::zeros(2 * dim);
    for k in 0..dim {
        for (row, sign) in [(2 * k, 1.0), (2 * k + 1, -1.0)] {
            let axis = r.column(k) * sign;
            a.row_mut(row).copy_from(&axis.transpose());
            rhs[row] = b.half_extents[k] + axis.dot(&c);
        }
    }
    (a, rhs)
}

#[test]
fn the_mvie_of_a_box_is_the_box_itself() {
    for (dim, yaw) in [(2, 0.0), (2, 0.7), (3, 0.0), (3, -1.2)] {
        let b = BoxObstacle {
            center: vec![3.0, -1.0, 7.0][..dim].to_vec(),
            half_extents: vec![2.0, 0.5, 4.0][..dim].to_vec(),
            yaw,
        };
        let (a, rhs) = box_rows(&b);
        let e = max_volume_ellipsoid(&a, &rhs).unwrap();
        let r = rotation(dim, yaw);
        let want = &r
            * DMatrix::from_diagonal(&DVector::from_column_slice(&b.half_extents))
            * r.transpose();
        let err = (&e.c - &want).abs().max();
        assert!(err < 1e-6, "dim {dim} yaw {yaw}: C off by {err}\n{}", e.c);
        let derr = (&e.d - DVector::from_column_slice(&b.center)).abs().max();
        assert!(derr < 1e-6, "dim {dim} yaw {yaw}: d off by {derr}");
    }
}

/// Deepest point of the region inside the obstacle (an LP with clarabel): max t such that
/// A x <= b and ±(R^T (x - c))_k + t <= h_k. Positive only when the interiors overlap.
fn overlap_depth(region: &Region, b: &BoxObstacle) -> f64 {
    let dim = b.center.len();
    let (ba, bb) = box_rows(b);
    let m = region.faces() + ba.nrows();
    let (mut ri, mut ci, mut vi) = (Vec::new(), Vec::new(), Vec::new());
    let mut h = Vec::with_capacity(m);
    for i in 0..region.faces() {
        for k in 0..dim {
            ri.push(i);
            ci.push(k);
            vi.push(region.a[(i, k)]);
        }
        h.push(region.b[i]);
    }
    for i in 0..ba.nrows() {
        let row = region.faces() + i;
        for k in 0..dim {
            ri.push(row);
            ci.push(k);
            vi.push(ba[(i, k)]);
        }
        ri.push(row);
        ci.push(dim);
        vi.push(1.0);
        h.push(bb[i]);
    }
    let g = CscMatrix::new_from_triplets(m, dim + 1, ri, ci, vi);
    let p = CscMatrix::zeros((dim + 1, dim + 1));
    let mut q = vec![0.0; dim + 1];
    q[dim] = -1.0;
    let settings = DefaultSettings {
        verbose: false,
        ..Default::default()
    };
    let cones = [SupportedConeT::NonnegativeConeT(m)];
    let mut s = DefaultSolver::new(&p, &q, &g, &h, &cones, settings).unwrap();
    s.solve();
    match s.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => s.solution.x[dim],
        // Infeasible: the region misses even the box grown without bound in t, impossible
        // since t is free; report it.
        other => panic!("overlap LP: {other:?}"),
    }
}

/// Every guarantee of a region: clear of obstacles, ellipsoid inside, unit rows.
fn check_region(p: &Problem, r: &Region) {
    for (i, b) in p.boxes.iter().enumerate() {
        let depth = overlap_depth(r, b);
        assert!(depth <= 1e-6, "region overlaps boxes[{i}] by {depth}");
    }
    let e = &r.ellipsoid;
    for i in 0..r.faces() {
        let a = r.a.row(i).transpose();
        assert!((a.norm() - 1.0).abs() < 1e-9);
        let reach = (&e.c * &a).norm() + a.dot(&e.d);
        assert!(reach <= r.b[i] + 1e-6, "face {i}: {reach} > {}", r.b[i]);
    }
    assert!(r.contains(&e.d));
}

fn random_problem(rng: &mut ChaCha8Rng, dim: usize, boxes: usize) -> Problem {
    let upper = vec![100.0, 80.0, 30.0][..dim].to_vec();
    let lower = vec![0.0; dim];
    let boxes: Vec<BoxObstacle> = (0..boxes)
        .map(|_| BoxObstacle {
            center: (0..dim).map(|k| rng.random_range(0.0..upper[k])).collect(),
            half_extents: (0..dim).map(|_| rng.random_range(0.5..8.0)).collect(),
            yaw: if rng.random_bool(0.5) {
                rng.random_range(-3.0..3.0)
            } else {
                0.0
            },
        })
        .collect();
    loop {
        let seed: Vec<f64> = (0..dim).map(|k| rng.random_range(0.0..upper[k])).collect();
        let clear = boxes.iter().all(|b| {
            // keep at least 0.1 from every box (grow it)
            let grown = BoxObstacle {
                half_extents: b.half_extents.iter().map(|h| h + 0.1).collect(),
                ..b.clone()
            };
            !grown.contains(&seed)
        });
        if clear {
            return Problem {
                lower,
                upper,
                boxes,
                seed,
            };
        }
    }
}

#[test]
fn random_regions_are_clear_and_hold_their_ellipsoid() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for case in 0..24 {
        let dim = if case % 3 == 0 { 2 } else { 3 };
        let p = random_problem(&mut rng, dim, 10 + case * 3);
        let o = Options {
            keep_seed: case % 2 == 1,
            ..Options::default()
        };
        let r = iris(&p, &o).unwrap_or_else(|e| panic!("case {case}: {e}"));
        check_region(&p, &r);
        if o.keep_seed {
            assert!(
                r.contains(&DVector::from_column_slice(&p.seed)),
                "case {case}"
            );
        }
    }
}

#[test]
fn the_ellipsoid_volume_never_decreases() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for case in 0..6 {
        let dim = 2 + case % 2;
        let p = random_problem(&mut rng, dim, 30);
        let mut last = f64::NEG_INFINITY;
        for limit in 1..=8 {
            let o = Options {
                relative_termination_threshold: -1.0,
                termination_threshold: f64::NEG_INFINITY,
                iteration_limit: limit,
                keep_seed: false,
            };
            let r = iris(&p, &o).unwrap();
            assert_eq!(r.iterations, limit);
            let v = r.log_volume();
            assert!(v >= last - 1e-7, "case {case} limit {limit}: {v} < {last}");
            last = v;
        }
    }
}

#[test]
fn the_iteration_limit_and_thresholds_stop_the_loop() {
    let Some((p, o)) = peer_scene("scene_small_20.json") else {
        return;
    };
    let r = iris(
        &p,
        &Options {
            iteration_limit: 2,
            ..o
        },
    )
    .unwrap();
    assert_eq!(r.iterations, 2);
    let r = iris(
        &p,
        &Options {
            termination_threshold: f64::INFINITY,
            ..o
        },
    )
    .unwrap();
    assert_eq!(r.iterations, 1);
}

fn scene_error(text: &str) -> IrisError {
    Problem::from_scene_json(text, "bad.json").unwrap_err()
}

#[test]
fn malformed_scenes_give_clear_errors() {
    let good = r#"{"dimension": 3, "domain": {"lower": [0, 0, 0], "upper": [50, 50, 20]},
        "boxes": [{"center": [25, 25, 5], "half_extents": [4, 4, 5], "yaw": 0.3}],
        "seed": [5, 5, 5]}"#;
    Problem::from_scene_json(good, "good.json").unwrap();
    for (text, field, words) in [
        ("{\"domain\": ", "", "line 1"),
        ("[1, 2]", "", "expected an object"),
        (
            &good.replace("[5, 5, 5]", "[25, 25, 5]") as &str,
            "seed",
            "inside",
        ),
        (
            &good.replace("[4, 4, 5]", "[4, -4, 5]"),
            "boxes[0].half_extents[1]",
            "> 0",
        ),
        (
            &good.replace("[4, 4, 5]", "[4, 0, 5]"),
            "boxes[0].half_extents[1]",
            "> 0",
        ),
        (
            &good.replace("[25, 25, 5]", "[25, 25]"),
            "boxes[0].center",
            "allowed: 3",
        ),
        (
            &good.replace("\"dimension\": 3", "\"dimension\": 4"),
            "dimension",
            "allowed: 2 or 3",
        ),
        (
            &good
                .replace("\"dimension\": 3, ", "")
                .replace("[0, 0, 0]", "[0, 0, 0, 0]"),
            "domain.lower",
            "allowed: 2 or 3",
        ),
        (
            &good.replace("[5, 5, 5]", "[5, 5, 50]"),
            "seed",
            "outside the domain",
        ),
        (
            &good.replace("[5, 5, 5]", "[5, \"a\", 5]"),
            "seed[1]",
            "expected a number",
        ),
        (
            &good.replace("\"yaw\": 0.3", "\"yaw\": null"),
            "boxes[0].yaw",
            "expected a number",
        ),
        (
            &good.replace("\"seed\"", "\"sead\""),
            "sead",
            "allowed: dimension",
        ),
    ] {
        let e = scene_error(text);
        let IrisError::Scene {
            file,
            field: f,
            message,
        } = &e
        else {
            panic!("{text}: {e:?}");
        };
        assert_eq!(file, "bad.json");
        assert_eq!(f, field, "{text}: {e}");
        assert!(message.contains(words), "{text}: {e}");
        assert!(e.to_string().starts_with("bad.json: "), "{e}");
    }
}

#[test]
fn invalid_problems_are_refused_by_iris() {
    let p = Problem {
        lower: vec![0.0, 0.0],
        upper: vec![10.0, 10.0],
        boxes: vec![],
        seed: vec![5.0, f64::NAN],
    };
    let e = iris(&p, &Options::default()).unwrap_err();
    assert!(
        matches!(&e, IrisError::Invalid { field, .. } if field == "seed[1]"),
        "{e}"
    );
    let p = Problem {
        seed: vec![5.0, 5.0],
        ..p
    };
    // No obstacles: the region is the domain and its ellipsoid the domain's own.
    let r = iris(&p, &Options::default()).unwrap();
    assert_eq!(r.faces(), 4);
    assert!((&r.ellipsoid.c - DMatrix::identity(2, 2) * 5.0).abs().max() < 1e-6);
}

/// Prints the median time of IRIS on the peer scenes (run with --ignored --nocapture; timing
/// is never asserted).
#[test]
#[ignore]
fn peer_scene_timing() {
    for name in ["scene_small_20.json", "scene_large_200.json"] {
        let Some((p, o)) = peer_scene(name) else {
            continue;
        };
        let mut t: Vec<f64> = (0..21)
            .map(|_| {
                let t0 = std::time::Instant::now();
                iris(&p, &o).unwrap();
                t0.elapsed().as_secs_f64()
            })
            .collect();
        t.sort_by(f64::total_cmp);
        eprintln!("{name}: median {:.2} ms", t[10] * 1e3);
    }
}
