//! v_ali: velocity alignment with a braking-curve tolerance (spec/flocking.md section 3.4).

use nalgebra::Vector3;

use crate::braking_curve::braking_speed;

/// Alignment constants of [V18] (not mapped from H).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlignmentGains {
    /// Gain C_fr.
    pub c_fr: f64,
    /// Velocity slack v_fr, m/s.
    pub v_fr: f64,
    /// Braking gain p_fr, 1/s.
    pub p_fr: f64,
    /// Braking deceleration a_fr, m/s².
    pub a_fr: f64,
    /// Absolute onset distance r0_fr, m (spec section 8.2).
    pub r0_fr: f64,
}

impl Default for AlignmentGains {
    fn default() -> Self {
        Self {
            c_fr: 0.05,
            v_fr: 0.63,
            p_fr: 3.2,
            a_fr: 4.16,
            r0_fr: 85.3,
        }
    }
}

/// Sum over neighbours (position, velocity) with v_ij > vmax_ij of
/// C_fr (v_ij − vmax_ij) xy(v_j − v_i) / v_ij, vmax_ij = max(v_fr, D(r_ij − r0_fr; a_fr, p_fr)).
pub fn alignment(
    own_pos: &Vector3<f64>,
    own_vel: &Vector3<f64>,
    neighbours: impl IntoIterator<Item = (Vector3<f64>, Vector3<f64>)>,
    g: &AlignmentGains,
) -> Vector3<f64> {
    let mut out = Vector3::zeros();
    for (q, w) in neighbours {
        let r = (own_pos.xy() - q.xy()).norm();
        let dv = Vector3::new(w.x - own_vel.x, w.y - own_vel.y, 0.0);
        let v_ij = dv.norm();
        let vmax = g.v_fr.max(braking_speed(r - g.r0_fr, g.a_fr, g.p_fr));
        if v_ij > vmax {
            out += dv * (g.c_fr * (v_ij - vmax) / v_ij);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn removes_only_the_excess_over_the_tolerance() {
        let g = AlignmentGains::default();
        let p = Vector3::zeros();
        let v = Vector3::new(1.0, 0.0, 0.0);
        // Neighbour 10 m away flying 3 m/s faster in x: excess 3 − 0.63.
        let a = alignment(
            &p,
            &v,
            [(Vector3::new(10.0, 0.0, 0.0), Vector3::new(4.0, 0.0, 0.0))],
            &g,
        );
        assert!((a.x - 0.05 * (3.0 - 0.63)).abs() < 1e-12 && a.y == 0.0);
        // Within the tolerance: zero.
        let z = alignment(
            &p,
            &v,
            [(Vector3::new(10.0, 0.0, 0.0), Vector3::new(1.5, 0.0, 0.0))],
            &g,
        );
        assert_eq!(z, Vector3::zeros());
        // Far beyond r0_fr the braking curve tolerates larger differences.
        let far = alignment(
            &p,
            &v,
            [(Vector3::new(95.3, 0.0, 0.0), Vector3::new(4.0, 0.0, 0.0))],
            &g,
        );
        let vmax = braking_speed(10.0, g.a_fr, g.p_fr);
        assert!(vmax > 3.0 && far == Vector3::zeros());
        // Vertical velocity differences are ignored (planar model).
        let up = alignment(
            &p,
            &v,
            [(Vector3::new(1.0, 0.0, 0.0), Vector3::new(1.0, 0.0, 5.0))],
            &g,
        );
        assert_eq!(up, Vector3::zeros());
    }
}
