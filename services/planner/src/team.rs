//! One planning period for the team: the tour over the mission's remaining targets, the A*
//! waypoints to the next two, per-segment speed limits, the IRIS region around the team and
//! the preference bounds they imply (design.md: the planner process; spec/flocking.md 3.5).

use mpl_flocking::HumanPreference;
use mpl_physics::site::Site;
use nalgebra::{DMatrix, DVector, Matrix3};

use crate::astar::PathError;
use crate::feasibility::{max_inner_distance, speed_limit, ShillBraking};
use crate::iris::{self, BoxObstacle, Problem};
use crate::occupancy::{MarginCache, Occupancy, OccupancyConfig};
use crate::route::{plan_route, Route};

/// Vehicle radius r_body, m (spec/flocking.md 3.5).
pub const R_BODY: f64 = 0.5;
/// The largest safety distance of the preference range, m: "no bound".
pub const SAFETY_TOP: f64 = 3.0;
/// The top of the speed range, m/s: a passage that allows more gets no limit.
pub const SPEED_TOP: f64 = 8.0;
/// Most waypoints of a plan (the `plan` message's capacity).
pub const MAX_WAYPOINTS: usize = 64;

/// How the team planner plans.
#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    /// A* grid cell, m.
    pub cell: f64,
    /// Obstacles within this horizontal distance of the team bound its region, m.
    pub region_radius: f64,
    /// IRIS options (fewer iterations than the offline default: the planner runs every period).
    pub iris: iris::Options,
    /// Shill braking constants for the speed limits.
    pub braking: ShillBraking,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            cell: 2.0,
            region_radius: 60.0,
            iris: iris::Options {
                iteration_limit: 10,
                keep_seed: true,
                ..Default::default()
            },
            braking: ShillBraking::default(),
        }
    }
}

/// The IRIS region of a plan in the `plan` message's form.
#[derive(Debug, Clone, PartialEq)]
pub struct RegionView {
    /// Faces (a, b) of {x : a·x <= b}.
    pub faces: Vec<([f64; 3], f64)>,
    /// Centre d of the inscribed ellipsoid, m.
    pub center: [f64; 3],
    /// Matrix C of the inscribed ellipsoid {C u + d : |u| <= 1}, row-major.
    pub c: [[f64; 3]; 3],
}

/// One period's plan.
#[derive(Debug, Clone, PartialEq)]
pub struct TeamPlan {
    /// Waypoints w, m (the A* path to the next target, then on to the target after it).
    pub waypoints: Vec<[f64; 3]>,
    /// Speed limit of the segment ending at each waypoint, m/s (0 = none).
    pub speed_limit: Vec<f64>,
    /// The free region around the team (None when IRIS could not run; see `notes`).
    pub region: Option<RegionView>,
    /// Largest inner distance whose formation fits the region, m (0 = no bound).
    pub max_inner: f64,
    /// Largest safety distance the path's clearance allows, m.
    pub max_safety: f64,
    /// The site target the waypoints lead to (None: every target is visited).
    pub target: Option<usize>,
    /// Why a part of the plan fell back (no path, no region, a moved goal).
    pub notes: Vec<String>,
}

/// Plans for the team over one site, keeping the occupancy grid while the margin holds.
#[derive(Debug, Clone)]
pub struct TeamPlanner {
    site: Site,
    config: Config,
    grid: Option<Occupancy>,
    /// Built on the first change of margin: the grids of the whole safety range.
    margins: Option<MarginCache>,
}

/// A route's waypoints at the wanted height, its speed limits and its narrowest half width.
struct Leg {
    waypoints: Vec<[f64; 3]>,
    speed_limit: Vec<f64>,
    half_width: f64,
    note: Option<String>,
    route: Route,
}

impl TeamPlanner {
    /// A planner over `site`.
    pub fn new(site: Site, config: Config) -> Self {
        Self {
            site,
            config,
            grid: None,
            margins: None,
        }
    }

    /// The site planned over.
    pub fn site(&self) -> &Site {
        &self.site
    }

    /// The occupancy grid for safety distance `h_s` (rebuilt when the margin changes: from
    /// the site the first time, then from a [`MarginCache`] of the safety range).
    fn grid(&mut self, h_s: f64) -> &Occupancy {
        let want = OccupancyConfig::for_safety(h_s, self.config.cell);
        match &self.grid {
            None => self.grid = Some(Occupancy::from_site(&self.site, want)),
            Some(g) if g.margin() != want.margin => {
                let cell = self.config.cell;
                let site = &self.site;
                let cache = self
                    .margins
                    .get_or_insert_with(|| MarginCache::new(site, cell, SAFETY_TOP + R_BODY));
                self.grid = Some(
                    cache
                        .grid(want.margin)
                        .unwrap_or_else(|| Occupancy::from_site(site, want)),
                );
            }
            Some(_) => {}
        }
        self.grid.as_ref().expect("just built")
    }

    /// The plan for a team at `team` (measured positions) with targets `visited` (bit j:
    /// target j) and preference `pref`.
    pub fn plan(&mut self, team: &[[f64; 3]], visited: u64, pref: &HumanPreference) -> TeamPlan {
        let n = team.len().max(1) as f64;
        let c = team.iter().fold([0.0; 3], |a, p| {
            [a[0] + p[0] / n, a[1] + p[1] / n, a[2] + p[2] / n]
        });
        let mut notes = Vec::new();
        let (region, max_inner) = match self.region(c, team.len()) {
            Ok((r, inner)) => (Some(r), inner),
            Err(e) => {
                notes.push(format!("no region: {e}"));
                (None, 0.0)
            }
        };
        let mut plan = TeamPlan {
            waypoints: Vec::new(),
            speed_limit: Vec::new(),
            region,
            max_inner,
            max_safety: SAFETY_TOP,
            target: None,
            notes,
        };
        // Fly the path at the lower of the present and the wanted altitude: a climbing flock
        // is still low.
        let altitude = c[2].min(pref.height).max(0.0);
        let remaining: Vec<usize> = (0..self.site.targets.len().min(64))
            .filter(|j| visited & (1 << j) == 0)
            .collect();
        let points: Vec<[f64; 3]> = remaining
            .iter()
            .map(|&j| self.site.targets[j].pos)
            .collect();
        if points.is_empty() {
            // Every target visited: hold the position.
            plan.waypoints.push([c[0], c[1], pref.height]);
            plan.speed_limit.push(0.0);
            return plan;
        }
        let first = match self.leg(c, &points, altitude, pref) {
            Ok(leg) => leg,
            Err(e) => {
                // No target reachable even without a margin: straight on, the shills avoid.
                plan.notes.push(format!("no path at {altitude:.1} m: {e}"));
                plan.target = Some(remaining[0]);
                plan.waypoints
                    .push([points[0][0], points[0][1], pref.height]);
                plan.speed_limit.push(0.0);
                return plan;
            }
        };
        plan.notes.extend(first.note.clone());
        plan.max_safety = (first.half_width - R_BODY).clamp(0.0, SAFETY_TOP);
        let next = first.route.target.expect("a route to a reachable target");
        plan.target = Some(remaining[next]);
        let tour_after: Vec<usize> = first
            .route
            .tour
            .iter()
            .copied()
            .filter(|&i| i != next)
            .collect();
        let end = first.route.waypoints.last().copied();
        plan.waypoints.extend(&first.waypoints);
        plan.speed_limit.extend(&first.speed_limit);
        // On to the target after it (so the flock does not brake at each target), then the
        // rest of the tour in a straight line until the next period replans.
        if let (Some(&after), Some(end)) = (tour_after.first(), end) {
            match self.leg(end, &points[after..=after], altitude, pref) {
                Ok(leg) => {
                    plan.notes.extend(leg.note);
                    plan.waypoints.extend(&leg.waypoints);
                    plan.speed_limit.extend(&leg.speed_limit);
                }
                Err(_) => {
                    plan.waypoints
                        .push([points[after][0], points[after][1], pref.height]);
                    plan.speed_limit.push(0.0);
                }
            }
        }
        for &i in tour_after.iter().skip(1) {
            plan.waypoints
                .push([points[i][0], points[i][1], pref.height]);
            plan.speed_limit.push(0.0);
        }
        plan.waypoints.truncate(MAX_WAYPOINTS);
        plan.speed_limit.truncate(MAX_WAYPOINTS);
        plan
    }

    /// The route from `from` to the first reachable of `targets` (tour order): with the
    /// preference's safety margin, else with none (the passage is narrower than h_s allows);
    /// waypoints at the wanted height with each segment's speed limit.
    fn leg(
        &mut self,
        from: [f64; 3],
        targets: &[[f64; 3]],
        altitude: f64,
        pref: &HumanPreference,
    ) -> Result<Leg, PathError> {
        let r0_sh = pref.safety + R_BODY;
        let braking = self.config.braking;
        let mut first_err = None;
        for h_s in [pref.safety, 0.0] {
            let route = match plan_route(self.grid(h_s), from, targets, altitude) {
                Ok(r) if r.target.is_some() => r,
                Ok(_) => continue,
                Err(e) => {
                    first_err.get_or_insert(e);
                    continue;
                }
            };
            let note = (h_s < pref.safety).then(|| {
                format!(
                    "the path to target ({:.0}, {:.0}) needs a safety distance below {:.1} m",
                    route.aim.map_or(f64::NAN, |a| a[0]),
                    route.aim.map_or(f64::NAN, |a| a[1]),
                    pref.safety
                )
            });
            let mut leg = Leg {
                waypoints: Vec::new(),
                speed_limit: Vec::new(),
                half_width: f64::INFINITY,
                note,
                route,
            };
            for (w, s) in leg.route.waypoints.iter().zip(&leg.route.segments) {
                let half = s.passage.width / 2.0;
                leg.half_width = leg.half_width.min(half);
                let v = speed_limit(half, r0_sh, &braking);
                leg.waypoints.push([w[0], w[1], pref.height]);
                leg.speed_limit.push(if v >= SPEED_TOP { 0.0 } else { v });
            }
            return Ok(leg);
        }
        Err(first_err.unwrap_or(PathError::NothingFree { altitude }))
    }

    /// The IRIS region around the team's centroid `c` and the inner-distance bound of a
    /// formation of `n` robots in it.
    fn region(&self, c: [f64; 3], n: usize) -> Result<(RegionView, f64), iris::IrisError> {
        let r = self.config.region_radius;
        let d = &self.site.domain;
        let lower = vec![
            (c[0] - r).max(d.lower[0]),
            (c[1] - r).max(d.lower[1]),
            d.lower[2],
        ];
        let upper = vec![
            (c[0] + r).min(d.upper[0]),
            (c[1] + r).min(d.upper[1]),
            d.upper[2],
        ];
        let boxes = self
            .site
            .boxes
            .iter()
            .filter(|b| {
                let reach = b.half_extents[0].hypot(b.half_extents[1]);
                dist([b.center[0], b.center[1]], [c[0], c[1]]) <= r + reach
            })
            .map(|b| BoxObstacle {
                center: b.center.to_vec(),
                half_extents: b.half_extents.to_vec(),
                yaw: b.yaw,
            })
            .collect();
        let problem = Problem {
            lower,
            upper,
            boxes,
            seed: c.to_vec(),
        };
        let region = iris::iris(&problem, &self.config.iris)?;
        let e = &region.ellipsoid;
        let cm = Matrix3::from_fn(|i, j| e.c[(i, j)]);
        let inner = max_inner_distance(&cm, n, R_BODY).unwrap_or(0.0);
        Ok((view(&region.a, &region.b, &cm, &e.d), inner))
    }
}

fn view(a: &DMatrix<f64>, b: &DVector<f64>, c: &Matrix3<f64>, d: &DVector<f64>) -> RegionView {
    RegionView {
        faces: (0..a.nrows())
            .map(|i| ([a[(i, 0)], a[(i, 1)], a[(i, 2)]], b[i]))
            .collect(),
        center: [d[0], d[1], d[2]],
        c: [0, 1, 2].map(|i| [c[(i, 0)], c[(i, 1)], c[(i, 2)]]),
    }
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}
