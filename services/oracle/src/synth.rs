//! The true preference h*(I) of the `mpl-synth-1` family (peers/meta/README.md, "Preference"):
//! H* = clip(m(I) + a A(I) + c C(I) + b, 0, 1), per situation.

use serde::{Deserialize, Serialize};

use crate::user::User;

/// Task family: v0 (constant per-user offsets) or v1 (situational, the default).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Family {
    /// The user's deviation is the same in every situation.
    V0,
    /// The deviation depends on the situation (and c acts near obstacles).
    #[default]
    V1,
}

/// The situation label of the paper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Situation {
    /// Nothing near (FF).
    Open = 0,
    /// Near an obstacle (TF; also TT, which the user model treats as "obstacle").
    Obstacle = 1,
    /// Near a target only (FT).
    Target = 2,
}

/// "Near" radius in normalised distance (0.3 = 9 m to an obstacle, 15 m to a target).
pub const R_NEAR: f64 = 0.3;

const BASE: [[f64; 4]; 3] = [
    [0.50, 0.55, 0.55, 0.35],
    [0.45, 0.55, 0.40, 0.45],
    [0.50, 0.40, 0.45, 0.40],
];
const A_DIR_V0: [[f64; 4]; 3] = [[-0.25, 0.25, 0.25, -0.25]; 3];
const A_DIR_V1: [[f64; 4]; 3] = [
    [-0.25, 0.20, 0.30, -0.20],
    [-0.25, 0.30, 0.20, -0.30],
    [0.25, -0.25, 0.20, 0.05],
];
const C_DIR_V1: [[f64; 4]; 3] = [[0.0; 4], [0.10, -0.10, -0.15, 0.12], [0.0; 4]];

/// Situation of a feature vector: near_obs (I[16]) wins over near_tgt (I[17]).
pub fn situation_of(x: &[f64; 20]) -> Situation {
    if x[16] > 0.5 {
        Situation::Obstacle
    } else if x[17] > 0.5 {
        Situation::Target
    } else {
        Situation::Open
    }
}

/// The situation bits of the `truth` message: bit 0 near obstacle, bit 1 near target.
pub fn situation_bits(x: &[f64; 20]) -> u32 {
    u32::from(x[16] > 0.5) | (u32::from(x[17] > 0.5) << 1)
}

/// The user-independent term m, the aggressiveness direction A and the anxiety direction C.
pub fn terms(family: Family, x: &[f64; 20]) -> ([f64; 4], [f64; 4], [f64; 4]) {
    let s = situation_of(x) as usize;
    let prox_o = (1.0 - x[11] / R_NEAR).max(0.0);
    let prox_t = (1.0 - x[15] / R_NEAR).max(0.0);
    let mut m = BASE[s];
    m[1] += 0.10 * (x[0] - 0.5);
    m[2] += 0.10 * (x[1] - 0.5) - 0.15 * prox_t;
    m[3] += 0.10 * (x[7] - 0.5) + 0.15 * prox_o;
    let (mut a_dir, c_dir, k_safe, k_speed) = match family {
        Family::V0 => (A_DIR_V0[s], [0.0; 4], 0.0, 0.0),
        Family::V1 => (A_DIR_V1[s], C_DIR_V1[s], -0.15, 0.10),
    };
    a_dir[3] += k_safe * prox_o;
    a_dir[2] += k_speed * prox_t;
    (m, a_dir, c_dir)
}

/// h*(I) of `user`, normalised, each entry in [0, 1].
pub fn h_star(family: Family, user: &User, x: &[f64; 20]) -> [f64; 4] {
    let (m, a_dir, c_dir) = terms(family, x);
    let mut h = [0.0; 4];
    for j in 0..4 {
        h[j] = (m[j] + user.a * a_dir[j] + user.c * c_dir[j] + user.b[j]).clamp(0.0, 1.0);
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::user::UserType;

    fn centre(t: UserType) -> User {
        User {
            id: "u".into(),
            user_type: t,
            a: t.a_centre(),
            c: 0.0,
            b: [0.0; 4],
        }
    }

    /// Shared terms at mid values: pz = v = density = 0.5, far from everything.
    fn open_state() -> [f64; 20] {
        let mut x = [0.0; 20];
        x[0] = 0.5;
        x[1] = 0.5;
        x[7] = 0.5;
        x[11] = 1.0;
        x[15] = 1.0;
        x
    }

    /// The per-type open-terrain table of the peer README (v1).
    #[test]
    fn type_centres_match_the_readme_table() {
        let x = open_state();
        let expect = [
            (UserType::Aggressive, [0.30, 0.71, 0.79, 0.19]),
            (UserType::Medium, [0.50, 0.55, 0.55, 0.35]),
            (UserType::Reserved, [0.70, 0.39, 0.31, 0.51]),
        ];
        for (t, want) in expect {
            let h = h_star(Family::V1, &centre(t), &x);
            for j in 0..4 {
                assert!(
                    (h[j] - want[j]).abs() < 0.005,
                    "{t:?}[{j}] = {} want {}",
                    h[j],
                    want[j]
                );
            }
        }
    }

    #[test]
    fn both_flags_count_as_obstacle() {
        let mut x = open_state();
        x[16] = 1.0;
        x[17] = 1.0;
        assert_eq!(situation_of(&x), Situation::Obstacle);
        assert_eq!(situation_bits(&x), 3);
    }
}
