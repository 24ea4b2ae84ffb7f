//! `mpl simulate`: the launch file's lockstep episode in one process, calling the same node
//! cores (crate `mpl-nodes`) in the order the services compute them. The multi-process
//! pipeline must give exactly the same results; the tests compare the two bit for bit.

use std::collections::VecDeque;

use mpl_flocking::HumanPreference;
use mpl_nodes::flocking::{FlockingNode, RobotView};
use mpl_nodes::learner::LearnerNode;
use mpl_nodes::planner::PlannerNode;
use mpl_nodes::preference::flown;
use mpl_oracle::Supervisor;
use mpl_physics::World;
use mpl_schema::{Instruction, Plan, Preference, Scene};

use mpl_config::launch_file::Loaded;

/// The outcome of an in-process episode.
pub struct Simulated {
    /// The final world.
    pub world: World,
    /// The supervisor, when the launch file runs an oracle.
    pub supervisor: Option<Supervisor>,
    /// The flocking core (order parameters), when the launch file runs flocking.
    pub flocking: Option<FlockingNode>,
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
    if let Some(name) = loaded.user_nodes.keys().next() {
        anyhow::bail!(
            "services.{name} is a user's own node, which runs only under mpl launch: mpl simulate \
             calls the built-in node cores in one process (remove [services.{name}] to simulate \
             without it)"
        );
    }
    let mut world = loaded.world()?;
    let fixed = loaded.fixed_preference()?;
    // The site goes through the `scene` message, as physics publishes it to the services.
    let scene = mpl_nodes::physics::scene_of(&loaded.site);
    let mut flocking = match loaded.has("flocking") {
        true => Some(FlockingNode::on_scene(loaded.flocking_config(), &scene)?),
        false => None,
    };
    let mut supervisor = loaded
        .has("oracle")
        .then(|| Supervisor::new(loaded.file.oracle.supervisor(), loaded.user.clone()));
    let mut learner = match loaded.has("learner") {
        true => Some(LearnerNode::new(loaded.adapter()?)),
        false => None,
    };
    let mut planner = loaded.has("planner").then(|| Planning::new(loaded, &scene));
    let mut preference = mpl_schema::zeroed_box::<Preference>();
    // The instruction of the last period, taken by the learner before the next state.
    let mut pending: Option<Instruction> = None;
    let mut v_d = vec![[0.0; 3]; world.len()];
    let horizon = loaded.horizon();
    while horizon.running(&world) {
        let tick = world.tick();
        let (behaviour, features) = world.sensed();
        let (pref, h_hat) = match &mut learner {
            Some(l) => {
                if let Some(ins) = pending.take() {
                    l.instruct(&ins);
                }
                l.predict(tick, &features, &mut preference);
                (flown(Some(preference.h), fixed), preference.h)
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
            pending = report.map(|r| mpl_nodes::oracle::instruction(&r, tick));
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

/// The planner core in process: a plan from every state of a planning tick, handed over L
/// ticks later through the same `plan` message.
struct Planning {
    node: PlannerNode,
    queued: VecDeque<Box<Plan>>,
}

impl Planning {
    fn new(loaded: &Loaded, scene: &Scene) -> Self {
        Self {
            node: PlannerNode::new(loaded.planner_config(), scene),
            queued: VecDeque::new(),
        }
    }

    /// Plans from the world's state when its tick is a planning tick.
    fn observe(&mut self, world: &World, pref: &HumanPreference) {
        let k = world.tick();
        if !self.node.schedule().plans_at(k) {
            return;
        }
        let team: Vec<[f64; 3]> = world.snapshots().map(|r| r.meas_pos).collect();
        let plan = self.node.plan(&team, world.mission().visited_mask(), pref);
        let mut m = mpl_schema::zeroed_box::<Plan>();
        self.node.fill(&plan, k, &mut m);
        self.queued.push_back(m);
    }

    /// The plan whose first tick is `tick`, if one is.
    fn due(&mut self, tick: u64) -> Option<Box<Plan>> {
        match self.queued.front() {
            Some(p) if p.valid_from == tick => self.queued.pop_front(),
            _ => None,
        }
    }
}
