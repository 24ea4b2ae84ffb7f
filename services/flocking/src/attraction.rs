//! v_att: long-range attraction, a capped half-spring beyond a dead band
//! (spec/flocking.md section 3.3).

use nalgebra::Vector3;

/// Sum over neighbours j with r0_att < r_ij ≤ r_c of −p_att (r_ij − r0_att) e_ij, then capped
/// at `v_att_max` (direction kept). Horizontal only.
pub fn attraction(
    own: &Vector3<f64>,
    neighbours: impl IntoIterator<Item = Vector3<f64>>,
    r0_att: f64,
    r_c: f64,
    p_att: f64,
    v_att_max: f64,
) -> Vector3<f64> {
    let mut v = Vector3::zeros();
    for q in neighbours {
        let d = Vector3::new(own.x - q.x, own.y - q.y, 0.0);
        let r = d.norm();
        if r > r0_att && r <= r_c {
            v -= d / r * (p_att * (r - r0_att));
        }
    }
    crate::cap::cap(v, v_att_max)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pulls_toward_far_neighbours_zero_in_the_dead_band_and_capped() {
        let own = Vector3::new(0.0, 0.0, 5.0);
        // r = 6, r0_att = 4: pull of 0.4 * 2 = 0.8 toward +x.
        let v = attraction(&own, [Vector3::new(6.0, 0.0, 5.0)], 4.0, 100.0, 0.4, 10.0);
        assert!((v.x - 0.8).abs() < 1e-12 && v.y == 0.0 && v.z == 0.0);
        // Inside the dead band (and inside the repulsion radius): nothing.
        let zero = attraction(&own, [Vector3::new(3.9, 0.0, 5.0)], 4.0, 100.0, 0.4, 10.0);
        assert_eq!(zero, Vector3::zeros());
        // Beyond r_c: nothing.
        let far = attraction(&own, [Vector3::new(150.0, 0.0, 5.0)], 4.0, 100.0, 0.4, 10.0);
        assert_eq!(far, Vector3::zeros());
        // Many far neighbours: capped without turning.
        let many = attraction(
            &own,
            (0..10).map(|_| Vector3::new(60.0, 80.0, 5.0)),
            4.0,
            100.0,
            0.4,
            2.0,
        );
        assert!((many.norm() - 2.0).abs() < 1e-12);
        assert!((many.x / many.y - 0.75).abs() < 1e-12);
    }
}
