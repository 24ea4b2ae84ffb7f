//! The per-tick computations the services perform, as plain functions, and the in-process
//! lockstep loop built from them (`mpl simulate`). The multi-process pipeline must give
//! exactly the same results; the tests compare the two bit for bit.

use mpl_flocking::{
    desired_velocities, Goal, HumanPreference, Kinematics, OrderAccumulator, OrderConfig,
    OrderReport, Params, Route, Search, Site, ZeroOrderHold,
};
use mpl_learner::online::OnlineAdapter;
use mpl_oracle::Supervisor;
use mpl_physics::{FlawPreset, World, WorldConfig};
use nalgebra::Vector3;

use crate::launch_file::Loaded;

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

/// The flocking computation the service performs, tick by tick: route, zero-order hold,
/// the law of spec/flocking.md section 3 and the order parameters of section 6.
#[derive(Debug, Clone)]
pub struct Flocking {
    /// The route.
    pub route: Route,
    hold: ZeroOrderHold,
    params: Params,
    site: Site,
    order: OrderAccumulator,
    tick_s: f64,
    metric_every: u64,
    last_pref: HumanPreference,
    bounds: Option<PlanBounds>,
    /// The plan's region faces become walls (`planner.region_walls`).
    region_walls: bool,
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

impl Flocking {
    /// The flocking of a launch file, in open terrain until [`Flocking::set_site`].
    pub fn new(loaded: &Loaded) -> Self {
        let f = &loaded.file;
        let flaws = FlawPreset::named(f.physics.preset);
        let tick_s = *f.run.tick_s.get_ref();
        let params = Params {
            r_c: flaws.r_c,
            t_del: flaws.t_del,
            ..Params::default()
        };
        Self {
            route: route(loaded),
            hold: ZeroOrderHold::new(flaws.t_upd, tick_s),
            params,
            site: Site::open(),
            order: OrderAccumulator::new(OrderConfig {
                r_coll: flaws.r_coll,
                ..OrderConfig::default()
            }),
            tick_s,
            // The metric step of spec/flocking.md section 6: 0.1 s.
            metric_every: (0.1 / tick_s).round().max(1.0) as u64,
            last_pref: HumanPreference::default(),
            bounds: None,
            region_walls: f.planner.region_walls,
        }
    }

    /// Follows a `plan` from now on: its waypoints become the route, its bounds cap the
    /// preference.
    pub fn use_plan(&mut self, plan: &mpl_schema::Plan) {
        let w = (plan.n_waypoints as usize).min(plan.waypoints.len());
        if self.region_walls {
            let n = (plan.n_faces as usize).min(plan.region_a.len());
            let faces: Vec<([f64; 3], f64)> = (0..n)
                .map(|i| (plan.region_a[i], plan.region_b[i]))
                .collect();
            let walls = mpl_flocking::region::walls_along(&faces, &plan.waypoints[..w]);
            self.site.set_region_walls(walls);
        }
        self.route = Route::new(plan.waypoints[..w].to_vec());
        self.bounds = Some(PlanBounds {
            speed_limit: plan.speed_limit[..w].to_vec(),
            max_inner: plan.max_inner,
            max_safety: plan.max_safety,
        });
    }

    /// The flocking of a launch file over its site, converted exactly as the service converts
    /// the `scene` message physics publishes (the in-process run must equal the services).
    pub fn on_site(loaded: &Loaded) -> anyhow::Result<Self> {
        let mut scene = mpl_schema::zeroed_box::<mpl_schema::Scene>();
        crate::service::physics::fill_scene(&loaded.site, &mut scene);
        let mut f = Self::new(loaded);
        f.set_site(crate::service::flocking::site_of_scene(&scene)?);
        Ok(f)
    }

    /// The site the law avoids (from the `scene` message).
    pub fn set_site(&mut self, site: Site) {
        self.site = site;
    }

    /// Back to the start of the launch file's mission over the same site (a series' next
    /// mission): route, zero-order hold and order parameters anew.
    pub fn restart(&mut self, loaded: &Loaded) {
        let mut site = std::mem::replace(&mut self.site, Site::open());
        site.set_region_walls(Vec::new());
        *self = Self::new(loaded);
        self.site = site;
    }

    /// The site in use.
    pub fn site(&self) -> &Site {
        &self.site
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
        let t = tick as f64 * self.tick_s;
        let truth_c = robots.iter().map(|r| r.truth.pos).sum::<Vector3<f64>>() / n.max(1) as f64;
        if self.route.finished(&truth_c) {
            self.order.mission_done(t);
        }
        if tick.is_multiple_of(self.metric_every) {
            let pos: Vec<Vector3<f64>> = robots.iter().map(|r| r.truth.pos).collect();
            let vel: Vec<Vector3<f64>> = robots.iter().map(|r| r.truth.vel).collect();
            self.order
                .observe(t, &pos, &vel, pref, &self.site, &self.params);
        }
        self.last_pref = *pref;
        let (params, site) = (&self.params, &self.site);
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

/// How long a lockstep mission flies: `run.ticks`, or less with `run.until_done` once every
/// target has been visited.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Horizon {
    /// The most ticks.
    pub ticks: u64,
    /// End when the last target is visited.
    pub until_done: bool,
}

impl Horizon {
    /// The horizon of a launch file.
    pub fn of(loaded: &Loaded) -> Self {
        Self {
            ticks: *loaded.file.run.ticks.get_ref(),
            until_done: *loaded.file.run.until_done.get_ref(),
        }
    }

    /// True while the mission goes on.
    pub fn running(&self, world: &World) -> bool {
        world.tick() < self.ticks && !(self.until_done && world.mission().completed_at().is_some())
    }
}

/// The world a launch file describes: its team over its site.
pub fn world(loaded: &Loaded) -> anyhow::Result<World> {
    let mut world = World::on_site(world_config(loaded), &loaded.site)?;
    if *loaded.file.physics.model.get_ref() == crate::launch_file::AgentModel::Quadrotor {
        world.use_quadrotors(&loaded.file.physics.quadrotor_params())?;
    }
    Ok(world)
}

/// The route the flock follows (the launch file's waypoints, or the site's targets nearest
/// first).
pub fn route(loaded: &Loaded) -> Route {
    Route::new(loaded.file.scenario.route(&loaded.site))
}

/// The configuration of the world a launch file describes.
pub fn world_config(loaded: &Loaded) -> WorldConfig {
    let f = &loaded.file;
    WorldConfig {
        robots: *f.scenario.robots.get_ref() as usize,
        start: f.scenario.start_of(&loaded.site),
        spacing: *f.scenario.spacing.get_ref(),
        tick_s: *f.run.tick_s.get_ref(),
        flaws: FlawPreset::named(f.physics.preset),
        seed: f.seed,
    }
}

/// The fixed preference of a launch file.
pub fn fixed_preference(loaded: &Loaded) -> anyhow::Result<HumanPreference> {
    HumanPreference::physical(loaded.file.preference.physical())
        .ok_or_else(|| anyhow::anyhow!("preference.fixed is not finite"))
}

/// The adapter a launch file describes, from its model file.
pub fn adapter(loaded: &Loaded) -> anyhow::Result<OnlineAdapter<f32>> {
    let l = &loaded.file.learner;
    let path = l.model_path(&loaded.base_dir);
    let model = mpl_learner::Model::load(&path, &mpl_learner::Mlp::paper())?;
    let alpha = l
        .alpha
        .as_ref()
        .map(|a| *a.get_ref())
        .or(model.alpha())
        .unwrap_or(0.5);
    Ok(OnlineAdapter::new(
        model.mlp,
        &model.params,
        alpha,
        *l.inner_steps.get_ref() as usize,
        *l.buffer.get_ref() as usize,
    ))
}

/// The normalised and physical Ĥ of a prediction.
pub fn preference_of(h: &[f64]) -> ([f64; 4], [f64; 4]) {
    let n = [h[0], h[1], h[2], h[3]].map(|v| v.clamp(0.0, 1.0));
    let p = mpl_flocking::HumanPreference::from_normalised(n).unwrap_or_default();
    (n, [p.inner, p.height, p.speed, p.safety])
}

/// The outcome of an in-process episode.
pub struct Simulated {
    /// The final world.
    pub world: World,
    /// The supervisor, when the launch file runs an oracle.
    pub supervisor: Option<Supervisor>,
    /// The flocking computation (order parameters), when the launch file runs flocking.
    pub flocking: Option<Flocking>,
}

/// Runs the launch file's lockstep episode in this process with the same libraries, in the
/// order the services compute: state k, then command k (flocking) and truth/instruction k
/// (oracle), then physics advances.
pub fn simulate(loaded: &Loaded) -> anyhow::Result<Simulated> {
    simulate_traced(loaded, &mut |_| {})
}

/// What one tick of an in-process episode looked like (`mpl eval`'s adaptation trace).
#[derive(Debug, Clone, Copy)]
pub struct TickTrace {
    /// The tick.
    pub tick: u64,
    /// Measured behaviour R (normalised).
    pub behaviour: [f64; 4],
    /// The preference flown, Ĥ (normalised).
    pub h_hat: [f64; 4],
    /// The supervisor's h* (None without an oracle).
    pub h_star: Option<[f64; 4]>,
    /// At the end of a period: whether the supervisor intervened.
    pub intervening: Option<bool>,
}

/// [`simulate`], calling `on_tick` with every tick's trace.
pub fn simulate_traced(
    loaded: &Loaded,
    on_tick: &mut dyn FnMut(TickTrace),
) -> anyhow::Result<Simulated> {
    let mut world = world(loaded)?;
    let fixed = fixed_preference(loaded)?;
    let mut flocking = match loaded.has("flocking") {
        true => Some(Flocking::on_site(loaded)?),
        false => None,
    };
    let mut supervisor = loaded
        .has("oracle")
        .then(|| Supervisor::new(loaded.file.oracle.supervisor(), loaded.user.clone()));
    let mut learner = if loaded.has("learner") {
        Some(adapter(loaded)?)
    } else {
        None
    };
    let mut planner = match loaded.has("planner") {
        true => Some(Planning::new(loaded)?),
        false => None,
    };
    let mut pending: Option<(u64, [i32; 4], [f64; 20])> = None;
    let mut v_d = vec![[0.0; 3]; world.len()];
    let horizon = Horizon::of(loaded);
    while horizon.running(&world) {
        let tick = world.tick();
        let (behaviour, features) = world.sensed();
        // Learner: the instruction of an earlier tick, then Ĥ of this state.
        let (pref, h_hat) = match &mut learner {
            Some(l) => {
                if let Some((_, ins, x)) = pending.take() {
                    l.instruct(&x, &ins);
                }
                let (h, _) = preference_of(&l.predict(&features));
                (HumanPreference::from_normalised(h).unwrap_or(fixed), h)
            }
            None => (fixed, fixed.normalised()),
        };
        let mut trace = TickTrace {
            tick,
            behaviour,
            h_hat,
            h_star: None,
            intervening: None,
        };
        if let Some(s) = &mut supervisor {
            let (truth, report) = s.observe(tick, &behaviour, &features, Some(&h_hat));
            trace.h_star = Some(truth.h_star);
            trace.intervening = report.map(|r| r.judgement.intervening());
            if let Some(r) = report.filter(|r| r.judgement.intervening()) {
                pending = Some((tick, r.judgement.ins, features));
            }
        }
        on_tick(trace);
        if let Some(p) = &mut planner {
            p.observe(&world, &pref);
        }
        if let Some(f) = &mut flocking {
            if let Some(plan) = planner.as_mut().and_then(|p| p.due(tick)) {
                f.use_plan(&plan);
            }
            let robots: Vec<RobotView> = world.snapshots().map(|s| RobotView::from(&s)).collect();
            v_d = f.step(tick, &robots, &pref);
        }
        world.advance(&v_d);
    }
    Ok(Simulated {
        world,
        supervisor,
        flocking,
    })
}

/// The planner service's computation in process: a plan from every state of a planning
/// tick, handed over L ticks later, through the same `scene` and `plan` messages.
struct Planning {
    planner: mpl_planner::team::TeamPlanner,
    period: u64,
    lead: u64,
    queued: std::collections::VecDeque<Box<mpl_schema::Plan>>,
}

impl Planning {
    fn new(loaded: &Loaded) -> anyhow::Result<Self> {
        let mut scene = mpl_schema::zeroed_box::<mpl_schema::Scene>();
        crate::service::physics::fill_scene(&loaded.site, &mut scene);
        let site = crate::service::planner::site_of_scene(&scene);
        let tick_s = *loaded.file.run.tick_s.get_ref();
        Ok(Self {
            planner: crate::service::planner::team_planner(loaded, site),
            period: loaded.file.planner.period_ticks(tick_s),
            lead: loaded.file.planner.lead_ticks(tick_s),
            queued: Default::default(),
        })
    }

    /// Plans from the world's state when its tick is a planning tick.
    fn observe(&mut self, world: &World, pref: &HumanPreference) {
        let k = world.tick();
        if !k.is_multiple_of(self.period) {
            return;
        }
        let team: Vec<[f64; 3]> = world.snapshots().map(|r| r.meas_pos).collect();
        let plan = self
            .planner
            .plan(&team, world.mission().visited_mask(), pref);
        let mut m = mpl_schema::zeroed_box::<mpl_schema::Plan>();
        crate::service::planner::fill_plan(&plan, k + self.lead, &mut m);
        self.queued.push_back(m);
    }

    /// The plan whose first tick is `tick`, if one is.
    fn due(&mut self, tick: u64) -> Option<Box<mpl_schema::Plan>> {
        match self.queued.front() {
            Some(p) if p.valid_from == tick => self.queued.pop_front(),
            _ => None,
        }
    }
}

/// The final state as the physics report writes it.
pub fn final_state_json(world: &World) -> serde_json::Value {
    serde_json::Value::Array(
        world
            .snapshots()
            .map(|r| serde_json::json!({"pos": r.pos, "vel": r.vel}))
            .collect(),
    )
}

/// Mission bookkeeping as the physics report and `summary.json` write it: targets visited
/// (with the time of each visit), contact events by kind, mission time.
pub fn mission_json(world: &World) -> serde_json::Value {
    let m = world.mission();
    serde_json::json!({
        "targets_total": m.targets.len(),
        "targets_visited": m.visited(),
        "targets": m.targets,
        "collisions": world.collisions(),
        "collision_events": world.collision_events(),
        "completed_at_s": m.completed_at(),
        "mission_time_s": m.completed_at().unwrap_or(world.sim_time()),
    })
}

/// The supervisor's report: the user, the counts and the intervention log (as the oracle
/// service writes it to `services/oracle.json`).
pub fn oracle_report(sup: &Supervisor) -> serde_json::Value {
    let log = sup.log();
    let (mean, sd) = log
        .duration_stats()
        .map(|(m, s)| (Some(m), Some(s)))
        .unwrap_or((None, None));
    serde_json::json!({
        "service": "oracle",
        "user": sup.user(),
        "periods": log.periods,
        "interventions": log.count(),
        "intervention_duration_mean": mean,
        "intervention_duration_sd": sd,
        "instruction_steps": log.instruction_steps,
        "qualified_periods": log.qualified_periods,
        "qualified_since_period": log.qualified_since,
        "intervention_log": log.all(),
    })
}
