//! v_hei: height keeping toward the preferred height (spec/flocking.md section 3.6).

use nalgebra::Vector3;

use crate::braking_curve::braking_speed;

/// Height-keeping constants.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeightGains {
    /// Braking deceleration a_z, m/s².
    pub a_z: f64,
    /// Braking gain p_z, 1/s.
    pub p_z: f64,
    /// Largest vertical speed v_z_max, m/s.
    pub v_z_max: f64,
    /// Lowest safe altitude z_min, m (h_z = 0 means z_min, spec section 8.7).
    pub z_min: f64,
}

impl Default for HeightGains {
    fn default() -> Self {
        Self {
            a_z: 2.0,
            p_z: 1.0,
            v_z_max: 3.0,
            z_min: 1.0,
        }
    }
}

/// The height target z_t = max(h_z, z_min).
pub fn height_target(h_z: f64, g: &HeightGains) -> f64 {
    h_z.max(g.z_min)
}

/// (0, 0, sign(dz) min(D(|dz|; a_z, p_z), v_z_max)) with dz = z_t − z.
pub fn height_keeping(z: f64, z_t: f64, g: &HeightGains) -> Vector3<f64> {
    let dz = z_t - z;
    let s = braking_speed(dz.abs(), g.a_z, g.p_z).min(g.v_z_max);
    Vector3::new(0.0, 0.0, s.copysign(dz) * f64::from(dz != 0.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn climbs_fast_from_far_settles_linearly_and_is_zero_at_target() {
        let g = HeightGains::default();
        assert_eq!(height_keeping(10.0, 10.0, &g), Vector3::zeros());
        assert_eq!(height_keeping(0.0, 30.0, &g).z, 3.0, "v_z_max");
        assert!(
            (height_keeping(10.0, 10.5, &g).z - 0.5).abs() < 1e-12,
            "p_z · dz"
        );
        assert!((height_keeping(10.5, 10.0, &g).z + 0.5).abs() < 1e-12);
        let v = height_keeping(3.0, 5.0, &g);
        assert!(v.x == 0.0 && v.y == 0.0);
        assert_eq!(height_target(0.0, &g), 1.0, "h_z = 0 is z_min");
        assert_eq!(height_target(12.0, &g), 12.0);
    }
}
