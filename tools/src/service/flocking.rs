//! The flocking process: answers `state` k with `command` k (desired velocities), reading the
//! preference every tick and the site from `scene`; reports the order parameters.

use std::path::Path;

use mpl_flocking::{ConvexObstacle, HumanPreference, PieceShape, Site};
use mpl_runtime::{Runtime, WaitError};
use mpl_schema::{Command, ObstacleShape, Plan, Preference, Scene, SourceId, State, Topic};
use serde_json::json;

use crate::launch_file::Loaded;
use crate::pipeline::{Flocking, RobotView};

/// The site of a `scene` message as the flocking law sees it (yawed boxes and cylinders
/// inside the site walls).
pub fn site_of_scene(scene: &Scene) -> anyhow::Result<Site> {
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
    Ok(Site::new(&pieces, walls)?)
}

/// Runs until stopped.
pub fn run(loaded: &Loaded, spec: &mpl_runtime::RunSpec, run_dir: &Path) -> anyhow::Result<()> {
    let f = &loaded.file;
    let mut pref = crate::pipeline::fixed_preference(loaded)?;
    let mut flocking = Flocking::new(loaded);
    // A restarted flocking process resumes the route where its predecessor was.
    flocking.route.skip_to(checkpoint::load(run_dir));
    let mut rt = Runtime::new(spec, SourceId::Flocking, "flocking")?;
    let mut states = rt.subscriber::<State>(Topic::State)?;
    let mut scenes = rt.subscriber::<Scene>(Topic::Scene)?;
    let mut commands = rt.publisher::<Command>(Topic::Command)?;
    commands.keep_last();
    // With a learner the preference is its Ĥ; without one, the launch file's fixed H.
    let mut learned = if loaded.has_output_of("learner") {
        Some(rt.subscriber::<Preference>(Topic::Preference)?)
    } else {
        None
    };
    let mut plans = match loaded.has_output_of("planner") {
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
            Ok(Some(scene)) => match site_of_scene(&scene) {
                Ok(site) => {
                    flocking.set_site(site);
                    scenes_used += 1;
                }
                Err(e) => break Err(e.context("the scene message")),
            },
            Ok(None) => {}
            Err(e) => break Err(e.into()),
        }
        if let Some(sub) = &mut learned {
            match super::preference_for(&mut rt, sub, st.header.tick, f.run.mode) {
                Ok(Some(h)) => pref = HumanPreference::from_normalised(h).unwrap_or(pref),
                Ok(None) => {}
                Err(WaitError::Shutdown) => break Ok(()),
                Err(e) => break Err(e.into()),
            }
        }
        let tick = st.header.tick;
        // A series' next mission (the tick goes back): the route, hold and metrics anew.
        if *f.run.series.get_ref() && last_tick.is_some_and(|t| tick <= t) {
            flocking.restart(loaded);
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
        commands.publish(tick, origin, |c| {
            c.n_robots = v.len() as u32;
            c.reserved = 0;
            c.v_desired[..v.len()].copy_from_slice(&v);
        })?;
        last_tick = Some(tick);
        drop(st);
        rt.tick_done()?;
    };
    rt.write_latency(run_dir)?;
    crate::run_dir::write_json(
        &crate::run_dir::service_report(run_dir, "flocking"),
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
            "obstacles": flocking.site().obstacles().count(),
            "commands_sent": commands.sent(),
            "order": flocking.order(),
        }),
    )?;
    outcome
}

/// The planner's plans as flocking takes them into use.
struct PlanFeed {
    sub: mpl_runtime::Subscriber<Plan>,
    period: u64,
    lead: u64,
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
        let tick_s = *loaded.file.run.tick_s.get_ref();
        let replayed = !loaded.has("planner");
        Ok(Self {
            sub: rt.subscriber::<Plan>(Topic::Plan)?,
            period: loaded.file.planner.period_ticks(tick_s),
            lead: loaded.file.planner.lead_ticks(tick_s),
            by_valid_from: replayed || loaded.file.run.mode == crate::launch_file::Mode::Realtime,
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
            let due = tick >= self.lead && (tick - self.lead).is_multiple_of(self.period);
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
            if !due {
                self.used += u64::from(in_force.is_some());
                return Ok(in_force);
            }
            // Exactly that tick: what is left of a series' earlier mission is dropped.
            let planned = tick - self.lead;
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
pub(crate) mod checkpoint {
    use std::path::{Path, PathBuf};

    /// Where the waypoint index is kept (the launcher removes it before a run starts).
    pub(crate) fn path(run_dir: &Path) -> PathBuf {
        run_dir.join("services").join("flocking.route")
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
        crate::run_dir::write_atomic(&path(run_dir), format!("{index}\n").as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mpl_schema::{Header, Obstacle, Target, MAX_OBSTACLES, MAX_TARGETS};
    use nalgebra::Vector3;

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
        let site = site_of_scene(&scene([0.0, 0.0, 400.0, 400.0], &[boxed, round])).unwrap();
        assert_eq!(site.obstacles().count(), 2);
        assert_eq!(site.bounds(), Some([0.0, 0.0, 400.0, 400.0]));
        // Yawed by 90°: the 10 m half extent runs along y.
        assert!((site.clearance(&Vector3::new(50.0, 65.0, 3.0)) - 5.0).abs() < 1e-9);
        assert!((site.clearance(&Vector3::new(160.0, 50.0, 3.0)) - 6.0).abs() < 1e-9);
        assert_eq!(site.outside(&Vector3::new(-3.0, 10.0, 3.0)), 3.0);
        // All-zero bounds: no walls.
        let open = site_of_scene(&scene([0.0; 4], &[])).unwrap();
        assert_eq!(open.bounds(), None);
    }
}
