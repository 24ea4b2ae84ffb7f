//! From the human preference H to the set-points of the law, with the calibration that makes
//! the measured behaviour R match H at steady state (spec/flocking.md sections 1 and 3,
//! spec/mpl.md section 1). The calibration constants are measured by
//! `tests/flocking_calibration.rs` (tables in README.md, section "Flocking").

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
    /// h_v ↦ v_flock (goal speed), m/s.
    pub speed: Affine,
    /// h_v ↦ v_cap (final cap), m/s.
    pub cap: Affine,
    /// Stand-off table: (h_v, δ) with δ how far beyond r0_sh a robot sliding along a building
    /// settles, m; r0_sh = max(h_s, clearance_floor) − δ(h_v), δ interpolated linearly.
    pub stand_off: [(f64, f64); 5],
    /// Head-on stand-off table (h_v, δ_head): where a robot pushed straight at a building
    /// settles beyond r0_sh. r0_sh is never below clearance_floor − δ_head(h_v), so that even
    /// head-on the clearance stays at the floor (safety before calibration).
    pub head_on: [(f64, f64); 5],
    /// Smallest clearance (robot centre to surface) the law aims for whatever h_s, m
    /// (spec section 8.7: h_s = 0 does not mean touching).
    pub clearance_floor: f64,
}

fn interpolate(t: &[(f64, f64); 5], x: f64) -> f64 {
    if x <= t[0].0 {
        return t[0].1;
    }
    for w in t.windows(2) {
        let ((x0, y0), (x1, y1)) = (w[0], w[1]);
        if x <= x1 {
            return y0 + (y1 - y0) * (x - x0) / (x1 - x0);
        }
    }
    t[t.len() - 1].1
}

impl Calibration {
    /// δ(h_v): the stand-off beyond r0_sh, interpolated in the table (clamped at its ends).
    pub fn stand_off(&self, h_v: f64) -> f64 {
        interpolate(&self.stand_off, h_v)
    }

    /// r0_sh for preference (h_s, h_v).
    pub fn shill_radius(&self, h_s: f64, h_v: f64) -> f64 {
        let floor = self.clearance_floor - interpolate(&self.head_on, h_v);
        (h_s.max(self.clearance_floor) - self.stand_off(h_v)).max(floor)
    }
}

impl Calibration {
    /// The uncalibrated mapping of spec/flocking.md section 3 (r0_rep = h_in, v_flock =
    /// v_cap = h_v, r0_sh = h_s + r_body).
    pub fn spec() -> Self {
        Self {
            inner: Affine::IDENTITY,
            speed: Affine::IDENTITY,
            cap: Affine::IDENTITY,
            stand_off: [
                (3.0, -0.5),
                (4.0, -0.5),
                (5.0, -0.5),
                (6.0, -0.5),
                (7.0, -0.5),
            ],
            head_on: [(3.0, 0.0), (4.0, 0.0), (5.0, 0.0), (6.0, 0.0), (7.0, 0.0)],
            clearance_floor: 0.0,
        }
    }

    /// The calibration measured for the AirSim-like flaws, 5 robots (project default; see
    /// README.md "Flocking calibration" and tests/flocking_calibration.rs):
    /// r0_rep = 1.145 h_in − 0.127 m (5 robots with attraction settle at 0.89–0.92 r0_rep);
    /// v_flock = v_cap = h_v (with neighbour extrapolation no drag is left); δ(h_v) measured
    /// sliding along a building at 45°.
    pub fn airsim() -> Self {
        Self {
            inner: Affine {
                offset: -0.127,
                slope: 1.145,
            },
            speed: Affine::IDENTITY,
            cap: Affine::IDENTITY,
            stand_off: [
                (3.0, 0.80),
                (4.25, 1.36),
                (5.5, 2.31),
                (6.75, 3.52),
                (8.0, 5.07),
            ],
            head_on: [
                (3.0, 0.60),
                (4.25, 0.98),
                (5.5, 1.77),
                (6.75, 2.88),
                (8.0, 3.91),
            ],
            clearance_floor: 1.1,
        }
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
        let v_cap = c.cap.at(h.speed).max(v);
        Self {
            r0_rep,
            r0_att: r0_rep + p.b_att,
            p_att: p.p_att_ratio * p.p_rep,
            v_att_max: p.att_cap_ratio * h.speed,
            v_flock: v,
            v_cap,
            z_t: height_target(h.height, &p.height),
            r0_sh: c.shill_radius(h.safety, h.speed),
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
        let c = Calibration::airsim();
        assert!((c.stand_off(2.0) - 0.80).abs() < 1e-12, "clamped below");
        assert!((c.stand_off(3.625) - 1.08).abs() < 1e-12, "interpolated");
        assert!((c.stand_off(9.0) - 5.07).abs() < 1e-12, "clamped above");
        assert!((c.shill_radius(3.0, 5.5) - (3.0 - 2.31)).abs() < 1e-12);
        assert!(
            (c.shill_radius(0.0, 8.0) - (1.1 - 3.91)).abs() < 1e-12,
            "h_s below the floor: the head-on floor binds"
        );
    }
}
