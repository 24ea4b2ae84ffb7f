//! SE(3) geometric tracking controller (Lee, Leok, McClamroch, "Geometric tracking control
//! of a quadrotor UAV on SE(3)", CDC 2010) driven by a desired velocity:
//!
//! velocity error → desired acceleration a_d = K_v (v_d − v) (limited) → desired force
//! F_d = m (a_d + g e_3) − R F_aero (drag feed-forward from the model) → collective thrust
//! f = F_d · R e_3 and desired attitude R_d = [b_1d, b_2d, b_3d] with b_3d = F_d/|F_d| and
//! heading ψ_d → attitude error e_R = ½ (R_dᵀR − RᵀR_d)^∨, rate error e_ω = ω (ω_d taken as 0)
//! → body moments M = J(−k_R e_R − k_ω e_ω) + ω × Jω → rotor speeds via the mixer.

use nalgebra::{Matrix3, Vector3, Vector4};

use super::airframe::Airframe;
use super::params::{ControllerGains, GRAVITY};
use super::rigid_body::RigidBodyState;

/// The controller of one vehicle type (stateless: gains and the held heading ψ_d).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeometricController {
    /// Gains.
    pub gains: ControllerGains,
    /// Desired heading ψ_d, rad (yaw about world z; 0: body x points east).
    pub heading: f64,
}

/// What the controller wants in one control step (kept for inspection and tests).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput {
    /// Collective thrust f, N.
    pub thrust: f64,
    /// Body moments M, N m.
    pub moment: Vector3<f64>,
    /// Desired attitude R_d.
    pub r_desired: Matrix3<f64>,
    /// Rotor speed commands Ω_cmd (after mixer saturation), rad/s.
    pub rotor_cmd: Vector4<f64>,
}

fn vee(m: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(m[(2, 1)], m[(0, 2)], m[(1, 0)])
}

impl GeometricController {
    /// A controller with `gains` holding heading 0.
    pub fn new(gains: ControllerGains) -> Self {
        Self {
            gains,
            heading: 0.0,
        }
    }

    /// Desired acceleration a_d for velocity error `v_d − v`, with the limits applied.
    pub fn desired_accel(&self, v_d: &Vector3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
        let g = &self.gains;
        let mut a = (v_d - v).component_mul(&Vector3::from(g.k_v));
        let horizontal = a.x.hypot(a.y);
        if horizontal > g.max_accel_xy {
            let s = g.max_accel_xy / horizontal;
            a.x *= s;
            a.y *= s;
        }
        a.z = a.z.clamp(-g.max_accel_down, g.max_accel_up);
        a
    }

    /// Thrust, moments and rotor commands that track `v_d` from state `s`.
    pub fn control(&self, s: &RigidBodyState, v_d: &Vector3<f64>, af: &Airframe) -> ControlOutput {
        let q = s.attitude();
        let r = q.to_rotation_matrix().into_inner();
        let a_d = self.desired_accel(v_d, &s.vel);
        let aero_world = r * af.aero_force(&(r.transpose() * s.vel), &s.rotors);
        let f_d = af.mass * (a_d + Vector3::new(0.0, 0.0, GRAVITY)) - aero_world;
        let b3 = r.column(2).into_owned();
        let thrust = f_d.dot(&b3).max(0.0);
        let b3d = f_d
            .try_normalize(1e-9)
            .unwrap_or_else(|| Vector3::new(0.0, 0.0, 1.0));
        let b1c = Vector3::new(self.heading.cos(), self.heading.sin(), 0.0);
        let b2d = b3d
            .cross(&b1c)
            .try_normalize(1e-9)
            .unwrap_or_else(|| Vector3::new(0.0, 1.0, 0.0));
        let b1d = b2d.cross(&b3d);
        let rd = Matrix3::from_columns(&[b1d, b2d, b3d]);
        let e_r = 0.5 * vee(&(rd.transpose() * r - r.transpose() * rd));
        let e_w = s.rate;
        let g = &self.gains;
        let ang = -e_r.component_mul(&Vector3::from(g.k_r))
            - e_w.component_mul(&Vector3::from(g.k_omega));
        let moment = af.inertia * ang + s.rate.cross(&(af.inertia * s.rate));
        ControlOutput {
            thrust,
            moment,
            r_desired: rd,
            rotor_cmd: af.rotors.speeds_for(thrust, &moment),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::quadrotor::QuadrotorParams;

    #[test]
    fn at_rest_with_zero_command_it_asks_for_hover_thrust() {
        let p = QuadrotorParams::default();
        let af = Airframe::new(&p).unwrap();
        let c = GeometricController::new(p.controller);
        let s = RigidBodyState::at_rest(Vector3::new(0.0, 0.0, 5.0), p.hover_speed());
        let out = c.control(&s, &Vector3::zeros(), &af);
        assert!((out.thrust - p.mass * GRAVITY).abs() < 1e-9);
        assert!(out.moment.norm() < 1e-12);
        for k in 0..4 {
            assert!((out.rotor_cmd[k] - p.hover_speed()).abs() < 1e-6);
        }
    }

    #[test]
    fn a_command_east_tilts_the_thrust_east() {
        let p = QuadrotorParams::default();
        let af = Airframe::new(&p).unwrap();
        let c = GeometricController::new(p.controller);
        let s = RigidBodyState::at_rest(Vector3::new(0.0, 0.0, 5.0), p.hover_speed());
        let out = c.control(&s, &Vector3::new(1.0, 0.0, 0.0), &af);
        // b_3d leans toward +x; to get there the body pitches nose down (moment about +y).
        assert!(out.r_desired[(0, 2)] > 0.0);
        assert!(out.moment.y > 0.0, "{}", out.moment);
        // Acceleration limit: a huge command asks for at most max_accel_xy.
        let a = c.desired_accel(&Vector3::new(100.0, 0.0, 0.0), &Vector3::zeros());
        assert!((a.x - p.controller.max_accel_xy).abs() < 1e-12);
    }
}
