//! The four rotors: X-configuration geometry, thrust k_η Ω² and drag torque k_m Ω², the
//! allocation matrix (rotor speeds² → collective thrust and body moments), its inverse (the
//! mixer), and the first-order motor lag.

use nalgebra::{Matrix4, Vector3, Vector4};

use super::params::QuadrotorParams;

/// Rotor layout and coefficients, with the allocation matrix and the mixer precomputed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rotors {
    /// Thrust coefficient k_η, N s².
    pub k_eta: f64,
    /// Yaw-moment coefficient k_m, N m s².
    pub k_m: f64,
    /// Motor time constant τ_m, s.
    pub tau_m: f64,
    /// Lowest rotor speed Ω_min, rad/s.
    pub omega_min: f64,
    /// Highest rotor speed Ω_max, rad/s.
    pub omega_max: f64,
    /// Rotor positions r_k in the body frame (x forward, y left, z up), m.
    pub arms: [Vector3<f64>; 4],
    /// Sign of each rotor's drag torque about body z (+1: the rotor spins clockwise seen
    /// from above, reacting counter-clockwise).
    pub spin: [f64; 4],
    /// Allocation A: (f, M_x, M_y, M_z) = A (Ω_1², …, Ω_4²).
    pub allocation: Matrix4<f64>,
    /// Mixer A⁻¹: rotor speeds² for a wanted thrust and moments.
    pub mixer: Matrix4<f64>,
}

impl Rotors {
    /// Rotors of an X-quadrotor with the given parameters (front-left, rear-left,
    /// rear-right, front-right; alternate spin). Assumes validated parameters (A invertible).
    pub fn new(p: &QuadrotorParams) -> Self {
        let d = p.arm_length * std::f64::consts::FRAC_1_SQRT_2;
        let arms = [
            Vector3::new(d, d, 0.0),
            Vector3::new(-d, d, 0.0),
            Vector3::new(-d, -d, 0.0),
            Vector3::new(d, -d, 0.0),
        ];
        let spin = [1.0, -1.0, 1.0, -1.0];
        let mut allocation = Matrix4::zeros();
        for k in 0..4 {
            allocation[(0, k)] = p.k_eta;
            // r_k × (0, 0, k_η Ω²) = k_η Ω² (r_y, −r_x, 0).
            allocation[(1, k)] = p.k_eta * arms[k].y;
            allocation[(2, k)] = -p.k_eta * arms[k].x;
            allocation[(3, k)] = spin[k] * p.k_m;
        }
        let mixer = allocation.try_inverse().unwrap_or_else(Matrix4::identity);
        Self {
            k_eta: p.k_eta,
            k_m: p.k_m,
            tau_m: p.tau_m,
            omega_min: p.omega_min,
            omega_max: p.omega_max,
            arms,
            spin,
            allocation,
            mixer,
        }
    }

    /// Collective thrust f (along body z, N) and body moments M (N m) at rotor speeds Ω.
    pub fn wrench(&self, omega: &Vector4<f64>) -> (f64, Vector3<f64>) {
        let w = self.allocation * omega.component_mul(omega);
        (w[0], Vector3::new(w[1], w[2], w[3]))
    }

    /// Rotor speed commands Ω_cmd for thrust `f` and moments `m`, each clipped to
    /// [Ω_min, Ω_max] (the mixer's saturation).
    pub fn speeds_for(&self, f: f64, m: &Vector3<f64>) -> Vector4<f64> {
        let sq = self.mixer * Vector4::new(f, m.x, m.y, m.z);
        sq.map(|s| self.clip(s.max(0.0).sqrt()))
    }

    /// Ω clipped to [Ω_min, Ω_max].
    pub fn clip(&self, omega: f64) -> f64 {
        omega.clamp(self.omega_min, self.omega_max)
    }

    /// Motor lag dΩ/dt = (Ω_cmd − Ω) / τ_m.
    pub fn lag(&self, cmd: &Vector4<f64>, omega: &Vector4<f64>) -> Vector4<f64> {
        (cmd - omega) / self.tau_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mixer_inverts_the_allocation() {
        let r = Rotors::new(&QuadrotorParams::default());
        let m = Vector3::new(0.05, -0.03, 0.01);
        let omega = r.speeds_for(12.0, &m);
        let (f, back) = r.wrench(&omega);
        assert!((f - 12.0).abs() < 1e-9);
        assert!((back - m).norm() < 1e-9);
    }

    #[test]
    fn a_faster_left_pair_rolls_right_side_down() {
        // Positive roll moment (about +x) lifts the left side (+y).
        let r = Rotors::new(&QuadrotorParams::default());
        let (_, m) = r.wrench(&Vector4::new(510.0, 510.0, 490.0, 490.0));
        assert!(m.x > 0.0 && m.y.abs() < 1e-9 && m.z.abs() < 1e-9, "{m}");
    }
}
