//! From the human preference H to the set-points of the law, with the calibration that makes
//! the measured behaviour R match H at steady state (spec/flocking.md sections 1 and 3,
//! spec/mpl.md section 1). The calibration constants are measured by
//! `tests/flocking_calibration.rs` (tables in services/flocking/CALIBRATION.md).

use crate::braking_curve::stopping_distance;
use crate::goal::sliding_length;
use crate::height::height_target;
use crate::law::Params;
use crate::preference::HumanPreference;
use crate::shill::ShillRadius;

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
    /// Stand-off table: (h_v, k) with k the share of the modelled settling offset
    /// ([`crate::shill::settling_offset`]) that a robot with the AirSim-like flaws realises;
    /// r0_sh = max(h_s, clearance_floor) + r_body − k(h_v) · x, k interpolated linearly.
    pub stand_off: [(f64, f64); 5],
    /// Smallest clearance the law aims for whatever h_s, m. Like h_s and physics' R[3] it is
    /// the clearance of the vehicle body (robot centre to surface, less r_body).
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
    /// k(h_v): the stand-off factor, interpolated in the table (clamped at its ends).
    pub fn stand_off(&self, h_v: f64) -> f64 {
        interpolate(&self.stand_off, h_v)
    }

    /// The body clearance the law aims for at safety preference h_s: max(h_s, floor), m.
    pub fn clearance(&self, h_s: f64) -> f64 {
        h_s.max(self.clearance_floor)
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
            stand_off: [(3.0, 0.0), (4.0, 0.0), (5.0, 0.0), (6.0, 0.0), (7.0, 0.0)],
            clearance_floor: 0.0,
        }
    }

    /// The calibration measured for the AirSim-like flaws, 5 robots (project default; see
    /// services/flocking/CALIBRATION.md and tests/flocking_calibration.rs):
    /// r0_rep = 1.145 h_in − 0.127 m (5 robots with attraction settle at 0.89–0.92 r0_rep);
    /// v_flock = v_cap = h_v (with neighbour extrapolation no drag is left); the stand-off
    /// factor k(h_v) and the clearance floor measured next to a long building.
    pub fn airsim() -> Self {
        Self {
            inner: Affine {
                offset: -0.127,
                slope: 1.145,
            },
            speed: Affine::IDENTITY,
            cap: Affine::IDENTITY,
            stand_off: [
                (3.0, 0.696),
                (4.25, 0.729),
                (5.5, 0.785),
                (6.75, 0.839),
                (8.0, 0.860),
            ],
            clearance_floor: 0.5,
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
    /// Shill radius r0_sh, m, per shill from the speed along its face and the pull into it.
    pub r0_sh: ShillRadius,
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
        let v_sh = p.k_sh * h.speed;
        let l_slide = sliding_length(h.speed, p.shill.a_sh, p.t_del);
        Self {
            r0_rep,
            r0_att: r0_rep + p.b_att,
            p_att: p.p_att_ratio * p.p_rep,
            v_att_max: p.att_cap_ratio * h.speed,
            v_flock: v,
            v_cap,
            z_t: height_target(h.height, &p.height),
            r0_sh: ShillRadius {
                settle: c.clearance(h.safety) + p.r_body,
                factor: c.stand_off(h.speed).clamp(0.0, 1.0),
                v_sh,
                l_slide,
            },
            v_sh,
            l_slide,
        }
    }

    /// Horizontal range beyond which no shill term acts on an agent flying at `speed`: the
    /// larger of the sliding range and r0_sh + S(speed + v_sh; a_sh, p_sh).
    pub fn shill_range(&self, speed: f64, p: &Params) -> f64 {
        let s = stopping_distance(speed + self.v_sh, p.shill.a_sh, p.shill.p_sh);
        self.r0_sh.largest() + self.l_slide.max(s) + 1e-9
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
        assert_eq!(
            (s.r0_sh.settle, s.r0_sh.factor),
            (0.5, 0.0),
            "h_s = 0 keeps r_body"
        );
        // The calibrated mapping: the body clearance max(h_s, floor) plus r_body, the factor
        // interpolated in h_v and clamped at the table's ends.
        let p = Params::default();
        let c = &p.calibration;
        assert!((c.stand_off(2.0) - 0.696).abs() < 1e-12, "clamped below");
        assert!((c.stand_off(3.625) - 0.7125).abs() < 1e-12, "interpolated");
        assert!((c.stand_off(9.0) - 0.860).abs() < 1e-12, "clamped above");
        let at = |safety: f64| Setpoints::of(&HumanPreference { safety, ..h }, &p).r0_sh;
        assert_eq!(at(2.0).settle, 2.5);
        assert_eq!(at(0.0).settle, c.clearance_floor + 0.5, "below the floor");
        assert_eq!(at(2.0).l_slide, s.l_slide);
    }
}
