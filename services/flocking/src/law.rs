//! The desired-velocity law: the sum of the implemented terms, capped at h_v
//! (spec/flocking.md sections 3 and 3.7).

use nalgebra::Vector3;

use crate::cap::cap;
use crate::goal::goal_velocity;
use crate::preference::HumanPreference;
use crate::repulsion::{repulsion, P_REP};

/// Gains of the law that are not mapped from H.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    /// Repulsion gain p_rep, 1/s.
    pub p_rep: f64,
    /// Communication range r_c, m: farther neighbours are not seen.
    pub r_c: f64,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            p_rep: P_REP,
            r_c: 100.0,
        }
    }
}

/// What robot i knows of robot j: its shared (delayed, noisy) position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Neighbour {
    /// Shared position, m.
    pub pos: Vector3<f64>,
}

/// Desired velocity of every robot. `own[i]` is robot i's own measured position, `shared[j]`
/// what the others receive of robot j; `waypoint` the current goal (None: hold).
pub fn desired_velocities(
    own: &[Vector3<f64>],
    shared: &[Neighbour],
    waypoint: Option<Vector3<f64>>,
    pref: &HumanPreference,
    params: &Params,
) -> Vec<Vector3<f64>> {
    own.iter()
        .enumerate()
        .map(|(i, p)| {
            let neighbours = shared
                .iter()
                .enumerate()
                .filter(|(j, q)| *j != i && (q.pos.xy() - p.xy()).norm() <= params.r_c)
                .map(|(_, q)| q.pos);
            let v_flock = waypoint
                .map(|w| goal_velocity(p, &w, pref.speed))
                .unwrap_or_else(Vector3::zeros);
            let v_rep = repulsion(p, neighbours, pref.inner, params.p_rep);
            cap(v_flock + v_rep, pref.speed)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pair_too_close_is_pushed_apart_and_capped() {
        let own = vec![Vector3::new(0.0, 0.0, 10.0), Vector3::new(0.5, 0.0, 10.0)];
        let shared: Vec<Neighbour> = own.iter().map(|p| Neighbour { pos: *p }).collect();
        let pref = HumanPreference {
            inner: 5.0,
            speed: 3.0,
            ..Default::default()
        };
        let v = desired_velocities(&own, &shared, None, &pref, &Params::default());
        assert!(v[0].x < 0.0 && v[1].x > 0.0);
        assert!((v[0].norm() - 3.0).abs() < 1e-12, "capped at h_v");
    }

    #[test]
    fn neighbours_beyond_r_c_are_ignored() {
        let own = vec![Vector3::new(0.0, 0.0, 10.0), Vector3::new(1.0, 0.0, 10.0)];
        let shared: Vec<Neighbour> = own.iter().map(|p| Neighbour { pos: *p }).collect();
        let v = desired_velocities(
            &own,
            &shared,
            None,
            &HumanPreference::default(),
            &Params {
                r_c: 0.5,
                ..Default::default()
            },
        );
        assert_eq!(v[0], Vector3::zeros());
    }
}
