//! Quadrotor parameters (spec/flocking.md section 5): the airframe, its rotors, the
//! integration and control rates and the controller gains, as launch.toml can carry them
//! (`[physics.quadrotor]`, every key optional), with range checks.
//!
//! Default: a ~1 kg class X-quadrotor (450 mm motor-to-motor, 10" props):
//!
//! | parameter | symbol | default |
//! |---|---|---|
//! | mass | m | 1.0 kg |
//! | principal inertia | J | diag(0.0082, 0.0082, 0.0149) kg m² |
//! | arm length (centre to rotor) | l | 0.17 m |
//! | thrust coefficient | k_η | 1.0e-5 N s² (hover Ω_h = 495 rad/s) |
//! | yaw-moment coefficient | k_m | 1.6e-7 N m s² (k_m/k_η = 0.016 m) |
//! | motor time constant | τ_m | 0.02 s |
//! | rotor speed range | [Ω_min, Ω_max] | [0, 900] rad/s (thrust/weight 3.3) |
//! | parasitic drag | c_D | (0.10, 0.10, 0.15) N s²/m² |
//! | rotor (H-force) drag | k_d, k_z | 1.2e-4, 2.3e-4 N s/(m rad) |
//! | physics / control rate | | 1000 Hz / 500 Hz |
//!
//! Controller gains: [`ControllerGains`].

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Gravitational acceleration g, m/s² (real gravity: a quadrotor told nothing falls).
pub const GRAVITY: f64 = 9.81;

/// Why a quadrotor fleet cannot be built from these parameters.
#[derive(Debug, Error, PartialEq)]
pub enum QuadrotorError {
    /// A parameter is outside its allowed range.
    #[error("quadrotor.{field} = {value}: allowed {allowed}")]
    Parameter {
        /// Which parameter (its launch.toml key under `[physics.quadrotor]`).
        field: &'static str,
        /// Its value.
        value: f64,
        /// The allowed range.
        allowed: String,
    },
}

/// Gains of the velocity loop and the SE(3) geometric attitude controller.
///
/// Velocity loop: a_d = K_v (v_d − v), horizontal part limited to `max_accel_xy`, vertical
/// part to [−`max_accel_down`, `max_accel_up`]. Attitude loop (Lee, Leok, McClamroch 2010,
/// gains scaled by J): M = J(−k_R e_R − k_ω e_ω) + ω × Jω. Defaults: K_v = 4 1/s
/// (velocity-loop time constant 0.25 s), roll/pitch ω_n = 25 rad/s, ζ = 0.8, yaw ω_n = 8 rad/s.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControllerGains {
    /// Velocity gain K_v per axis (x, y, z), 1/s.
    pub k_v: [f64; 3],
    /// Attitude gain k_R per body axis, 1/s².
    pub k_r: [f64; 3],
    /// Body-rate gain k_ω per body axis, 1/s.
    pub k_omega: [f64; 3],
    /// Limit of the horizontal desired acceleration, m/s² (the point mass's a_max).
    pub max_accel_xy: f64,
    /// Limit of the upward desired acceleration, m/s².
    pub max_accel_up: f64,
    /// Limit of the downward desired acceleration, m/s² (below g: thrust stays positive).
    pub max_accel_down: f64,
}

impl Default for ControllerGains {
    fn default() -> Self {
        Self {
            k_v: [4.0, 4.0, 4.0],
            k_r: [625.0, 625.0, 64.0],
            k_omega: [40.0, 40.0, 16.0],
            max_accel_xy: 6.0,
            max_accel_up: 6.0,
            max_accel_down: 6.0,
        }
    }
}

/// Every parameter of the rigid-body quadrotor model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct QuadrotorParams {
    /// Mass m, kg.
    pub mass: f64,
    /// Principal moments of inertia diag(J), kg m².
    pub inertia: [f64; 3],
    /// Arm length l (centre to rotor axis), m; rotors in X configuration.
    pub arm_length: f64,
    /// Thrust coefficient k_η: rotor thrust k_η Ω², N s².
    pub k_eta: f64,
    /// Yaw-moment coefficient k_m: rotor drag torque k_m Ω², N m s².
    pub k_m: f64,
    /// Motor time constant τ_m of the first-order lag dΩ/dt = (Ω_cmd − Ω)/τ_m, s.
    pub tau_m: f64,
    /// Lowest rotor speed Ω_min, rad/s.
    pub omega_min: f64,
    /// Highest rotor speed Ω_max, rad/s.
    pub omega_max: f64,
    /// Parasitic drag coefficients diag(c_D) (body frame, quadratic in airspeed), N s²/m².
    pub drag_coeff: [f64; 3],
    /// In-plane rotor drag (H-force) coefficient k_d, N s/(m rad).
    pub rotor_drag_xy: f64,
    /// Axial rotor drag coefficient k_z, N s/(m rad).
    pub rotor_drag_z: f64,
    /// RK4 integration rate, Hz (step h = 1/rate).
    pub physics_hz: u32,
    /// Attitude-controller rate, Hz (divides `physics_hz`; commands held in between).
    pub control_hz: u32,
    /// Controller gains.
    pub controller: ControllerGains,
}

impl Default for QuadrotorParams {
    fn default() -> Self {
        Self {
            mass: 1.0,
            inertia: [0.0082, 0.0082, 0.0149],
            arm_length: 0.17,
            k_eta: 1.0e-5,
            k_m: 1.6e-7,
            tau_m: 0.02,
            omega_min: 0.0,
            omega_max: 900.0,
            drag_coeff: [0.10, 0.10, 0.15],
            rotor_drag_xy: 1.2e-4,
            rotor_drag_z: 2.3e-4,
            physics_hz: 1000,
            control_hz: 500,
            controller: ControllerGains::default(),
        }
    }
}

fn check(field: &'static str, value: f64, lo: f64, hi: f64) -> Result<(), QuadrotorError> {
    if value.is_finite() && (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(QuadrotorError::Parameter {
            field,
            value,
            allowed: format!("{lo}..={hi}"),
        })
    }
}

fn check3(
    fields: [&'static str; 3],
    values: [f64; 3],
    lo: f64,
    hi: f64,
) -> Result<(), QuadrotorError> {
    for (f, v) in fields.into_iter().zip(values) {
        check(f, v, lo, hi)?;
    }
    Ok(())
}

impl QuadrotorParams {
    /// Hover rotor speed Ω_h = sqrt(m g / (4 k_η)), rad/s.
    pub fn hover_speed(&self) -> f64 {
        (self.mass * GRAVITY / (4.0 * self.k_eta)).sqrt()
    }

    /// RK4 step h = 1 / `physics_hz`, s.
    pub fn step_s(&self) -> f64 {
        1.0 / f64::from(self.physics_hz)
    }

    /// Checks every parameter against its allowed range.
    pub fn validate(&self) -> Result<(), QuadrotorError> {
        check("mass", self.mass, 0.01, 50.0)?;
        check3(
            ["inertia[0]", "inertia[1]", "inertia[2]"],
            self.inertia,
            1e-6,
            10.0,
        )?;
        check("arm_length", self.arm_length, 0.02, 2.0)?;
        check("k_eta", self.k_eta, 1e-9, 1e-2)?;
        check("k_m", self.k_m, 1e-12, 1e-3)?;
        check("tau_m", self.tau_m, 0.001, 0.5)?;
        check("omega_max", self.omega_max, 1.0, 1e5)?;
        check("omega_min", self.omega_min, 0.0, self.omega_max)?;
        let hover = self.hover_speed();
        if self.omega_max <= hover || self.omega_min >= hover {
            let field = if self.omega_max <= hover {
                "omega_max"
            } else {
                "omega_min"
            };
            return Err(QuadrotorError::Parameter {
                field,
                value: if field == "omega_max" {
                    self.omega_max
                } else {
                    self.omega_min
                },
                allowed: format!(
                    "omega_min < hover speed sqrt(m g / (4 k_eta)) = {hover:.1} rad/s < omega_max"
                ),
            });
        }
        check3(
            ["drag_coeff[0]", "drag_coeff[1]", "drag_coeff[2]"],
            self.drag_coeff,
            0.0,
            10.0,
        )?;
        check("rotor_drag_xy", self.rotor_drag_xy, 0.0, 1e-2)?;
        check("rotor_drag_z", self.rotor_drag_z, 0.0, 1e-2)?;
        check("physics_hz", f64::from(self.physics_hz), 500.0, 1000.0)?;
        check("control_hz", f64::from(self.control_hz), 100.0, 500.0)?;
        if self.control_hz > self.physics_hz || !self.physics_hz.is_multiple_of(self.control_hz) {
            return Err(QuadrotorError::Parameter {
                field: "control_hz",
                value: f64::from(self.control_hz),
                allowed: format!("a divisor of physics_hz = {}", self.physics_hz),
            });
        }
        let c = &self.controller;
        check3(
            [
                "controller.k_v[0]",
                "controller.k_v[1]",
                "controller.k_v[2]",
            ],
            c.k_v,
            0.1,
            20.0,
        )?;
        check3(
            [
                "controller.k_r[0]",
                "controller.k_r[1]",
                "controller.k_r[2]",
            ],
            c.k_r,
            1.0,
            1e4,
        )?;
        check3(
            [
                "controller.k_omega[0]",
                "controller.k_omega[1]",
                "controller.k_omega[2]",
            ],
            c.k_omega,
            0.1,
            1e3,
        )?;
        check("controller.max_accel_xy", c.max_accel_xy, 0.1, 30.0)?;
        check("controller.max_accel_up", c.max_accel_up, 0.1, 30.0)?;
        check("controller.max_accel_down", c.max_accel_down, 0.1, 9.0)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_hover_at_495_rad_s() {
        let p = QuadrotorParams::default();
        p.validate().unwrap();
        assert!((p.hover_speed() - 495.2).abs() < 0.1, "{}", p.hover_speed());
    }

    #[test]
    fn errors_name_the_field_and_range() {
        let p = QuadrotorParams {
            tau_m: -1.0,
            ..Default::default()
        };
        let e = p.validate().unwrap_err();
        assert_eq!(e.to_string(), "quadrotor.tau_m = -1: allowed 0.001..=0.5");
        let p = QuadrotorParams {
            omega_max: 400.0,
            ..Default::default()
        };
        assert!(matches!(
            p.validate(),
            Err(QuadrotorError::Parameter {
                field: "omega_max",
                ..
            })
        ));
        let p = QuadrotorParams {
            control_hz: 300,
            ..Default::default()
        };
        assert!(p.validate().unwrap_err().to_string().contains("divisor"));
        let mut p = QuadrotorParams::default();
        p.controller.k_r[1] = f64::NAN;
        assert!(matches!(
            p.validate(),
            Err(QuadrotorError::Parameter {
                field: "controller.k_r[1]",
                ..
            })
        ));
    }
}
