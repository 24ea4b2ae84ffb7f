//! The planner library: A* waypoints over the site, IRIS convex free regions around the team
//! (clarabel) and feasibility bounds for the preferences.

// Links the system OpenBLAS that clarabel's PSD cone calls for LAPACK.
extern crate openblas_src;

pub mod astar;
pub mod feasibility;
pub mod iris;
pub mod occupancy;
pub mod openblas;
pub mod passage;
pub mod route;
pub mod shortcut;
pub mod team;
pub mod tour;

#[cfg(test)]
mod link_check {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{
        DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
    };

    /// max t s.t. [[1, t], [t, 1]] is PSD: t = 1 (the PSD cone, hence LAPACK, is exercised).
    #[test]
    fn a_psd_cone_solves() {
        // Variables: t. Cone: s = h - G t in svec PSD cone of 2x2: svec = (m11, sqrt2 m12, m22).
        let p = CscMatrix::zeros((1, 1));
        let q = [-1.0];
        let g = CscMatrix::new(3, 1, vec![0, 1], vec![1], vec![-std::f64::consts::SQRT_2]);
        let h = [1.0, 0.0, 1.0];
        let cones = [SupportedConeT::PSDTriangleConeT(2)];
        let settings = DefaultSettings {
            verbose: false,
            ..Default::default()
        };
        let mut s = DefaultSolver::new(&p, &q, &g, &h, &cones, settings).unwrap();
        s.solve();
        assert_eq!(s.solution.status, SolverStatus::Solved);
        assert!((s.solution.x[0] - 1.0).abs() < 1e-6, "{:?}", s.solution.x);
    }
}
