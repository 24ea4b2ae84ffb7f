//! One integration step of the point-mass agent model (spec/flocking.md section 4):
//! velocity tracking with time constant τ, acceleration limit, outer noise.

use nalgebra::Vector3;
use rand::Rng;
use rand_distr::StandardNormal;

use crate::preset::FlawPreset;

/// A robot's true kinematic state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointMass {
    /// Position p_i, m.
    pub pos: Vector3<f64>,
    /// Velocity v_i, m/s.
    pub vel: Vector3<f64>,
    /// Acceleration applied in the last step, m/s² (for the `acc` feature).
    pub acc: Vector3<f64>,
}

impl PointMass {
    /// At rest at `pos` (hovering: the point mass holds its altitude when told nothing).
    pub fn at(pos: Vector3<f64>) -> Self {
        Self {
            pos,
            vel: Vector3::zeros(),
            acc: Vector3::zeros(),
        }
    }

    /// Advances by `p.dt` toward the desired velocity `v_d`, given the velocity error of the
    /// robot's own measurement `vel_error` (GPS).
    ///
    /// Explicit Euler with the old velocity for the position, as in [RS]; noise acts in xy.
    pub fn step(
        &mut self,
        v_d: &Vector3<f64>,
        vel_error: &Vector3<f64>,
        p: &FlawPreset,
        rng: &mut impl Rng,
    ) {
        let dt = p.dt;
        self.pos += self.vel * dt;
        let v_hat = self.vel + vel_error;
        let err = v_d - v_hat;
        let mut a = Vector3::new(err.x / p.tau, err.y / p.tau, err.z / p.tau_z);
        let norm = a.norm();
        if norm > p.a_max {
            a *= p.a_max / norm;
        }
        self.acc = a;
        self.vel += a * dt;
        if p.sigma_out > 0.0 {
            let s = (2.0 * p.sigma_out * dt).sqrt();
            let (nx, ny): (f64, f64) = (rng.sample(StandardNormal), rng.sample(StandardNormal));
            self.vel.x += s * nx;
            self.vel.y += s * ny;
        }
        // Ground contact: the robot cannot go below z = 0.
        if self.pos.z < 0.0 {
            self.pos.z = 0.0;
            self.vel.z = self.vel.z.max(0.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn quiet() -> FlawPreset {
        FlawPreset {
            sigma_out: 0.0,
            ..FlawPreset::airsim()
        }
    }

    #[test]
    fn tracks_the_desired_velocity_with_time_constant_tau() {
        let p = quiet();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut m = PointMass::at(Vector3::new(0.0, 0.0, 10.0));
        let v_d = Vector3::new(1.0, 0.0, 0.0);
        let steps = (p.tau / p.dt).round() as usize;
        for _ in 0..steps {
            m.step(&v_d, &Vector3::zeros(), &p, &mut rng);
        }
        // After one time constant a first-order lag reaches 1 - 1/e of the step.
        assert!(
            (m.vel.x - (1.0 - (-1.0f64).exp())).abs() < 0.02,
            "{}",
            m.vel.x
        );
    }

    #[test]
    fn acceleration_is_limited() {
        let p = quiet();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut m = PointMass::at(Vector3::new(0.0, 0.0, 10.0));
        m.step(
            &Vector3::new(100.0, 0.0, 0.0),
            &Vector3::zeros(),
            &p,
            &mut rng,
        );
        assert!((m.acc.norm() - p.a_max).abs() < 1e-12);
    }

    #[test]
    fn holds_position_when_told_nothing() {
        let p = quiet();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut m = PointMass::at(Vector3::new(3.0, 4.0, 10.0));
        for _ in 0..1000 {
            m.step(&Vector3::zeros(), &Vector3::zeros(), &p, &mut rng);
        }
        assert_eq!(m.pos, Vector3::new(3.0, 4.0, 10.0));
    }
}
