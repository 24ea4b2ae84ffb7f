//! v_flock: travel toward the current waypoint (spec/flocking.md section 3.1).

use nalgebra::Vector3;

use crate::airspace::Shill;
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

/// Obstacle sliding: for every shill with outward normal n at distance r, weight
/// w = clamp(1 − (r − r0_sh)/L, 0, 1) (`r0_sh[k]` is shill k's radius); when v_flock · n < 0
/// replace v_flock by v_flock − w (v_flock · n) n, shill by shill in order.
pub fn slide(v_flock: Vector3<f64>, shills: &[Shill], r0_sh: &[f64], l: f64) -> Vector3<f64> {
    let mut v = v_flock;
    for (s, r0) in shills.iter().zip(r0_sh) {
        let along = v.dot(&s.normal);
        if along < 0.0 {
            let w = (1.0 - (s.distance - r0) / l).clamp(0.0, 1.0);
            v -= s.normal * (w * along);
        }
    }
    v
}

/// The sliding length L = h_v² / (2 a_sh) + h_v t_del + 1 m.
pub fn sliding_length(h_v: f64, a_sh: f64, t_del: f64) -> f64 {
    h_v * h_v / (2.0 * a_sh) + h_v * t_del + 1.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sliding_removes_the_pull_into_a_near_obstacle_and_keeps_the_tangent() {
        let n = Vector3::new(0.0, 1.0, 0.0);
        let v = Vector3::new(3.0, -4.0, 0.0);
        let at = |d| Shill {
            distance: d,
            normal: n,
        };
        // At r0_sh: the whole normal part goes.
        let s = slide(v, &[at(1.0)], &[1.0], 5.0);
        assert!((s - Vector3::new(3.0, 0.0, 0.0)).norm() < 1e-12);
        // Half-way through L: half of it.
        let h = slide(v, &[at(3.5)], &[1.0], 5.0);
        assert!((h.y + 2.0).abs() < 1e-12 && h.x == 3.0);
        // Beyond L, or moving away: unchanged.
        assert_eq!(slide(v, &[at(6.5)], &[1.0], 5.0), v);
        assert_eq!(slide(-v, &[at(1.0)], &[1.0], 5.0), -v);
        assert!((sliding_length(5.0, 2.5, 0.1) - 6.5).abs() < 1e-12);
    }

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
