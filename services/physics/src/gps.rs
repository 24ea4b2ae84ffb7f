//! GPS position error: a first-order Ornstein–Uhlenbeck process per robot (the substitute
//! spec/flocking.md section 4 allows), exact discretisation.

use rand::Rng;
use rand_distr::StandardNormal;

/// The OU error of one robot (xy only; z error is zero as in [RS]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GpsError {
    /// Current position error, m.
    pub pos: [f64; 2],
    /// Current velocity error (finite difference of the position error over one update), m/s.
    pub vel: [f64; 2],
}

impl GpsError {
    /// Advances the error by `dt` with stationary std `sigma` and correlation time `tau`.
    pub fn advance(&mut self, dt: f64, sigma: f64, tau: f64, rng: &mut impl Rng) {
        if sigma <= 0.0 || dt <= 0.0 {
            *self = Self::default();
            return;
        }
        let decay = (-dt / tau).exp();
        let kick = sigma * (1.0 - decay * decay).sqrt();
        for k in 0..2 {
            let xi: f64 = rng.sample(StandardNormal);
            let next = self.pos[k] * decay + kick * xi;
            self.vel[k] = (next - self.pos[k]) / dt;
            self.pos[k] = next;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn stationary_std_matches_sigma() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut e = GpsError::default();
        let (mut sum2, mut n) = (0.0, 0.0);
        for i in 0..200_000 {
            e.advance(0.05, 0.1, 10.0, &mut rng);
            if i > 2000 {
                sum2 += e.pos[0] * e.pos[0];
                n += 1.0;
            }
        }
        let std = (sum2 / n).sqrt();
        assert!((std - 0.1).abs() < 0.01, "std {std}");
    }
}
