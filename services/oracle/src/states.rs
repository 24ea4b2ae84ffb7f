//! The state sampler of `mpl-synth-1` (peers/meta/README.md, "State"): feature vectors I for
//! meta-training, by situation. Same distribution as the peer; the random stream is ours.

use rand::Rng;
use rand_distr::StandardNormal;

use crate::synth::{Situation, R_NEAR};

/// Probabilities of open / obstacle / target situations.
pub const SITUATION_P: [f64; 3] = [0.4, 0.3, 0.3];
/// Smallest sampled distance (normalised).
pub const D_MIN: f64 = 0.02;

/// A situation drawn with [`SITUATION_P`].
pub fn sample_situation(rng: &mut impl Rng) -> Situation {
    let u: f64 = rng.random();
    if u < SITUATION_P[0] {
        Situation::Open
    } else if u < SITUATION_P[0] + SITUATION_P[1] {
        Situation::Obstacle
    } else {
        Situation::Target
    }
}

fn unit(v: [f64; 3]) -> [f64; 3] {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt().max(1e-12);
    [v[0] / n, v[1] / n, v[2] / n]
}

/// One feature vector in situation `s`.
pub fn sample_state(rng: &mut impl Rng, s: Situation) -> [f64; 20] {
    let u: [f64; 9] = std::array::from_fn(|_| rng.random());
    let g: [f64; 6] = std::array::from_fn(|_| rng.sample(StandardNormal));
    let near_o = s == Situation::Obstacle;
    let near_t = s == Situation::Target;
    let d_obs = if near_o {
        D_MIN + (R_NEAR - D_MIN) * u[7]
    } else {
        R_NEAR + (1.0 - R_NEAR) * u[7]
    };
    let d_tgt = if near_t {
        D_MIN + (R_NEAR - D_MIN) * u[8]
    } else {
        R_NEAR + (1.0 - R_NEAR) * u[8]
    };
    let n_o = unit([g[0], g[1], 0.5 * g[2]]);
    let n_t = unit([g[3], g[4], -(0.5 * g[5]).abs()]);
    let phi = 2.0 * std::f64::consts::PI * u[5];
    let (c, sn) = (phi.cos(), phi.sin());
    let v = u[1];
    let mut x = [0.0; 20];
    x[0] = 0.1 + 0.8 * u[0];
    x[1] = v;
    x[2] = 0.3 * u[2];
    x[3] = u[3];
    x[4] = 0.1 + 0.8 * u[4];
    x[5] = c;
    x[6] = sn;
    x[7] = u[6];
    for k in 0..3 {
        x[8 + k] = d_obs * n_o[k];
        x[12 + k] = d_tgt * n_t[k];
    }
    x[11] = d_obs;
    x[15] = d_tgt;
    x[16] = f64::from(u8::from(near_o));
    x[17] = f64::from(u8::from(near_t));
    x[18] = v * (c * n_o[0] + sn * n_o[1]);
    x[19] = v * (c * n_t[0] + sn * n_t[1]);
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::situation_of;
    use rand::SeedableRng;

    #[test]
    fn states_carry_their_situation_and_ranges() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut counts = [0usize; 3];
        for _ in 0..30_000 {
            let s = sample_situation(&mut rng);
            counts[s as usize] += 1;
            let x = sample_state(&mut rng, s);
            assert_eq!(situation_of(&x), s);
            assert!(x.iter().all(|v| (-1.0..=1.0).contains(v)));
            assert!((x[5] * x[5] + x[6] * x[6] - 1.0).abs() < 1e-12);
        }
        for (c, p) in counts.iter().zip(SITUATION_P) {
            assert!((*c as f64 / 30_000.0 - p).abs() < 0.015);
        }
    }
}
