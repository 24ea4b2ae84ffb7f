//! v_flock: travel toward the current waypoint (spec/flocking.md section 3.1).

use nalgebra::Vector3;

use crate::braking_curve::braking_speed;

/// Goal braking deceleration a_g, m/s².
pub const A_GOAL: f64 = 1.0;
/// Goal braking gain p_g, 1/s.
pub const P_GOAL: f64 = 0.5;

/// v_flock = u_g · min(h_v, D(|d_g|; a_g, p_g)) with d_g = xy(w − p_i); zero at the waypoint.
pub fn goal_velocity(pos: &Vector3<f64>, waypoint: &Vector3<f64>, speed: f64) -> Vector3<f64> {
    let d = Vector3::new(waypoint.x - pos.x, waypoint.y - pos.y, 0.0);
    let dist = d.norm();
    if dist < 1e-9 {
        return Vector3::zeros();
    }
    d / dist * speed.min(braking_speed(dist, A_GOAL, P_GOAL))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn far_away_flies_at_the_preferred_speed_toward_the_goal() {
        let v = goal_velocity(
            &Vector3::new(0.0, 0.0, 10.0),
            &Vector3::new(300.0, 400.0, 20.0),
            5.0,
        );
        assert!((v.norm() - 5.0).abs() < 1e-12);
        assert!((v.x - 3.0).abs() < 1e-12 && v.z == 0.0);
    }

    #[test]
    fn brakes_near_the_goal() {
        let v = goal_velocity(
            &Vector3::new(0.0, 0.0, 0.0),
            &Vector3::new(1.0, 0.0, 0.0),
            5.0,
        );
        assert!((v.x - 0.5).abs() < 1e-12);
        assert_eq!(
            goal_velocity(&Vector3::zeros(), &Vector3::zeros(), 5.0),
            Vector3::zeros()
        );
    }
}
