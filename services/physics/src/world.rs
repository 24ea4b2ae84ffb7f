//! [`World`]: the team of robots, their flaws, contacts and sensing, advanced one control
//! tick at a time.

use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::contacts::{CollisionCounts, Contacts};
use crate::delay::DelayLine;
use crate::gps::GpsError;
use crate::mission::Mission;
use crate::neighbours::NeighbourGrid;
use crate::obstacles::ObstacleField;
use crate::point_mass::PointMass;
use crate::preset::FlawPreset;
use crate::quadrotor::{QuadrotorError, QuadrotorFleet, QuadrotorParams};
use crate::sensing::{self, Surroundings, TeamMeasures};
use crate::site::{Domain, Site};

/// Contact flag bits (same values as the `state` message's robot flags).
pub mod flags {
    /// Within r_coll of another robot.
    pub const ROBOT_CONTACT: u32 = 1;
    /// The body (radius r_body) touches an obstacle piece.
    pub const OBSTACLE_CONTACT: u32 = 2;
    /// On the ground.
    pub const GROUND_CONTACT: u32 = 4;
    /// Outside the site's domain.
    pub const OUTSIDE_SITE: u32 = 8;
}

/// Body radius r_body of a robot (spec/flocking.md section 3.5), m: an obstacle contact is a
/// body within this distance of a surface, and the clearance R[3] is measured from the body.
pub const R_BODY: f64 = 0.5;

/// Why a world cannot be built.
#[derive(Debug, Error, PartialEq)]
pub enum WorldError {
    /// A parameter is outside what the model supports.
    #[error("{field} = {value}: {allowed}")]
    Parameter {
        /// Which parameter.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What is allowed.
        allowed: &'static str,
    },
    /// The start grid puts robots where they cannot start (in contact at tick 0).
    #[error(
        "the start formation of {robots} robots at spacing {spacing} m around {start:?} puts \
         {problems}; allowed: every robot inside the site, clear of the buildings (body radius \
         {r_body} m) and the ground, and at least r_coll = {r_coll} m from every other (change \
         scenario.robots, scenario.spacing or scenario.start)",
        r_body = R_BODY
    )]
    StartFormation {
        /// Number of robots.
        robots: usize,
        /// Spacing of the grid, m.
        spacing: f64,
        /// Centre of the grid, m.
        start: [f64; 3],
        /// Contact distance between robots, m.
        r_coll: f64,
        /// Which robots, and what is wrong with them.
        problems: String,
    },
}

/// Everything a world is built from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorldConfig {
    /// Number of robots N.
    pub robots: usize,
    /// Centre of the start formation, m.
    pub start: [f64; 3],
    /// Spacing of the start grid, m.
    pub spacing: f64,
    /// Control tick, s.
    pub tick_s: f64,
    /// The agent model's flaws.
    pub flaws: FlawPreset,
    /// Seed of every random draw.
    pub seed: u64,
}

/// What one robot reports in a tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotSnapshot {
    /// True position, m.
    pub pos: [f64; 3],
    /// True velocity, m/s.
    pub vel: [f64; 3],
    /// Own measurement of the position (GPS error), m.
    pub meas_pos: [f64; 3],
    /// Own measurement of the velocity, m/s.
    pub meas_vel: [f64; 3],
    /// Measurement as neighbours receive it (t_del old), m.
    pub shared_pos: [f64; 3],
    /// Velocity as neighbours receive it, m/s.
    pub shared_vel: [f64; 3],
    /// Contact flags ([`flags`]).
    pub flags: u32,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Measured {
    pos: Vector3<f64>,
    vel: Vector3<f64>,
}

/// The simulated team.
#[derive(Debug, Clone)]
pub struct World {
    cfg: WorldConfig,
    robots: Vec<PointMass>,
    gps: Vec<GpsError>,
    shared: DelayLine<Vec<Measured>>,
    contacts: Contacts,
    field: ObstacleField,
    domain: Option<Domain>,
    mission: Mission,
    grid: NeighbourGrid,
    measures: TeamMeasures,
    brute_force: bool,
    /// Rigid-body quadrotors in place of the point-mass model, when chosen.
    fleet: Option<QuadrotorFleet>,
    rng: ChaCha8Rng,
    tick: u64,
}

fn to3(v: &Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

impl World {
    /// A world at tick 0 in open terrain (no obstacles, no targets, no bounds): robots at
    /// rest on a square grid around `start`.
    pub fn new(cfg: WorldConfig) -> Result<Self, WorldError> {
        let positions = grid(cfg.robots, cfg.start, cfg.spacing);
        let w = Self::with_robots(
            cfg,
            positions.into_iter().map(PointMass::at).collect(),
            0,
            None,
        )?;
        w.check_start()?;
        Ok(w)
    }

    /// A world at tick 0 over `site`: robots at rest on a square grid around `cfg.start`
    /// (normally the site's start area), contacts with its obstacles and ground, its
    /// targets to visit.
    pub fn on_site(cfg: WorldConfig, site: &Site) -> Result<Self, WorldError> {
        let positions = grid(cfg.robots, cfg.start, cfg.spacing);
        let w = Self::with_robots(
            cfg,
            positions.into_iter().map(PointMass::at).collect(),
            0,
            Some(site),
        )?;
        w.check_start()?;
        Ok(w)
    }

    /// Refuses a start in contact: a robot outside the site, touching a building or the
    /// ground, or closer than r_coll to another (the contact rule of every tick, at tick 0).
    fn check_start(&self) -> Result<(), WorldError> {
        const SHOWN: usize = 5;
        let which = |bit: u32| -> Vec<usize> {
            let f = self.contacts.flags();
            (0..f.len()).filter(|&i| f[i] & bit != 0).collect()
        };
        let list = |ids: &[usize]| {
            let mut s: Vec<String> = ids.iter().take(SHOWN).map(|i| i.to_string()).collect();
            if ids.len() > SHOWN {
                s.push(format!("and {} more", ids.len() - SHOWN));
            }
            s.join(", ")
        };
        let mut problems = Vec::new();
        for (bit, what) in [
            (flags::OUTSIDE_SITE, "outside the site"),
            (flags::OBSTACLE_CONTACT, "in or touching a building"),
            (flags::GROUND_CONTACT, "on or under the ground"),
        ] {
            let ids = which(bit);
            if !ids.is_empty() {
                problems.push(format!("robots {} {what}", list(&ids)));
            }
        }
        let pairs = self.contacts.pairs();
        if !pairs.is_empty() {
            let shown: Vec<String> = pairs
                .iter()
                .take(SHOWN)
                .map(|(a, b)| format!("{a} and {b}"))
                .collect();
            problems.push(format!(
                "{} pairs closer than r_coll ({}{})",
                pairs.len(),
                shown.join(", "),
                if pairs.len() > SHOWN { ", ..." } else { "" }
            ));
        }
        if problems.is_empty() {
            return Ok(());
        }
        Err(WorldError::StartFormation {
            robots: self.cfg.robots,
            spacing: self.cfg.spacing,
            start: self.cfg.start,
            r_coll: self.cfg.flaws.r_coll,
            problems: problems.join("; "),
        })
    }

    /// A world resumed at `tick` from known true states (a restarted physics process), over
    /// `site` or in open terrain. The random streams restart from (seed, tick); the delay
    /// line starts full of the current measurement.
    pub fn resume(
        cfg: WorldConfig,
        tick: u64,
        states: &[([f64; 3], [f64; 3])],
        site: Option<&Site>,
    ) -> Result<Self, WorldError> {
        let robots = states
            .iter()
            .map(|(p, v)| PointMass {
                pos: Vector3::from(*p),
                vel: Vector3::from(*v),
                acc: Vector3::zeros(),
            })
            .collect();
        Self::with_robots(
            WorldConfig {
                robots: states.len(),
                ..cfg
            },
            robots,
            tick,
            site,
        )
    }

    fn with_robots(
        cfg: WorldConfig,
        robots: Vec<PointMass>,
        tick: u64,
        site: Option<&Site>,
    ) -> Result<Self, WorldError> {
        let check = |field: &'static str, value: f64, ok: bool, allowed: &'static str| {
            if ok && value.is_finite() {
                Ok(())
            } else {
                Err(WorldError::Parameter {
                    field,
                    value,
                    allowed,
                })
            }
        };
        check(
            "robots",
            cfg.robots as f64,
            (1..=1024).contains(&cfg.robots),
            "1..=1024",
        )?;
        check(
            "tick_s",
            cfg.tick_s,
            cfg.tick_s >= cfg.flaws.dt && cfg.tick_s <= 1.0,
            "dt..=1 s",
        )?;
        check("dt", cfg.flaws.dt, cfg.flaws.dt > 0.0, "> 0")?;
        check("tau", cfg.flaws.tau, cfg.flaws.tau > 0.0, "> 0")?;
        check("tau_z", cfg.flaws.tau_z, cfg.flaws.tau_z > 0.0, "> 0")?;
        check("t_del", cfg.flaws.t_del, cfg.flaws.t_del >= 0.0, ">= 0")?;
        check("spacing", cfg.spacing, cfg.spacing > 0.0, "> 0")?;
        let n = robots.len();
        let delay_ticks = (cfg.flaws.t_del / cfg.tick_s).round() as usize;
        let rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ tick.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let mut w = Self {
            robots,
            gps: vec![GpsError::default(); n],
            shared: DelayLine::new(delay_ticks, Vec::new()),
            contacts: Contacts::new(n),
            field: site.map_or_else(
                || ObstacleField::new(&Site::open(1.0, [0.0; 3])),
                ObstacleField::new,
            ),
            domain: site.map(|s| s.domain),
            mission: Mission::new(site.map_or(&[][..], |s| &s.targets[..])),
            grid: NeighbourGrid::new(),
            measures: TeamMeasures {
                spacing: 0.0,
                clearance: f64::INFINITY,
            },
            brute_force: false,
            fleet: None,
            rng,
            tick,
            cfg,
        };
        let now = w.measure();
        w.shared = DelayLine::new(delay_ticks, now.clone());
        w.shared.push(now);
        w.observe();
        Ok(w)
    }

    fn measure(&self) -> Vec<Measured> {
        self.robots
            .iter()
            .zip(&self.gps)
            .map(|(r, g)| Measured {
                pos: r.pos + Vector3::new(g.pos[0], g.pos[1], 0.0),
                vel: r.vel + Vector3::new(g.vel[0], g.vel[1], 0.0),
            })
            .collect()
    }

    /// Advances one control tick with the desired velocities `v_d` held constant (zero-order
    /// hold), then refreshes GPS, the delay line and the contacts.
    pub fn advance(&mut self, v_d: &[[f64; 3]]) {
        let p = self.cfg.flaws;
        let steps = p.substeps(self.cfg.tick_s);
        if let Some(fleet) = &mut self.fleet {
            // The controller sees v + the GPS velocity error, as the point mass's v̂.
            let errors: Vec<[f64; 3]> =
                self.gps.iter().map(|g| [g.vel[0], g.vel[1], 0.0]).collect();
            fleet.advance_measured(v_d, &errors, self.cfg.tick_s);
            for (r, q) in self.robots.iter_mut().zip(fleet.point_masses()) {
                *r = q;
            }
        }
        for _ in 0..steps * usize::from(self.fleet.is_none()) {
            for (i, r) in self.robots.iter_mut().enumerate() {
                let cmd = v_d
                    .get(i)
                    .map(|v| Vector3::from(*v))
                    .unwrap_or_else(Vector3::zeros);
                let g = self.gps[i];
                r.step(
                    &cmd,
                    &Vector3::new(g.vel[0], g.vel[1], 0.0),
                    &p,
                    &mut self.rng,
                );
            }
        }
        for g in &mut self.gps {
            g.advance(self.cfg.tick_s, p.gps_sigma, p.gps_tau, &mut self.rng);
        }
        let now = self.measure();
        self.shared.push(now);
        self.tick += 1;
        self.observe();
    }

    /// Flies rigid-body quadrotors (spec/flocking.md section 5) from the robots' current
    /// positions on, in place of the point-mass model; the flaws' GPS error and delay line
    /// still apply, the point mass's outer noise does not (wind is the quadrotor's
    /// disturbance).
    pub fn use_quadrotors(&mut self, params: &QuadrotorParams) -> Result<(), QuadrotorError> {
        let starts: Vec<[f64; 3]> = self.robots.iter().map(|r| to3(&r.pos)).collect();
        self.fleet = Some(QuadrotorFleet::new(&starts, params)?);
        Ok(())
    }

    /// Measures neighbours, clearances and contacts by checking every pair and every obstacle
    /// (O(N²), the reference for tests and benchmarks) instead of through the grids, from the
    /// next tick on. The results are the same.
    pub fn use_brute_force(&mut self, on: bool) {
        self.brute_force = on;
    }

    /// Contacts, the team measures and the mission bookkeeping of the current state.
    fn observe(&mut self) {
        let r_coll = self.cfg.flaws.r_coll;
        let (robots, field) = (&self.robots, &self.field);
        if self.brute_force {
            let xy: Vec<[f64; 2]> = robots.iter().map(|r| [r.pos.x, r.pos.y]).collect();
            self.measures.spacing = crate::neighbours::mean_nearest_brute(&xy);
            let clearances = robots.iter().map(|r| {
                field
                    .nearest_brute(&r.pos)
                    .map_or(f64::INFINITY, |o| o.distance - R_BODY)
            });
            self.measures.clearance =
                self.contacts
                    .update(robots, clearances, self.domain.as_ref(), |out| {
                        crate::contacts::pairs_brute(robots, r_coll, out)
                    });
        } else {
            self.grid.rebuild(robots.iter().map(|r| [r.pos.x, r.pos.y]));
            self.measures.spacing = self.grid.mean_nearest();
            let clearances = robots.iter().map(|r| {
                field
                    .nearest(&r.pos)
                    .map_or(f64::INFINITY, |o| o.distance - R_BODY)
            });
            let grid = &self.grid;
            self.measures.clearance =
                self.contacts
                    .update(robots, clearances, self.domain.as_ref(), |out| {
                        crate::contacts::pairs_grid(robots, grid, r_coll, out)
                    });
        }
        let n = self.robots.len().max(1) as f64;
        let c = self.robots.iter().map(|r| r.pos).sum::<Vector3<f64>>() / n;
        self.mission.update(&c, self.tick as f64 * self.cfg.tick_s);
    }

    /// The current tick k.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Simulated time k * tick, s.
    pub fn sim_time(&self) -> f64 {
        self.tick as f64 * self.cfg.tick_s
    }

    /// Number of robots.
    pub fn len(&self) -> usize {
        self.robots.len()
    }

    /// True when the team is empty (never, for a valid config).
    pub fn is_empty(&self) -> bool {
        self.robots.is_empty()
    }

    /// Contact events so far, all kinds together (a pair or a robot entering contact).
    pub fn collision_events(&self) -> u64 {
        self.contacts.counts().total()
    }

    /// Contact events so far by kind.
    pub fn collisions(&self) -> CollisionCounts {
        self.contacts.counts()
    }

    /// Targets visited so far and when.
    pub fn mission(&self) -> &Mission {
        &self.mission
    }

    /// Mean nearest-neighbour distance and smallest clearance of the current state.
    pub fn measures(&self) -> TeamMeasures {
        self.measures
    }

    /// The robots' true states.
    pub fn robots(&self) -> &[PointMass] {
        &self.robots
    }

    /// Per-robot report of the current tick.
    pub fn snapshots(&self) -> impl Iterator<Item = RobotSnapshot> + '_ {
        let now = self.measure();
        let shared = self.shared.oldest().clone();
        self.robots.iter().enumerate().map(move |(i, r)| {
            let s = shared.get(i).copied().unwrap_or(now[i]);
            RobotSnapshot {
                pos: to3(&r.pos),
                vel: to3(&r.vel),
                meas_pos: to3(&now[i].pos),
                meas_vel: to3(&now[i].vel),
                shared_pos: to3(&s.pos),
                shared_vel: to3(&s.vel),
                flags: self.contacts.flags()[i],
            }
        })
    }

    /// Behaviour R (normalised) and feature vector I of the current tick.
    pub fn sensed(&self) -> ([f64; 4], [f64; 20]) {
        let n = self.robots.len().max(1) as f64;
        let c = self.robots.iter().map(|r| r.pos).sum::<Vector3<f64>>() / n;
        let around = Surroundings {
            field: &self.field,
            target: self.mission.nearest_unvisited(&c),
        };
        sensing::sense(&self.robots, &self.measures, &around)
    }
}

/// `n` positions on a square grid of `spacing`, centred on `start`.
pub fn grid(n: usize, start: [f64; 3], spacing: f64) -> Vec<Vector3<f64>> {
    let side = (n as f64).sqrt().ceil() as usize;
    let offset = (side as f64 - 1.0) * spacing / 2.0;
    (0..n)
        .map(|i| {
            let (row, col) = (i / side, i % side);
            Vector3::new(
                start[0] + col as f64 * spacing - offset,
                start[1] + row as f64 * spacing - offset,
                start[2],
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> WorldConfig {
        WorldConfig {
            robots: 5,
            start: [50.0, 50.0, 10.0],
            spacing: 3.0,
            tick_s: 0.05,
            flaws: FlawPreset::airsim(),
            seed: 42,
        }
    }

    #[test]
    fn same_seed_same_trajectory() {
        let mut a = World::new(cfg()).unwrap();
        let mut b = World::new(cfg()).unwrap();
        let cmd = vec![[1.0, 0.5, 0.0]; 5];
        for _ in 0..200 {
            a.advance(&cmd);
            b.advance(&cmd);
        }
        let sa: Vec<_> = a.snapshots().collect();
        let sb: Vec<_> = b.snapshots().collect();
        assert_eq!(sa, sb);
        let mut c = World::new(WorldConfig { seed: 43, ..cfg() }).unwrap();
        for _ in 0..200 {
            c.advance(&cmd);
        }
        assert_ne!(sa, c.snapshots().collect::<Vec<_>>());
    }

    #[test]
    fn neighbours_see_a_delayed_measurement() {
        let mut w = World::new(WorldConfig {
            flaws: FlawPreset {
                gps_sigma: 0.0,
                sigma_out: 0.0,
                ..FlawPreset::airsim()
            },
            ..cfg()
        })
        .unwrap();
        for _ in 0..50 {
            w.advance(&[[2.0, 0.0, 0.0]; 5]);
        }
        let s = w.snapshots().next().unwrap();
        // t_del = 0.1 s = 2 ticks at ~2 m/s: the shared position lags by about 0.2 m.
        let lag = s.pos[0] - s.shared_pos[0];
        assert!(lag > 0.15 && lag < 0.25, "lag {lag}");
    }

    #[test]
    fn robots_closer_than_r_coll_count_one_event() {
        let mut c = cfg();
        c.robots = 2;
        c.spacing = 0.5;
        let e = World::new(c.clone()).unwrap_err().to_string();
        assert!(e.contains("1 pairs closer than r_coll (0 and 1)"), "{e}");
        // Resumed in contact (a restart mid-run may be): counted, not refused.
        let states: Vec<_> = grid(2, c.start, 0.5)
            .iter()
            .map(|p| ([p.x, p.y, p.z], [0.0; 3]))
            .collect();
        let w = World::resume(c, 0, &states, None).unwrap();
        assert_eq!(w.collision_events(), 1);
        assert!(w.snapshots().all(|s| s.flags & flags::ROBOT_CONTACT != 0));
    }

    #[test]
    fn bad_parameters_are_refused() {
        assert!(matches!(
            World::new(WorldConfig { robots: 0, ..cfg() }),
            Err(WorldError::Parameter {
                field: "robots",
                ..
            })
        ));
        assert!(World::new(WorldConfig {
            tick_s: f64::NAN,
            ..cfg()
        })
        .is_err());
    }
}
