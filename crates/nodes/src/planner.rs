//! The planner core: on every planning tick, from the team's measured positions, the targets
//! visited and the preference flown, the A* waypoints, the IRIS region and the preference
//! bounds, as a `plan` message valid from k + L.

use mpl_flocking::HumanPreference;
use mpl_physics::site::{Site, SiteBox, StartArea, Target, TargetKind};
use mpl_planner::team::{TeamPlan, TeamPlanner};
use mpl_schema::{Plan, Scene, MAX_FACES, MAX_WAYPOINTS};

use crate::schedule::PlanSchedule;

/// Altitude of the planning domain's ceiling when every building is lower, m.
const CEILING: f64 = 40.0;

/// What the planner core is configured with (the launch file's `[planner]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannerConfig {
    /// When it plans and when a plan is valid.
    pub schedule: PlanSchedule,
    /// Occupancy grid cell, m.
    pub cell: f64,
    /// Radius of the IRIS region's seed around the team, m.
    pub region_radius: f64,
}

/// The planner of one site.
pub struct PlannerNode {
    config: PlannerConfig,
    planner: TeamPlanner,
}

impl PlannerNode {
    /// The planner over the site of a `scene` message.
    pub fn new(config: PlannerConfig, scene: &Scene) -> Self {
        Self {
            planner: team_planner(&config, site_of_scene(scene)),
            config,
        }
    }

    /// Plans over the site of a newer `scene` from now on.
    pub fn set_scene(&mut self, scene: &Scene) {
        self.planner = team_planner(&self.config, site_of_scene(scene));
    }

    /// The schedule it plans by.
    pub fn schedule(&self) -> PlanSchedule {
        self.config.schedule
    }

    /// The plan from the state of planning tick `k`: the team's measured positions, the
    /// mask of targets visited and the preference flown.
    pub fn plan(&mut self, team: &[[f64; 3]], visited: u64, pref: &HumanPreference) -> TeamPlan {
        self.planner.plan(team, visited, pref)
    }

    /// Writes the plan computed from the state of tick `k` into a `plan` message.
    pub fn fill(&self, plan: &TeamPlan, k: u64, m: &mut Plan) {
        fill_plan(plan, self.config.schedule.valid_from(k), m);
    }
}

fn team_planner(config: &PlannerConfig, site: Site) -> TeamPlanner {
    TeamPlanner::new(
        site,
        mpl_planner::team::Config {
            cell: config.cell,
            region_radius: config.region_radius,
            ..Default::default()
        },
    )
}

/// The site of a `scene` message as the planner sees it: the boxes and targets inside the
/// site's walls, from the ground to above the highest top.
pub fn site_of_scene(scene: &Scene) -> Site {
    let n = (scene.n_obstacles as usize).min(scene.obstacles.len());
    let boxes: Vec<SiteBox> = scene.obstacles[..n]
        .iter()
        .map(|o| SiteBox {
            center: o.center,
            half_extents: o.half_extents,
            yaw: o.yaw,
        })
        .collect();
    let top = boxes
        .iter()
        .map(|b| b.center[2] + b.half_extents[2])
        .fold(CEILING, f64::max);
    let nt = (scene.n_targets as usize).min(scene.targets.len());
    let targets = scene.targets[..nt]
        .iter()
        .map(|t| Target {
            pos: t.pos,
            kind: if t.kind == mpl_schema::TargetKind::Fire as u32 {
                TargetKind::Fire
            } else {
                TargetKind::Victim
            },
        })
        .collect();
    let b = scene.bounds;
    let mut site = Site::open(mpl_physics::site::generate::SIZE, scene.start);
    if b[0] < b[2] && b[1] < b[3] {
        site.domain.lower = [b[0], b[1], 0.0];
        site.domain.upper = [b[2], b[3], top];
    }
    site.boxes = boxes;
    site.targets = targets;
    site.start = StartArea {
        center: scene.start,
        half_extents: site.start.half_extents,
    };
    site
}

/// Writes a computed plan into a `plan` message (everything but the header).
pub fn fill_plan(p: &TeamPlan, valid_from: u64, m: &mut Plan) {
    m.valid_from = valid_from;
    let w = p.waypoints.len().min(MAX_WAYPOINTS);
    m.n_waypoints = w as u32;
    m.waypoints = [[0.0; 3]; MAX_WAYPOINTS];
    m.speed_limit = [0.0; MAX_WAYPOINTS];
    m.waypoints[..w].copy_from_slice(&p.waypoints[..w]);
    m.speed_limit[..w].copy_from_slice(&p.speed_limit[..w]);
    m.region_a = [[0.0; 3]; MAX_FACES];
    m.region_b = [0.0; MAX_FACES];
    m.ellipsoid_center = [0.0; 3];
    m.ellipsoid_c = [[0.0; 3]; 3];
    m.n_faces = 0;
    if let Some(r) = &p.region {
        let f = r.faces.len().min(MAX_FACES);
        m.n_faces = f as u32;
        for (i, (a, b)) in r.faces.iter().take(f).enumerate() {
            m.region_a[i] = *a;
            m.region_b[i] = *b;
        }
        m.ellipsoid_center = r.center;
        m.ellipsoid_c = r.c;
    }
    m.max_inner = p.max_inner;
    m.max_safety = p.max_safety;
    m.target = p.target.map_or(u32::MAX, |t| t as u32);
    m.reserved = 0;
}
