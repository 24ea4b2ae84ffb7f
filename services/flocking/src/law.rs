//! The desired-velocity law: every term of spec/flocking.md section 3, summed and capped, in
//! the order of section 3.7 (shills, then the sliding-corrected goal term, then the others).

use nalgebra::Vector3;

use crate::airspace::{Airspace, Shill};
use crate::alignment::{alignment, AlignmentGains};
use crate::attraction::attraction;
use crate::cap::cap;
use crate::goal::{goal_velocity, slide};
use crate::grid::{brute_force, Near, NeighbourGrid, Search};
use crate::height::{height_keeping, HeightGains};
use crate::mapping::{Calibration, Setpoints};
use crate::preference::HumanPreference;
use crate::repulsion::{repulsion, P_REP};
use crate::shill::{shill_avoidance, ShillGains};

/// Constants of the law that are not mapped from H (defaults: spec/flocking.md section 7).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    /// Repulsion gain p_rep, 1/s.
    pub p_rep: f64,
    /// Communication range r_c, m: farther neighbours are not seen.
    pub r_c: f64,
    /// Only the k nearest neighbours within r_c are used ([SL] k = 10).
    pub k_nearest: usize,
    /// Attraction dead band b_att, m.
    pub b_att: f64,
    /// p_att / p_rep.
    pub p_att_ratio: f64,
    /// v_att_max / h_v.
    pub att_cap_ratio: f64,
    /// Alignment constants.
    pub alignment: AlignmentGains,
    /// Shill constants.
    pub shill: ShillGains,
    /// v_sh / h_v (k_sh).
    pub k_sh: f64,
    /// Vehicle radius r_body, m.
    pub r_body: f64,
    /// Height-keeping constants.
    pub height: HeightGains,
    /// Communication delay t_del, s: sets the sliding length and how far a neighbour's
    /// shared state is extrapolated.
    pub t_del: f64,
    /// Extrapolate neighbours by t_del along their shared velocity (project decision:
    /// without it the delayed image of the flock drags every agent backwards).
    pub predict: bool,
    /// The preference calibration.
    pub calibration: Calibration,
    /// Side of a neighbour-grid cell, m.
    pub grid_cell: f64,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            p_rep: P_REP,
            r_c: 100.0,
            k_nearest: 10,
            b_att: 1.0,
            p_att_ratio: 0.2,
            att_cap_ratio: 0.5,
            alignment: AlignmentGains::default(),
            shill: ShillGains::default(),
            k_sh: 1.0,
            r_body: 0.5,
            height: HeightGains::default(),
            t_del: 0.1,
            predict: true,
            calibration: Calibration::default(),
            grid_cell: 5.0,
        }
    }
}

/// A position and a velocity (own measurement, or what a neighbour shared).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Kinematics {
    /// Position, m.
    pub pos: Vector3<f64>,
    /// Velocity, m/s.
    pub vel: Vector3<f64>,
}

/// The current waypoint w of the route.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Goal {
    /// The waypoint, m (its height is not used: height follows h_z).
    pub point: Vector3<f64>,
    /// Brake toward it on the braking curve (the route's last waypoint); intermediate
    /// waypoints are flown through at v_flock (project decision, so that the flock does not
    /// slow down at every corner).
    pub brake: bool,
}

impl Goal {
    /// The last waypoint of a route (brake toward it).
    pub fn stop_at(point: Vector3<f64>) -> Self {
        Self { point, brake: true }
    }
}

/// The terms of one agent's desired velocity, before the cap.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Terms {
    /// v_flock after obstacle sliding.
    pub flock: Vector3<f64>,
    /// v_rep after obstacle sliding (project decision: neighbours must not push an agent
    /// into a building either).
    pub rep: Vector3<f64>,
    /// v_att after obstacle sliding.
    pub att: Vector3<f64>,
    /// v_ali.
    pub ali: Vector3<f64>,
    /// v_saf.
    pub saf: Vector3<f64>,
    /// v_hei.
    pub hei: Vector3<f64>,
}

impl Terms {
    /// ṽ: the sum of the terms.
    pub fn sum(&self) -> Vector3<f64> {
        self.flock + self.rep + self.att + self.ali + self.saf + self.hei
    }
}

/// Scratch buffers reused across agents.
#[derive(Debug, Default)]
struct Scratch {
    near: Vec<Near>,
    shills: NearShills,
}

/// The shills near one agent and their radii r0_sh, buffers reused across agents.
#[derive(Debug, Default)]
pub struct NearShills {
    shills: Vec<Shill>,
    radii: Vec<f64>,
}

/// What every agent's update shares: the set-points of H, the site and the constants.
#[derive(Debug, Clone, Copy)]
pub struct Context<'a> {
    /// Set-points from H.
    pub set: &'a Setpoints,
    /// Obstacles and walls.
    pub site: &'a Airspace,
    /// Constants.
    pub params: &'a Params,
}

/// The terms for agent `i` with own state `me`, neighbour set `near` (indices into `shared`).
pub fn agent_terms(
    me: &Kinematics,
    shared: &[Kinematics],
    near: &[Near],
    waypoint: Option<Goal>,
    ctx: &Context,
    near_shills: &mut NearShills,
) -> Terms {
    let (set, site, params) = (ctx.set, ctx.site, ctx.params);
    let speed = me.vel.xy().norm();
    // A building is ignored above its roof + r0_sh (the largest r0_sh of any motion).
    let above = set.r0_sh.largest();
    let NearShills { shills, radii } = near_shills;
    site.shills(&me.pos, set.shill_range(speed, params), above, shills);
    let v_goal = match waypoint {
        Some(g) if g.brake => goal_velocity(&me.pos, &g.point, set.v_flock),
        Some(g) => match Vector3::new(g.point.x - me.pos.x, g.point.y - me.pos.y, 0.0)
            .try_normalize(1e-9)
        {
            Some(u) => u * set.v_flock,
            None => Vector3::zeros(),
        },
        // No waypoint: [V18] self-propulsion along the own heading (at rest: none).
        None => match Vector3::new(me.vel.x, me.vel.y, 0.0).try_normalize(1e-9) {
            Some(u) => u * set.v_flock,
            None => Vector3::zeros(),
        },
    };
    let pos = |n: &Near| shared[n.index].pos;
    let v_rep = repulsion(&me.pos, near.iter().map(pos), set.r0_rep, params.p_rep);
    let v_att = attraction(
        &me.pos,
        near.iter().map(pos),
        set.r0_att,
        params.r_c,
        set.p_att,
        set.v_att_max,
    );
    // r0_sh of each shill, from the own motion along its face and the goal's pull into it.
    // (The pull of goal, repulsion and attraction together predicted the settled clearance
    // worse: between approaches at one speed it spread by up to 0.56 m, the goal's by up to
    // 0.09 m; tests/flocking_calibration.rs also flies along a face with no pull at all.)
    radii.clear();
    radii.extend(
        shills
            .iter()
            .map(|s| set.r0_sh.along(&me.vel, &v_goal, &s.normal, &params.shill)),
    );
    let (shills, r0) = (&shills[..], &radii[..]);
    Terms {
        flock: slide(v_goal, shills, r0, set.l_slide),
        rep: slide(v_rep, shills, r0, set.l_slide),
        att: slide(v_att, shills, r0, set.l_slide),
        ali: alignment(
            &me.pos,
            &me.vel,
            near.iter()
                .map(|n| (shared[n.index].pos, shared[n.index].vel)),
            &params.alignment,
        ),
        saf: shill_avoidance(&me.vel, shills, r0, set.v_sh, &params.shill),
        hei: height_keeping(me.pos.z, set.z_t, &params.height),
    }
}

/// Desired velocity v_d of every robot (section 3.7 steps 2–4). `own[i]` is robot i's own
/// measured state, `shared[j]` what the others receive of robot j; `waypoint` the current goal.
pub fn desired_velocities(
    own: &[Kinematics],
    shared: &[Kinematics],
    waypoint: Option<Goal>,
    pref: &HumanPreference,
    site: &Airspace,
    params: &Params,
    search: Search,
) -> Vec<Vector3<f64>> {
    let set = Setpoints::of(pref, params);
    let lead = if params.predict { params.t_del } else { 0.0 };
    let shared: Vec<Kinematics> = shared
        .iter()
        .map(|s| Kinematics {
            pos: s.pos + s.vel * lead,
            vel: s.vel,
        })
        .collect();
    let shared = &shared[..];
    let points: Vec<Vector3<f64>> = shared.iter().map(|s| s.pos).collect();
    let grid = (search == Search::Grid).then(|| NeighbourGrid::new(&points, params.grid_cell));
    let mut scratch = Scratch::default();
    own.iter()
        .enumerate()
        .map(|(i, me)| {
            match &grid {
                Some(g) => g.nearest(
                    i,
                    &me.pos,
                    &points,
                    params.k_nearest,
                    params.r_c,
                    &mut scratch.near,
                ),
                None => brute_force(
                    i,
                    &me.pos,
                    &points,
                    params.k_nearest,
                    params.r_c,
                    &mut scratch.near,
                ),
            }
            let ctx = Context {
                set: &set,
                site,
                params,
            };
            let t = agent_terms(
                me,
                shared,
                &scratch.near,
                waypoint,
                &ctx,
                &mut scratch.shills,
            );
            cap(t.sum(), set.v_cap)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::airspace::ConvexObstacle;
    use rand::{Rng, SeedableRng};

    fn still(p: [f64; 3]) -> Kinematics {
        Kinematics {
            pos: Vector3::from(p),
            vel: Vector3::zeros(),
        }
    }

    #[test]
    fn a_pair_too_close_is_pushed_apart_and_capped() {
        let own = vec![still([0.0, 0.0, 10.0]), still([0.5, 0.0, 10.0])];
        let pref = HumanPreference {
            inner: 5.0,
            height: 10.0,
            speed: 3.0,
            safety: 0.0,
        };
        let p = Params {
            calibration: Calibration::spec(),
            ..Params::default()
        };
        let v = desired_velocities(&own, &own, None, &pref, &Airspace::open(), &p, Search::Grid);
        assert!(v[0].x < 0.0 && v[1].x > 0.0);
        assert!((v[0].norm() - 3.0).abs() < 1e-12, "capped at h_v");
    }

    #[test]
    fn neighbours_beyond_r_c_are_ignored_and_height_is_kept() {
        let own = vec![still([0.0, 0.0, 10.0]), still([1.0, 0.0, 10.0])];
        let pref = HumanPreference {
            height: 10.0,
            ..Default::default()
        };
        let p = Params {
            r_c: 0.5,
            ..Default::default()
        };
        let v = desired_velocities(&own, &own, None, &pref, &Airspace::open(), &p, Search::Grid);
        assert_eq!(v[0], Vector3::zeros());
        let low = vec![still([0.0, 0.0, 4.0])];
        let v = desired_velocities(&low, &low, None, &pref, &Airspace::open(), &p, Search::Grid);
        assert_eq!(v[0], Vector3::new(0.0, 0.0, 3.0), "climbs at v_z_max");
    }

    #[test]
    fn goal_pull_into_a_building_slides_along_it() {
        let site = Airspace::new(
            &[ConvexObstacle::cuboid(
                [0.0, 0.0, 15.0],
                [50.0, 5.0, 15.0],
                0.0,
            )],
            None,
        )
        .unwrap();
        // Agent 1 m outside the r0_sh of the +y face, goal straight through the building
        // and a little to the side.
        let me = still([3.0, 7.0, 10.0]);
        let pref = HumanPreference {
            height: 10.0,
            safety: 1.5,
            ..Default::default()
        };
        let p = Params::default();
        let set = Setpoints::of(&pref, &p);
        let t = agent_terms(
            &me,
            &[me],
            &[],
            Some(Goal::stop_at(Vector3::new(30.0, -100.0, 10.0))),
            &Context {
                set: &set,
                site: &site,
                params: &p,
            },
            &mut NearShills::default(),
        );
        assert!(t.flock.x > 0.0, "tangential part kept");
        assert!(t.saf.y > 0.0, "shill pushes out");
        assert!(
            t.sum().y > -1.0,
            "barely any pull into the wall: {:?}",
            t.sum()
        );
    }

    #[test]
    fn grid_and_brute_force_give_identical_velocities() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let n = 400;
        let mk = |rng: &mut rand_chacha::ChaCha8Rng| Kinematics {
            pos: Vector3::new(
                rng.random_range(0.0..120.0),
                rng.random_range(0.0..120.0),
                rng.random_range(5.0..15.0),
            ),
            vel: Vector3::new(
                rng.random_range(-4.0..4.0),
                rng.random_range(-4.0..4.0),
                0.0,
            ),
        };
        let own: Vec<Kinematics> = (0..n).map(|_| mk(&mut rng)).collect();
        let shared: Vec<Kinematics> = own
            .iter()
            .map(|k| Kinematics {
                pos: k.pos + Vector3::new(0.1, -0.1, 0.0),
                vel: k.vel,
            })
            .collect();
        let site = Airspace::new(
            &[ConvexObstacle::cuboid(
                [60.0, 60.0, 10.0],
                [8.0, 3.0, 10.0],
                0.4,
            )],
            Some([0.0, 0.0, 120.0, 120.0]),
        )
        .unwrap();
        let pref = HumanPreference::default();
        let w = Some(Goal::stop_at(Vector3::new(200.0, 50.0, 10.0)));
        let p = Params::default();
        let a = desired_velocities(&own, &shared, w, &pref, &site, &p, Search::Grid);
        let b = desired_velocities(&own, &shared, w, &pref, &site, &p, Search::BruteForce);
        assert_eq!(a, b);
    }
}
