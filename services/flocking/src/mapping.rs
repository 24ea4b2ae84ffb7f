//! From the human preference H to the set-points of the law, with the calibration that makes
//! the measured behaviour R match H at steady state (spec/flocking.md sections 1 and 3,
//! spec/mpl.md section 1). The calibration constants are measured by
//! `tests/flocking_calibration.rs` (table in README.md, "Flocking calibration").

use crate::braking_curve::stopping_distance;
use crate::goal::sliding_length;
use crate::height::height_target;
use crate::law::Params;
use crate::preference::HumanPreference;

/// An affine calibration x ↦ offset + slope · x.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Affine {
    /// Offset.
    pub offset: f64,
    /// Slope.
    pub slope: f64,
}

impl Affine {
    /// The identity map.
    pub const IDENTITY: Affine = Affine {
        offset: 0.0,
        slope: 1.0,
    };

    /// offset + slope · x.
    pub fn at(&self, x: f64) -> f64 {
        self.offset + self.slope * x
    }
}

/// The calibration of the preference mapping.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibration {
    /// h_in ↦ r0_rep (repulsion radius), m.
    pub inner: Affine,
    /// h_v ↦ v_flock = v_cap (goal speed and cap), m/s.
    pub speed: Affine,
    /// h_s ↦ r0_sh (shill radius, floored at r_body), m.
    pub safety: Affine,
}

impl Calibration {
    /// The uncalibrated mapping of spec/flocking.md section 3 (r0_rep = h_in, v_flock = h_v,
    /// r0_sh = h_s + r_body).
    pub fn spec() -> Self {
        Self {
            inner: Affine::IDENTITY,
            speed: Affine::IDENTITY,
            safety: Affine {
                offset: 0.5,
                slope: 1.0,
            },
        }
    }

    /// The calibration measured for the AirSim-like flaws, 5 robots (project default).
    pub fn airsim() -> Self {
        Self::spec()
    }
}

impl Default for Calibration {
    fn default() -> Self {
        Self::airsim()
    }
}

/// The set-points of one control update, derived from H.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setpoints {
    /// Repulsion radius r0_rep, m.
    pub r0_rep: f64,
    /// Attraction onset r0_att = r0_rep + b_att, m.
    pub r0_att: f64,
    /// Attraction gain p_att, 1/s.
    pub p_att: f64,
    /// Attraction cap v_att_max, m/s.
    pub v_att_max: f64,
    /// Goal speed v_flock, m/s.
    pub v_flock: f64,
    /// Final cap v_cap, m/s.
    pub v_cap: f64,
    /// Height target z_t, m.
    pub z_t: f64,
    /// Shill radius r0_sh, m.
    pub r0_sh: f64,
    /// Shill speed v_sh = k_sh h_v, m/s.
    pub v_sh: f64,
    /// Sliding length L, m.
    pub l_slide: f64,
}

impl Setpoints {
    /// The set-points for preference `h`.
    pub fn of(h: &HumanPreference, p: &Params) -> Self {
        let c = &p.calibration;
        let r0_rep = c.inner.at(h.inner).max(0.0);
        let v = c.speed.at(h.speed).max(0.0);
        Self {
            r0_rep,
            r0_att: r0_rep + p.b_att,
            p_att: p.p_att_ratio * p.p_rep,
            v_att_max: p.att_cap_ratio * h.speed,
            v_flock: v,
            v_cap: v,
            z_t: height_target(h.height, &p.height),
            r0_sh: c.safety.at(h.safety).max(p.r_body),
            v_sh: p.k_sh * h.speed,
            l_slide: sliding_length(h.speed, p.shill.a_sh, p.t_del),
        }
    }

    /// Horizontal range beyond which no shill term acts on an agent flying at `speed`: the
    /// larger of the sliding range and r0_sh + S(speed + v_sh; a_sh, p_sh).
    pub fn shill_range(&self, speed: f64, p: &Params) -> f64 {
        let s = stopping_distance(speed + self.v_sh, p.shill.a_sh, p.shill.p_sh);
        self.r0_sh + self.l_slide.max(s) + 1e-9
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spec_mapping() {
        let p = Params {
            calibration: Calibration::spec(),
            ..Params::default()
        };
        let h = HumanPreference {
            inner: 3.0,
            height: 0.0,
            speed: 6.0,
            safety: 0.0,
        };
        let s = Setpoints::of(&h, &p);
        assert_eq!((s.r0_rep, s.r0_att), (3.0, 4.0));
        assert_eq!((s.v_flock, s.v_cap, s.v_sh), (6.0, 6.0, 6.0));
        assert_eq!(s.z_t, 1.0, "h_z = 0 is z_min");
        assert_eq!(s.r0_sh, 0.5, "h_s = 0 keeps r_body");
        assert!((s.p_att - 0.4).abs() < 1e-12 && s.v_att_max == 3.0);
    }
}
