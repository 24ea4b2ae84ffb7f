//! v_saf: obstacle and wall avoidance through shill agents (spec/flocking.md section 3.5).

use nalgebra::Vector3;

use crate::braking_curve::braking_speed;
use crate::site::Shill;

/// Shill constants (not mapped from H).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShillGains {
    /// Gain C_sh.
    pub c_sh: f64,
    /// Braking deceleration a_sh, m/s².
    pub a_sh: f64,
    /// Braking gain p_sh, 1/s.
    pub p_sh: f64,
}

impl Default for ShillGains {
    fn default() -> Self {
        Self {
            c_sh: 1.0,
            a_sh: 3.02,
            p_sh: 3.55,
        }
    }
}

/// Sum over shills s with v_is > vmax of C_sh (v_is − vmax) (v_s − xy(v_i)) / v_is, where
/// v_s = v_sh n_is, v_is = |xy(v_i) − v_s| and vmax = D(r_is − r0_sh; a_sh, p_sh).
pub fn shill_avoidance(
    vel: &Vector3<f64>,
    shills: &[Shill],
    r0_sh: f64,
    v_sh: f64,
    g: &ShillGains,
) -> Vector3<f64> {
    let v = Vector3::new(vel.x, vel.y, 0.0);
    let mut out = Vector3::zeros();
    for s in shills {
        let dv = s.normal * v_sh - v;
        let v_is = dv.norm();
        let vmax = braking_speed(s.distance - r0_sh, g.a_sh, g.p_sh);
        if v_is > vmax {
            out += dv * (g.c_sh * (v_is - vmax) / v_is);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::braking_curve::stopping_distance;

    fn wall(distance: f64) -> Shill {
        Shill {
            distance,
            normal: Vector3::new(0.0, 1.0, 0.0),
        }
    }

    #[test]
    fn pushes_an_agent_at_rest_by_v_sh_minus_d_and_zero_outside_its_radius() {
        let g = ShillGains::default();
        let (r0, v_sh) = (1.0, 5.0);
        let v = shill_avoidance(&Vector3::zeros(), &[wall(2.0)], r0, v_sh, &g);
        let expect = v_sh - braking_speed(1.0, g.a_sh, g.p_sh);
        assert!((v.y - expect).abs() < 1e-12 && v.x == 0.0);
        let edge = r0 + stopping_distance(v_sh, g.a_sh, g.p_sh);
        let out = shill_avoidance(&Vector3::zeros(), &[wall(edge + 1e-6)], r0, v_sh, &g);
        assert_eq!(out, Vector3::zeros());
    }

    #[test]
    fn brakes_a_fast_approach_and_damps_motion_along_a_wall() {
        let g = ShillGains::default();
        // Flying at the wall (−y) at 8 m/s from 10 m: pushed back.
        let v = shill_avoidance(&Vector3::new(0.0, -8.0, 0.0), &[wall(10.0)], 0.5, 5.0, &g);
        assert!(v.y > 0.0);
        // Fast along the wall, close: the tangential part is damped too.
        let t = shill_avoidance(&Vector3::new(6.0, 0.0, 0.0), &[wall(1.0)], 0.5, 5.0, &g);
        assert!(t.x < 0.0 && t.y > 0.0);
        assert_eq!(
            shill_avoidance(&Vector3::zeros(), &[], 0.5, 5.0, &g),
            Vector3::zeros()
        );
    }
}
