//! v_rep: short-range repulsion that realises the inner-distance preference
//! (spec/flocking.md section 3.2).

use nalgebra::Vector3;

/// Default repulsion gain p_rep, 1/s.
pub const P_REP: f64 = 2.0;

/// Σ over neighbours j with r_ij < r0_rep of p_rep (r0_rep − r_ij) e_ij, horizontal only.
pub fn repulsion(
    own: &Vector3<f64>,
    neighbours: impl IntoIterator<Item = Vector3<f64>>,
    r0_rep: f64,
    p_rep: f64,
) -> Vector3<f64> {
    let mut v = Vector3::zeros();
    for q in neighbours {
        let d = Vector3::new(own.x - q.x, own.y - q.y, 0.0);
        let r = d.norm();
        if r < r0_rep && r > 1e-9 {
            v += d / r * (p_rep * (r0_rep - r));
        }
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_half_spring_zero_beyond_cutoff() {
        let own = Vector3::new(0.0, 0.0, 5.0);
        let v = repulsion(&own, [Vector3::new(1.0, 0.0, 5.0)], 3.0, 2.0);
        assert!((v.x + 4.0).abs() < 1e-12 && v.y == 0.0);
        assert_eq!(
            repulsion(&own, [Vector3::new(3.5, 0.0, 5.0)], 3.0, 2.0),
            Vector3::zeros()
        );
        // Vertical separation does not matter (planar model).
        let up = repulsion(&own, [Vector3::new(1.0, 0.0, 50.0)], 3.0, 2.0);
        assert_eq!(up, v);
    }
}
