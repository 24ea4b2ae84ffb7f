//! The final speed cap: shortens the desired velocity to v_cap and never turns it
//! (spec/flocking.md section 3).

use nalgebra::Vector3;

/// v_d = ṽ · min(1, v_cap / |ṽ|).
pub fn cap(v: Vector3<f64>, v_cap: f64) -> Vector3<f64> {
    let n = v.norm();
    if n > v_cap && n > 0.0 {
        v * (v_cap / n)
    } else {
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shortens_without_turning() {
        let v = cap(Vector3::new(3.0, 4.0, 0.0), 2.5);
        assert!((v.norm() - 2.5).abs() < 1e-12);
        assert!((v.x / v.y - 0.75).abs() < 1e-12);
        assert_eq!(
            cap(Vector3::new(1.0, 0.0, 0.0), 2.0),
            Vector3::new(1.0, 0.0, 0.0)
        );
    }
}
