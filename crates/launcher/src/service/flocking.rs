//! The flocking process: answers `state` k with `command` k (desired velocities), reading the
//! preference every tick and the site from `scene`; reports the order parameters.

use std::path::Path;

use mpl_nodes::flocking::{airspace_of_scene, fill_command, FlockingNode, RobotView};
use mpl_nodes::preference::flown;
use mpl_nodes::schedule::PlanSchedule;
use mpl_runtime::{Runtime, WaitError};
use mpl_schema::{Command, Plan, Preference, Scene, Topic};
use serde_json::json;

use mpl_config::launch_file::Loaded;

/// Runs until stopped.
pub fn run(loaded: &Loaded, spec: &mpl_runtime::RunSpec, run_dir: &Path) -> anyhow::Result<()> {
    let f = &loaded.file;
    let mut pref = loaded.fixed_preference()?;
    let mut flocking = FlockingNode::new(loaded.flocking_config());
    // A restarted flocking process resumes the route where its predecessor was.
    flocking.route.skip_to(checkpoint::load(run_dir));
    let mut rt = super::runtime(spec, "flocking")?;
    let mut states = super::answering_states(&rt, loaded)?;
    let mut scenes = rt.subscriber::<Scene>(Topic::Scene)?;
    let mut commands = rt.publisher::<Command>(Topic::Command)?;
    commands.keep_last();
    // With a learner the preference is its Ĥ; without one, the launch file's fixed H.
    let mut learned = if loaded.reaches(Topic::Preference) {
        Some(rt.subscriber::<Preference>(Topic::Preference)?)
    } else {
        None
    };
    let mut plans = match loaded.reaches(Topic::Plan) {
        true => Some(PlanFeed::new(&rt, loaded)?),
        false => None,
    };
    rt.ready()?;
    let mut last_tick: Option<u64> = None;
    let mut scenes_used = 0u64;
    let mut seen_scene = super::SceneSeen::default();
    let outcome = loop {
        let st = match super::next_state(
            &mut rt,
            &mut states,
            last_tick,
            f.run.mode,
            learned.as_ref(),
        ) {
            Ok(super::NextState::New(s)) => s,
            Ok(super::NextState::Again(tick)) => match super::answer_again(&mut commands, tick) {
                Ok(()) => continue,
                Err(e) => break Err(e),
            },
            Ok(super::NextState::Stop) => break Ok(()),
            Err(e) => break Err(e),
        };
        // The site arrives once (with history); a newer one replaces it.
        match scenes.latest() {
            Ok(Some(scene)) if !seen_scene.is_new(&scene) => {}
            Ok(Some(scene)) => match airspace_of_scene(&scene) {
                Ok(site) => {
                    flocking.set_airspace(site);
                    scenes_used += 1;
                }
                Err(e) => break Err(e.into()),
            },
            Ok(None) => {}
            Err(e) => break Err(e.into()),
        }
        if let Some(sub) = &mut learned {
            match super::preference_for(&mut rt, sub, st.header.tick, f.run.mode) {
                Ok(Some(h)) => pref = flown(Some(h), pref),
                Ok(None) => {}
                Err(WaitError::Shutdown) => break Ok(()),
                Err(e) => break Err(e.into()),
            }
        }
        let tick = st.header.tick;
        // A series' next mission (the tick goes back): the route, hold and metrics anew.
        if *f.run.series.get_ref() && last_tick.is_some_and(|t| tick <= t) {
            flocking.restart();
            checkpoint::save(run_dir, 0)?;
        }
        if let Some(feed) = &mut plans {
            match feed.for_tick(&mut rt, tick) {
                Ok(Some(plan)) => flocking.use_plan(&plan),
                Ok(None) => {}
                Err(WaitError::Shutdown) => break Ok(()),
                Err(e) => break Err(e.into()),
            }
        }
        let robots: Vec<RobotView> = st.active().iter().map(RobotView::from).collect();
        let before = flocking.route.index();
        let v = flocking.step(tick, &robots, &pref);
        if flocking.route.index() != before {
            checkpoint::save(run_dir, flocking.route.index())?;
        }
        let origin = st.header.publish_ns;
        commands.publish(tick, origin, |c| fill_command(&v, c))?;
        last_tick = Some(tick);
        drop(st);
        rt.tick_done()?;
    };
    rt.write_latency(run_dir)?;
    mpl_config::run_dir::write_json(
        &mpl_config::run_dir::service_report(run_dir, "flocking"),
        &json!({
            "service": "flocking",
            "ticks": rt.ticks(),
            "last_tick": last_tick,
            "waypoint_index": flocking.route.index(),
            "state_received": states.stats().received,
            "state_invalid_dropped": states.stats().invalid,
            "scenes_used": scenes_used,
            "plans_used": plans.as_ref().map(|p| p.used),
            "plans_late": plans.as_ref().map(|p| p.late),
            "obstacles": flocking.airspace().obstacles().count(),
            "commands_sent": commands.sent(),
            "order": flocking.order(),
        }),
    )?;
    outcome
}

/// The planner's plans as flocking takes them into use.
struct PlanFeed {
    sub: mpl_runtime::Subscriber<Plan>,
    schedule: PlanSchedule,
    /// Plans by their `valid_from` (real time, or a replay whose recording carries the
    /// plans) instead of waiting for the plan of tick t − L (lockstep with a live planner).
    by_valid_from: bool,
    /// Plans received before they are due, oldest first.
    queue: std::collections::VecDeque<Box<Plan>>,
    /// Plans taken into use.
    used: u64,
    /// Plans taken into use after their `valid_from` (they arrived late, real time).
    late: u64,
    /// Lockstep: a first plan came (until then a restarted flocking looks for the one in force).
    joined: bool,
}

impl PlanFeed {
    fn new(rt: &Runtime, loaded: &Loaded) -> anyhow::Result<Self> {
        // The built-in planner plans on the schedule's ticks; a replay's or a user node's plans
        // are taken when due.
        let scheduled = loaded.publisher_of(Topic::Plan) == Some("planner");
        Ok(Self {
            sub: rt.subscriber::<Plan>(Topic::Plan)?,
            schedule: loaded.plan_schedule(),
            by_valid_from: !scheduled
                || loaded.file.run.mode == mpl_config::launch_file::Mode::Realtime,
            queue: Default::default(),
            used: 0,
            late: 0,
            joined: false,
        })
    }

    /// The plan to take into use at `tick`. In lockstep with a live planner exactly the one
    /// computed from state `tick - L` on planning ticks (waiting for it). Otherwise the newest
    /// one due by now: in a replay every plan of an earlier tick was published before this
    /// state, and a plan is due L ≥ 1 ticks after its own, so that is deterministic too.
    fn for_tick(&mut self, rt: &mut Runtime, tick: u64) -> Result<Option<Box<Plan>>, WaitError> {
        let plan = if self.by_valid_from {
            while let Some(m) = self.sub.try_recv()? {
                self.queue.push_back(Box::new(*m));
            }
            let mut due = None;
            while self.queue.front().is_some_and(|p| p.valid_from <= tick) {
                due = self.queue.pop_front();
            }
            self.late += u64::from(due.as_ref().is_some_and(|p| p.valid_from < tick));
            due
        } else {
            let planned = self.schedule.planned_for(tick);
            let mut in_force = None;
            if !self.joined {
                // A restarted flocking joins a running pipeline: the planner's newest plan
                // arrives as history (once the planner sees a state); one already due is in
                // force now, a later one is kept. Looked for until a first plan came.
                while let Some(m) = self.sub.try_recv()? {
                    self.joined = true;
                    match m.valid_from <= tick {
                        true => in_force = Some(Box::new(*m)),
                        false => self.queue.push_back(Box::new(*m)),
                    }
                }
            }
            let Some(planned) = planned else {
                self.used += u64::from(in_force.is_some());
                return Ok(in_force);
            };
            // Exactly that tick: what is left of a series' earlier mission is dropped.
            match self.queue.iter().position(|p| p.header.tick == planned) {
                Some(i) => {
                    let p = self.queue.remove(i);
                    self.queue.clear();
                    p
                }
                None if in_force.as_ref().is_some_and(|p| p.header.tick == planned) => in_force,
                None => Some(Box::new(*rt.wait_tick(&mut self.sub, planned, None)?)),
            }
        };
        self.used += u64::from(plan.is_some());
        Ok(plan)
    }
}

/// The route position of the flocking process, kept in the run directory so that a restarted
/// process resumes it.
mod checkpoint {
    use std::path::{Path, PathBuf};

    /// Where the waypoint index is kept (the launcher removes it before a run starts).
    fn path(run_dir: &Path) -> PathBuf {
        mpl_config::run_dir::restart_file(run_dir, mpl_config::registry::FLOCKING_ROUTE)
    }

    /// The saved waypoint index (0 when none was saved).
    pub fn load(run_dir: &Path) -> usize {
        std::fs::read_to_string(path(run_dir))
            .ok()
            .and_then(|t| t.trim().parse().ok())
            .unwrap_or(0)
    }

    /// Saves the waypoint index atomically.
    pub fn save(run_dir: &Path, index: usize) -> anyhow::Result<()> {
        Ok(mpl_config::run_dir::write_atomic(
            &path(run_dir),
            format!("{index}\n").as_bytes(),
        )?)
    }
}
