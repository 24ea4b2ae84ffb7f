//! v_saf: obstacle and wall avoidance through shill agents (spec/flocking.md section 3.5).

use nalgebra::Vector3;

use crate::airspace::Shill;
use crate::braking_curve::{braking_speed, stopping_distance};

/// Shill constants (not mapped from H).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShillGains {
    /// Gain C_sh.
    pub c_sh: f64,
    /// Braking deceleration a_sh, m/s².
    pub a_sh: f64,
    /// Braking gain p_sh, 1/s.
    pub p_sh: f64,
}

impl Default for ShillGains {
    fn default() -> Self {
        Self {
            c_sh: 1.0,
            a_sh: 3.02,
            p_sh: 3.55,
        }
    }
}

/// Where an agent that does not move toward a face settles beyond r0_sh, m: the x ≥ 0 at
/// which the shill's outward push C_sh (v_is − D(x)) v_sh / v_is balances what obstacle
/// sliding leaves of a pull `pull` into the face, pull · min(x / L, 1) (spec/flocking.md 3.1
/// and 3.5). v_is = |(v_t, v_sh)| is the relative speed of an agent moving at v_t along the
/// face. Without pull it is S(v_is), the edge of the shill's reach.
pub fn settling_offset(v_t: f64, v_sh: f64, pull: f64, l_slide: f64, g: &ShillGains) -> f64 {
    let v_is = (v_t * v_t + v_sh * v_sh).sqrt();
    if v_is <= 0.0 {
        return 0.0;
    }
    let (a, p) = (g.a_sh, g.p_sh);
    let pull = pull.max(0.0);
    // Push per unit of pull: C_sh v_sh / v_is.
    let gain = g.c_sh * v_sh / v_is;
    if gain <= 0.0 {
        return 0.0;
    }
    // Within L: D(x) = v_is − c x.
    let c = pull / (l_slide * gain);
    let linear = v_is / (p + c);
    let x = if linear <= a / (p * p) {
        linear
    } else {
        // 2 a x − a²/p² = (v_is − c x)²: c² x² − b x + k = 0, the smaller root (where
        // v_is − c x ≥ 0) in the form that stays exact as c → 0, where it is S(v_is).
        let b = 2.0 * a + 2.0 * v_is * c;
        let k = v_is * v_is + a * a / (p * p);
        2.0 * k / (b + (b * b - 4.0 * c * c * k).max(0.0).sqrt())
    };
    if x <= l_slide {
        return x;
    }
    // Beyond L sliding leaves the whole pull: D(x) = v_is − pull / gain.
    stopping_distance((v_is - pull / gain).max(0.0), a, p).max(l_slide)
}

/// The shill radius of the calibrated law: r0_sh = settle − factor · x, with x the
/// [`settling_offset`] of the agent's own motion along the face and the goal's pull into it,
/// so that a robot sliding along a building, grazing it or pressed against it settles at
/// the same clearance `settle` (mapping.rs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShillRadius {
    /// Centre-to-surface distance at which a robot pulled toward a face settles, m.
    pub settle: f64,
    /// Calibration factor on the settling offset, 0..=1 (0: r0_sh = settle always).
    pub factor: f64,
    /// Shill speed v_sh, m/s.
    pub v_sh: f64,
    /// Sliding length L, m.
    pub l_slide: f64,
}

impl ShillRadius {
    /// The same r0_sh whatever the motion (the uncalibrated law of the spec).
    pub fn fixed(r0_sh: f64) -> Self {
        Self {
            settle: r0_sh,
            factor: 0.0,
            v_sh: 0.0,
            l_slide: 1.0,
        }
    }

    /// r0_sh at the shill of outward normal `normal` for an agent with velocity `vel` pulled
    /// by `pull` (the law passes its goal term before sliding).
    pub fn along(
        &self,
        vel: &Vector3<f64>,
        pull: &Vector3<f64>,
        normal: &Vector3<f64>,
        g: &ShillGains,
    ) -> f64 {
        if self.factor == 0.0 {
            return self.settle;
        }
        let v = Vector3::new(vel.x, vel.y, 0.0);
        let v_t = (v - normal * v.dot(normal)).norm();
        let pull = -pull.dot(normal);
        self.settle - self.factor * settling_offset(v_t, self.v_sh, pull, self.l_slide, g)
    }

    /// The largest r0_sh over all motions, m (`settle`: the offset and the factor are never
    /// negative).
    pub fn largest(&self) -> f64 {
        debug_assert!(self.factor >= 0.0, "a negative stand-off factor");
        self.settle
    }
}

/// Sum over shills s with v_is > vmax of C_sh (v_is − vmax) (v_s − xy(v_i)) / v_is, where
/// v_s = v_sh n_is, v_is = |xy(v_i) − v_s| and vmax = D(r_is − r0_sh; a_sh, p_sh), with
/// `r0_sh[k]` the radius of shill k.
pub fn shill_avoidance(
    vel: &Vector3<f64>,
    shills: &[Shill],
    r0_sh: &[f64],
    v_sh: f64,
    g: &ShillGains,
) -> Vector3<f64> {
    let v = Vector3::new(vel.x, vel.y, 0.0);
    let mut out = Vector3::zeros();
    for (s, r0) in shills.iter().zip(r0_sh) {
        let dv = s.normal * v_sh - v;
        let v_is = dv.norm();
        let vmax = braking_speed(s.distance - r0, g.a_sh, g.p_sh);
        if v_is > vmax {
            out += dv * (g.c_sh * (v_is - vmax) / v_is);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wall(distance: f64) -> Shill {
        Shill {
            distance,
            normal: Vector3::new(0.0, 1.0, 0.0),
        }
    }

    #[test]
    fn pushes_an_agent_at_rest_by_v_sh_minus_d_and_zero_outside_its_radius() {
        let g = ShillGains::default();
        let (r0, v_sh) = (1.0, 5.0);
        let v = shill_avoidance(&Vector3::zeros(), &[wall(2.0)], &[r0], v_sh, &g);
        let expect = v_sh - braking_speed(1.0, g.a_sh, g.p_sh);
        assert!((v.y - expect).abs() < 1e-12 && v.x == 0.0);
        let edge = r0 + stopping_distance(v_sh, g.a_sh, g.p_sh);
        let out = shill_avoidance(&Vector3::zeros(), &[wall(edge + 1e-6)], &[r0], v_sh, &g);
        assert_eq!(out, Vector3::zeros());
    }

    #[test]
    fn brakes_a_fast_approach_and_damps_motion_along_a_wall() {
        let g = ShillGains::default();
        // Flying at the wall (−y) at 8 m/s from 10 m: pushed back.
        let v = shill_avoidance(
            &Vector3::new(0.0, -8.0, 0.0),
            &[wall(10.0)],
            &[0.5],
            5.0,
            &g,
        );
        assert!(v.y > 0.0);
        // Fast along the wall, close: the tangential part is damped too.
        let t = shill_avoidance(&Vector3::new(6.0, 0.0, 0.0), &[wall(1.0)], &[0.5], 5.0, &g);
        assert!(t.x < 0.0 && t.y > 0.0);
        assert_eq!(
            shill_avoidance(&Vector3::zeros(), &[], &[], 5.0, &g),
            Vector3::zeros()
        );
    }

    #[test]
    fn the_settling_offset_balances_push_and_pull() {
        let l = 5.0;
        // Push and what sliding leaves of the pull at x, for the oracle.
        let balance = |x: f64, v_t: f64, v_sh: f64, pull: f64, g: &ShillGains| {
            let v_is = f64::hypot(v_t, v_sh);
            let push = g.c_sh * (v_is - braking_speed(x, g.a_sh, g.p_sh)) * v_sh / v_is;
            push - pull.max(0.0) * (x / l).min(1.0)
        };
        let unit = ShillGains::default();
        let strong = ShillGains { c_sh: 1.7, ..unit };
        for (v_t, v_sh, pull, g) in [
            (0.0, 3.0, 3.0, unit),   // pressed, square-root branch
            (2.0, 3.0, 2.1, unit),   // sliding
            (6.0, 8.0, 2.0, unit),   // fast, within L
            (8.0, 8.0, 0.5, unit),   // little pull: beyond L
            (0.0, 0.5, 3.0, unit),   // linear branch
            (2.0, 3.0, 2.1, strong), // C_sh counts
        ] {
            let x = settling_offset(v_t, v_sh, pull, l, &g);
            assert!(
                balance(x, v_t, v_sh, pull, &g).abs() < 1e-9,
                "{v_t} {v_sh} {pull}: x {x}"
            );
            // Bisection on the balance (the oracle) finds the same root.
            let reach = stopping_distance(f64::hypot(v_t, v_sh), g.a_sh, g.p_sh);
            let (mut lo, mut hi) = (0.0, reach);
            for _ in 0..200 {
                let m = 0.5 * (lo + hi);
                if balance(m, v_t, v_sh, pull, &g) > 0.0 {
                    lo = m
                } else {
                    hi = m
                }
            }
            assert!((x - lo).abs() < 1e-9, "{x} against {lo}");
        }
        let reach = stopping_distance(5.0, unit.a_sh, unit.p_sh);
        assert!(
            (settling_offset(3.0, 4.0, 0.0, l, &unit) - reach).abs() < 1e-12,
            "no pull"
        );
        assert_eq!(
            settling_offset(3.0, 4.0, -2.0, l, &unit),
            settling_offset(3.0, 4.0, 0.0, l, &unit),
            "a pull away from the face is none"
        );
        assert_eq!(settling_offset(0.0, 0.0, 1.0, l, &unit), 0.0);
        assert_eq!(
            settling_offset(3.0, 0.0, 1.0, l, &unit),
            0.0,
            "no shill speed"
        );
    }

    #[test]
    fn the_radius_follows_the_motion_along_the_face_and_the_pull_into_it() {
        let g = ShillGains::default();
        let r = ShillRadius {
            settle: 2.0,
            factor: 0.8,
            v_sh: 4.0,
            l_slide: 6.0,
        };
        let n = Vector3::new(0.0, 1.0, 0.0);
        let pressed = r.along(&Vector3::zeros(), &Vector3::new(0.0, -4.0, 0.0), &n, &g);
        let sliding = r.along(
            &Vector3::new(2.0, 0.0, 0.0),
            &Vector3::new(2.8, -2.8, 0.0),
            &n,
            &g,
        );
        let normal_only = r.along(
            &Vector3::new(0.0, -3.0, 1.0),
            &Vector3::new(0.0, -4.0, 0.0),
            &n,
            &g,
        );
        assert_eq!(
            pressed, normal_only,
            "the speed toward the face does not count"
        );
        assert!(sliding < pressed && pressed < r.largest());
        let x = settling_offset(0.0, 4.0, 4.0, 6.0, &g);
        assert!((pressed - (2.0 - 0.8 * x)).abs() < 1e-12);
        assert_eq!(
            ShillRadius::fixed(1.5).along(&Vector3::new(5.0, 0.0, 0.0), &-n, &n, &g),
            1.5
        );
    }
}
