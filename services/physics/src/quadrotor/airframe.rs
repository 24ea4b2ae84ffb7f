//! The airframe: mass, inertia, rotors and aerodynamic coefficients in the form the
//! dynamics use (inertia and its inverse as matrices, vectors for the drag diagonals).

use nalgebra::{Matrix3, Vector3, Vector4};

use super::params::{QuadrotorError, QuadrotorParams};
use super::rotor::Rotors;

/// Physical constants of one vehicle, derived from validated [`QuadrotorParams`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Airframe {
    /// Mass m, kg.
    pub mass: f64,
    /// Inertia J (body frame), kg m².
    pub inertia: Matrix3<f64>,
    /// J⁻¹, 1/(kg m²).
    pub inertia_inv: Matrix3<f64>,
    /// Parasitic drag diag(c_D), N s²/m².
    pub drag_coeff: Vector3<f64>,
    /// Rotor drag diag(k_d, k_d, k_z), N s/(m rad).
    pub rotor_drag: Vector3<f64>,
    /// The rotors.
    pub rotors: Rotors,
}

impl Airframe {
    /// The airframe of `p`, after checking every parameter.
    pub fn new(p: &QuadrotorParams) -> Result<Self, QuadrotorError> {
        p.validate()?;
        let inertia = Matrix3::from_diagonal(&Vector3::from(p.inertia));
        Ok(Self {
            mass: p.mass,
            inertia,
            inertia_inv: Matrix3::from_diagonal(&Vector3::from(p.inertia).map(|j| 1.0 / j)),
            drag_coeff: Vector3::from(p.drag_coeff),
            rotor_drag: Vector3::new(p.rotor_drag_xy, p.rotor_drag_xy, p.rotor_drag_z),
            rotors: Rotors::new(p),
        })
    }

    /// Aerodynamic force in the body frame for body-frame airspeed `v_air` at rotor speeds Ω:
    /// F_aero = −|v_air| diag(c_D) v_air − (Σ_k Ω_k) diag(k_d, k_d, k_z) v_air.
    pub fn aero_force(&self, v_air: &Vector3<f64>, omega: &Vector4<f64>) -> Vector3<f64> {
        let parasitic = -v_air.norm() * self.drag_coeff.component_mul(v_air);
        let rotor = -omega.sum() * self.rotor_drag.component_mul(v_air);
        parasitic + rotor
    }
}
