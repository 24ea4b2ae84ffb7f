//! Preference bounds the planned region and path allow (spec/flocking.md section 3.5): the
//! speed limit of a narrow passage and the largest inner distance whose formation fits the
//! IRIS ellipsoid.

use mpl_flocking::braking_curve::{braking_speed, stopping_distance};
use nalgebra::{Matrix2, Matrix3};

/// The slowest speed limit a passage gets, m/s: a flock that must creep still moves.
pub const MIN_SPEED_LIMIT: f64 = 1.0;

/// The shill braking constants a_sh (m/s²) and p_sh (1/s) that set the speed limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShillBraking {
    /// Braking deceleration a_sh, m/s².
    pub a_sh: f64,
    /// Braking gain p_sh, 1/s.
    pub p_sh: f64,
}

impl Default for ShillBraking {
    fn default() -> Self {
        let g = mpl_flocking::shill::ShillGains::default();
        Self {
            a_sh: g.a_sh,
            p_sh: g.p_sh,
        }
    }
}

/// The largest speed v with r0_sh + S(v; a_sh, p_sh) <= `clearance` (the free distance from
/// the path to the nearest obstacle), never below [`MIN_SPEED_LIMIT`].
pub fn speed_limit(clearance: f64, r0_sh: f64, b: &ShillBraking) -> f64 {
    braking_speed(clearance - r0_sh, b.a_sh, b.p_sh).max(MIN_SPEED_LIMIT)
}

/// The clearance a speed needs: r0_sh + S(v; a_sh, p_sh), m.
pub fn clearance_for(speed: f64, r0_sh: f64, b: &ShillBraking) -> f64 {
    r0_sh + stopping_distance(speed, b.a_sh, b.p_sh)
}

/// Radius of a formation of `n` robots at unit spacing: the disc whose area is that of `n`
/// hexagonal-lattice cells (√3/2 each); 0 for a single robot.
pub fn formation_radius(n: usize) -> f64 {
    if n < 2 {
        return 0.0;
    }
    (n as f64 * 3f64.sqrt() / (2.0 * std::f64::consts::PI)).sqrt()
}

/// Smallest semi-axis of the horizontal section through the centre of the ellipsoid
/// {C u + d : |u| <= 1}, m.
pub fn horizontal_semi_axis(c: &Matrix3<f64>) -> Option<f64> {
    // x - d = C u: the section z = d_z holds the x with (x - d)ᵀ Q (x - d) <= 1,
    // Q = (C Cᵀ)⁻¹ restricted to its xy block.
    let q = (c * c.transpose()).try_inverse()?;
    let qxy = Matrix2::new(q[(0, 0)], q[(0, 1)], q[(1, 0)], q[(1, 1)]);
    let largest = qxy.symmetric_eigenvalues().max();
    (largest > 0.0).then(|| 1.0 / largest.sqrt())
}

/// The largest inner distance for which a formation of `n` robots of radius `r_body` fits
/// the ellipsoid's horizontal section, m; `None` for a single robot or a degenerate ellipsoid.
pub fn max_inner_distance(c: &Matrix3<f64>, n: usize, r_body: f64) -> Option<f64> {
    let rho = formation_radius(n);
    if rho == 0.0 {
        return None;
    }
    Some(((horizontal_semi_axis(c)? - r_body) / rho).max(0.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_speed_limit_stops_within_the_clearance() {
        let b = ShillBraking::default();
        for clearance in [2.0, 4.0, 6.0, 12.0] {
            let v = speed_limit(clearance, 1.5, &b);
            if v > MIN_SPEED_LIMIT {
                assert!((clearance_for(v, 1.5, &b) - clearance).abs() < 1e-9, "{v}");
            }
        }
        // An 8 m street (4 m either side), h_s = 0: about 4.5 m/s (spec: passed at h_v <= 5,
        // blocked at 8).
        let v = speed_limit(4.0, 0.5, &b);
        assert!(v > 4.0 && v < 5.0, "{v}");
        assert_eq!(speed_limit(0.3, 0.5, &b), MIN_SPEED_LIMIT);
    }

    #[test]
    fn a_round_section_bounds_the_formation_by_its_radius() {
        // A sphere of radius 10 m: 5 robots of radius 0.5 fit at up to (10 - 0.5) / ρ(5).
        let c = Matrix3::identity() * 10.0;
        let d = max_inner_distance(&c, 5, 0.5).unwrap();
        assert!((d - 9.5 / formation_radius(5)).abs() < 1e-9);
        assert!(max_inner_distance(&c, 1, 0.5).is_none());
        // A flat, long ellipsoid: its narrow horizontal axis (3 m) bounds the formation,
        // whatever its height.
        let c = Matrix3::from_diagonal(&nalgebra::Vector3::new(30.0, 3.0, 0.5));
        assert!((horizontal_semi_axis(&c).unwrap() - 3.0).abs() < 1e-9);
        // Rotated about z by 30°: the same section.
        let r = nalgebra::Rotation3::from_axis_angle(
            &nalgebra::Vector3::z_axis(),
            std::f64::consts::FRAC_PI_6,
        );
        let rc = r.matrix() * c * r.matrix().transpose();
        assert!((horizontal_semi_axis(&rc).unwrap() - 3.0).abs() < 1e-9);
    }
}
