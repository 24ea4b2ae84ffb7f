//! Rigid-body state of one quadrotor and its equations of motion (spec/flocking.md
//! section 5), integrated by RK4 with the quaternion renormalised after every step.
//!
//! ```text
//! m dv/dt = m g + R(q) (0, 0, Σ k_η Ω_k²) + R(q) F_aero
//! J dω/dt = M(Ω) − ω × (J ω)
//! dq/dt   = ½ q ⊗ (0, ω)
//! dΩ_k/dt = (Ω_cmd,k − Ω_k) / τ_m
//! ```

use nalgebra::{Quaternion, UnitQuaternion, Vector3, Vector4};

use super::airframe::Airframe;
use super::params::GRAVITY;
use super::rk4::{rk4_step, OdeState};

/// State of one quadrotor (world frame: x east, y north, z up; body: x forward, z up).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidBodyState {
    /// Position p, m.
    pub pos: Vector3<f64>,
    /// Velocity v, m/s.
    pub vel: Vector3<f64>,
    /// Attitude q, body to world (unit after each step; RK4 stages may drift slightly).
    pub att: Quaternion<f64>,
    /// Body rates ω, rad/s.
    pub rate: Vector3<f64>,
    /// Rotor speeds Ω_k, rad/s.
    pub rotors: Vector4<f64>,
}

impl RigidBodyState {
    /// Level, at rest at `pos`, rotors spinning at `omega`.
    pub fn at_rest(pos: Vector3<f64>, omega: f64) -> Self {
        Self {
            pos,
            vel: Vector3::zeros(),
            att: Quaternion::identity(),
            rate: Vector3::zeros(),
            rotors: Vector4::repeat(omega),
        }
    }

    /// The attitude as a unit quaternion (normalising what the state holds).
    pub fn attitude(&self) -> UnitQuaternion<f64> {
        UnitQuaternion::from_quaternion(self.att)
    }
}

impl OdeState for RigidBodyState {
    fn add_scaled(&self, d: &Self, h: f64) -> Self {
        Self {
            pos: self.pos + d.pos * h,
            vel: self.vel + d.vel * h,
            att: self.att + d.att * h,
            rate: self.rate + d.rate * h,
            rotors: self.rotors + d.rotors * h,
        }
    }
}

/// Time derivative of `s` with rotor commands `cmd` held and wind `wind` (world frame, m/s).
pub fn derivative(
    s: &RigidBodyState,
    af: &Airframe,
    cmd: &Vector4<f64>,
    wind: &Vector3<f64>,
) -> RigidBodyState {
    let q = s.attitude();
    let (thrust, moment) = af.rotors.wrench(&s.rotors);
    let v_air = q.inverse_transform_vector(&(s.vel - wind));
    let body_force = Vector3::new(0.0, 0.0, thrust) + af.aero_force(&v_air, &s.rotors);
    let acc = q.transform_vector(&body_force) / af.mass - Vector3::new(0.0, 0.0, GRAVITY);
    let jw = af.inertia * s.rate;
    let rate_dot = af.inertia_inv * (moment - s.rate.cross(&jw));
    let att_dot = s.att * Quaternion::from_imag(s.rate) * 0.5;
    RigidBodyState {
        pos: s.vel,
        vel: acc,
        att: att_dot,
        rate: rate_dot,
        rotors: af.rotors.lag(cmd, &s.rotors),
    }
}

/// One RK4 step of length `h` with `cmd` and `wind` held, then q renormalised and Ω clipped
/// to [Ω_min, Ω_max] (no ground: the fleet applies contact).
pub fn step(
    s: &RigidBodyState,
    h: f64,
    af: &Airframe,
    cmd: &Vector4<f64>,
    wind: &Vector3<f64>,
) -> RigidBodyState {
    let mut next = rk4_step(s, h, |y| derivative(y, af, cmd, wind));
    next.att = next.att.normalize();
    next.rotors = next.rotors.map(|w| af.rotors.clip(w));
    next
}
