//! The flocking core: command k from state k. Route, zero-order hold, the law of
//! spec/flocking.md section 3 with the plan's bounds, and the order parameters of section 6.

use mpl_flocking::{
    desired_velocities, Airspace, ConvexObstacle, Goal, HumanPreference, Kinematics,
    OrderAccumulator, OrderConfig, OrderReport, Params, PieceShape, Route, Search, ZeroOrderHold,
};
use mpl_schema::{Command, ObstacleShape, Plan, Scene};
use nalgebra::Vector3;

use crate::NodeError;

/// What the flocking core is configured with (the launch file's flaw preset, tick, route and
/// `planner.region_walls`).
#[derive(Debug, Clone, PartialEq)]
pub struct FlockingConfig {
    /// Control period, s.
    pub tick_s: f64,
    /// Command update period of the zero-order hold, s.
    pub t_upd: f64,
    /// Communication range, m.
    pub r_c: f64,
    /// Communication delay, s.
    pub t_del: f64,
    /// Collision radius of the order parameters, m.
    pub r_coll: f64,
    /// The plan's region faces become walls.
    pub region_walls: bool,
    /// The route flown without a planner.
    pub waypoints: Vec<[f64; 3]>,
}

/// What the flocking computation reads of one robot in a tick (the `state` message's robot
/// entry, or a physics snapshot): truth for the order parameters, own measurement, and what
/// the neighbours receive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotView {
    /// True position and velocity.
    pub truth: Kinematics,
    /// The robot's own measurement.
    pub own: Kinematics,
    /// What the others receive (t_del old).
    pub shared: Kinematics,
}

fn kin(p: [f64; 3], v: [f64; 3]) -> Kinematics {
    Kinematics {
        pos: Vector3::from(p),
        vel: Vector3::from(v),
    }
}

impl From<&mpl_schema::RobotState> for RobotView {
    fn from(r: &mpl_schema::RobotState) -> Self {
        Self {
            truth: kin(r.pos, r.vel),
            own: kin(r.meas_pos, r.meas_vel),
            shared: kin(r.shared_pos, r.shared_vel),
        }
    }
}

impl From<&mpl_physics::RobotSnapshot> for RobotView {
    fn from(r: &mpl_physics::RobotSnapshot) -> Self {
        Self {
            truth: kin(r.pos, r.vel),
            own: kin(r.meas_pos, r.meas_vel),
            shared: kin(r.shared_pos, r.shared_vel),
        }
    }
}

/// The preference bounds of the plan in use (spec/flocking.md section 3.5: a narrow passage
/// lowers the speed; the region and the clearance bound inner and safety distance).
#[derive(Debug, Clone, PartialEq)]
pub struct PlanBounds {
    /// Speed limit of the segment ending at each waypoint, m/s (0 = none).
    pub speed_limit: Vec<f64>,
    /// Largest inner distance, m (0 = none).
    pub max_inner: f64,
    /// Largest safety distance, m.
    pub max_safety: f64,
}

impl PlanBounds {
    /// `pref` within the bounds, with the speed limit of route waypoint `segment`. Inner and
    /// safety distance stay within their ranges; a speed limit may go below the speed range.
    pub fn apply(&self, pref: &HumanPreference, segment: usize) -> HumanPreference {
        let mut p = *pref;
        if self.max_inner > 0.0 {
            p.inner = p
                .inner
                .min(self.max_inner.max(mpl_flocking::preference::RANGES[0].0));
        }
        p.safety = p.safety.min(self.max_safety.max(0.0));
        if let Some(&v) = self.speed_limit.get(segment).filter(|v| **v > 0.0) {
            p.speed = p.speed.min(v);
        }
        p
    }
}

/// The flocking of one team, tick by tick.
#[derive(Debug, Clone)]
pub struct FlockingNode {
    config: FlockingConfig,
    /// The route.
    pub route: Route,
    hold: ZeroOrderHold,
    params: Params,
    airspace: Airspace,
    order: OrderAccumulator,
    metric_every: u64,
    last_pref: HumanPreference,
    bounds: Option<PlanBounds>,
}

impl FlockingNode {
    /// The flocking of `config`, in open terrain until [`FlockingNode::set_airspace`].
    pub fn new(config: FlockingConfig) -> Self {
        let params = Params {
            r_c: config.r_c,
            t_del: config.t_del,
            ..Params::default()
        };
        Self {
            route: Route::new(config.waypoints.clone()),
            hold: ZeroOrderHold::new(config.t_upd, config.tick_s),
            params,
            airspace: Airspace::open(),
            order: OrderAccumulator::new(OrderConfig {
                r_coll: config.r_coll,
                ..OrderConfig::default()
            }),
            // The metric step of spec/flocking.md section 6: 0.1 s.
            metric_every: (0.1 / config.tick_s).round().max(1.0) as u64,
            last_pref: HumanPreference::default(),
            bounds: None,
            config,
        }
    }

    /// The flocking of `config` over the site of a `scene` message.
    pub fn on_scene(config: FlockingConfig, scene: &Scene) -> Result<Self, NodeError> {
        let mut f = Self::new(config);
        f.set_airspace(airspace_of_scene(scene)?);
        Ok(f)
    }

    /// Follows a `plan` from now on: its waypoints become the route, its bounds cap the
    /// preference.
    pub fn use_plan(&mut self, plan: &Plan) {
        let w = (plan.n_waypoints as usize).min(plan.waypoints.len());
        if self.config.region_walls {
            let n = (plan.n_faces as usize).min(plan.region_a.len());
            let faces: Vec<([f64; 3], f64)> = (0..n)
                .map(|i| (plan.region_a[i], plan.region_b[i]))
                .collect();
            let walls = mpl_flocking::region::walls_along(&faces, &plan.waypoints[..w]);
            self.airspace.set_region_walls(walls);
        }
        self.route = Route::new(plan.waypoints[..w].to_vec());
        self.bounds = Some(PlanBounds {
            speed_limit: plan.speed_limit[..w].to_vec(),
            max_inner: plan.max_inner,
            max_safety: plan.max_safety,
        });
    }

    /// The airspace the law avoids (from the `scene` message).
    pub fn set_airspace(&mut self, airspace: Airspace) {
        self.airspace = airspace;
    }

    /// Back to the start of the mission over the same site (a series' next mission): route,
    /// zero-order hold and order parameters anew.
    pub fn restart(&mut self) {
        let mut site = std::mem::replace(&mut self.airspace, Airspace::open());
        site.set_region_walls(Vec::new());
        *self = Self::new(self.config.clone());
        self.airspace = site;
    }

    /// The airspace in use.
    pub fn airspace(&self) -> &Airspace {
        &self.airspace
    }

    /// Desired velocity per robot for `tick` with preference `pref` (read every tick); the
    /// route advances as the measured centroid passes its waypoints, the order parameters
    /// take the true state.
    pub fn step(
        &mut self,
        tick: u64,
        robots: &[RobotView],
        pref: &HumanPreference,
    ) -> Vec<[f64; 3]> {
        let n = robots.len();
        let centroid = robots.iter().map(|r| r.own.pos).sum::<Vector3<f64>>() / n.max(1) as f64;
        let waypoint = self.route.update(&centroid);
        let bounded;
        let pref = match &self.bounds {
            Some(b) => {
                bounded = b.apply(pref, self.route.index());
                &bounded
            }
            None => pref,
        };
        let brake = self.route.at_last();
        let waypoint = waypoint.map(|point| Goal { point, brake });
        let t = tick as f64 * self.config.tick_s;
        let truth_c = robots.iter().map(|r| r.truth.pos).sum::<Vector3<f64>>() / n.max(1) as f64;
        if self.route.finished(&truth_c) {
            self.order.mission_done(t);
        }
        if tick.is_multiple_of(self.metric_every) {
            let pos: Vec<Vector3<f64>> = robots.iter().map(|r| r.truth.pos).collect();
            let vel: Vec<Vector3<f64>> = robots.iter().map(|r| r.truth.vel).collect();
            self.order
                .observe(t, &pos, &vel, pref, &self.airspace, &self.params);
        }
        self.last_pref = *pref;
        let (params, site) = (&self.params, &self.airspace);
        self.hold
            .at(tick, n, || {
                let own: Vec<Kinematics> = robots.iter().map(|r| r.own).collect();
                let shared: Vec<Kinematics> = robots.iter().map(|r| r.shared).collect();
                desired_velocities(&own, &shared, waypoint, pref, site, params, Search::Grid)
            })
            .iter()
            .map(|v| [v.x, v.y, v.z])
            .collect()
    }

    /// The order parameters so far (speed ratio against the last preference's h_v).
    pub fn order(&self) -> OrderReport {
        self.order.report(self.last_pref.speed)
    }
}

/// Fills the `command` message (everything but the header) with desired velocities.
pub fn fill_command(v: &[[f64; 3]], c: &mut Command) {
    c.n_robots = v.len() as u32;
    c.reserved = 0;
    c.v_desired[..v.len()].copy_from_slice(v);
}

/// The airspace of a `scene` message as the flocking law sees it (yawed boxes and cylinders
/// inside the site walls).
pub fn airspace_of_scene(scene: &Scene) -> Result<Airspace, NodeError> {
    let n = (scene.n_obstacles as usize).min(scene.obstacles.len());
    let pieces: Vec<ConvexObstacle> = scene.obstacles[..n]
        .iter()
        .map(|o| ConvexObstacle {
            shape: if o.shape == ObstacleShape::Cylinder as u32 {
                PieceShape::Cylinder
            } else {
                PieceShape::Box
            },
            center: o.center,
            half_extents: o.half_extents,
            yaw: o.yaw,
        })
        .collect();
    let b = scene.bounds;
    // All-zero (or unordered) bounds: a scene without walls.
    let walls = (b[0] < b[2] && b[1] < b[3]).then_some(b);
    Ok(Airspace::new(&pieces, walls)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use mpl_schema::{Header, Obstacle, Target, MAX_OBSTACLES, MAX_TARGETS};

    fn scene(bounds: [f64; 4], obstacles: &[Obstacle]) -> Box<Scene> {
        let mut s = Box::new(Scene {
            header: Header::default(),
            bounds,
            start: [0.0; 3],
            n_obstacles: obstacles.len() as u32,
            n_targets: 0,
            obstacles: [Obstacle::default(); MAX_OBSTACLES],
            targets: [Target::default(); MAX_TARGETS],
        });
        s.obstacles[..obstacles.len()].copy_from_slice(obstacles);
        s
    }

    #[test]
    fn a_scene_becomes_the_site_the_law_avoids() {
        let boxed = Obstacle {
            center: [50.0, 50.0, 10.0],
            half_extents: [10.0, 5.0, 10.0],
            yaw: std::f64::consts::FRAC_PI_2,
            shape: ObstacleShape::Box as u32,
            reserved: 0,
        };
        let round = Obstacle {
            center: [150.0, 50.0, 5.0],
            half_extents: [4.0, 4.0, 5.0],
            yaw: 0.0,
            shape: ObstacleShape::Cylinder as u32,
            reserved: 0,
        };
        let site = airspace_of_scene(&scene([0.0, 0.0, 400.0, 400.0], &[boxed, round])).unwrap();
        assert_eq!(site.obstacles().count(), 2);
        assert_eq!(site.bounds(), Some([0.0, 0.0, 400.0, 400.0]));
        // Yawed by 90°: the 10 m half extent runs along y.
        assert!((site.clearance(&Vector3::new(50.0, 65.0, 3.0)) - 5.0).abs() < 1e-9);
        assert!((site.clearance(&Vector3::new(160.0, 50.0, 3.0)) - 6.0).abs() < 1e-9);
        assert_eq!(site.outside(&Vector3::new(-3.0, 10.0, 3.0)), 3.0);
        // All-zero bounds: no walls.
        let open = airspace_of_scene(&scene([0.0; 4], &[])).unwrap();
        assert_eq!(open.bounds(), None);
    }
}
