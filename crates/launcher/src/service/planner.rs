//! The planner process: every planning period, from state k (and, with a learner, the
//! preference of k), the A* waypoints to the mission's next target, the IRIS region around
//! the team and the preference bounds, published on `plan` as valid from tick k + L.

use std::path::Path;

use anyhow::Context;
use mpl_nodes::planner::PlannerNode;
use mpl_nodes::preference::flown;
use mpl_planner::team::TeamPlan;
use mpl_runtime::{Runtime, WaitError};
use mpl_schema::{Plan, Preference, Scene, State, Topic};
use serde_json::json;

use mpl_config::launch_file::{Loaded, Mode};

/// Runs until stopped.
pub fn run(loaded: &Loaded, spec: &mpl_runtime::RunSpec, run_dir: &Path) -> anyhow::Result<()> {
    let f = &loaded.file;
    let schedule = loaded.plan_schedule();
    let mut pref = loaded.fixed_preference()?;
    let mut rt = super::runtime(spec, "planner")?;
    // Deep buffers: in lockstep physics runs up to L ticks ahead of the state being planned.
    // Physics wakes the planner only on planning ticks (and repeats); the states between are
    // queued, and the newest of them are still there when it wakes.
    let depth = mpl_runtime::settings(Topic::State).max_buffer;
    let mut states = rt.subscriber_woken_every::<State>(Topic::State, depth, schedule.period)?;
    let mut scenes = rt.subscriber::<Scene>(Topic::Scene)?;
    let mut plans = rt.publisher::<Plan>(Topic::Plan)?;
    let mut learned = if loaded.reaches(Topic::Preference) {
        let depth = mpl_runtime::settings(Topic::Preference).max_buffer;
        Some(PreferenceFeed {
            sub: rt.subscriber_with_buffer::<Preference>(Topic::Preference, depth)?,
            seen: None,
            mission: 0,
            series: *f.run.series.get_ref(),
        })
    } else {
        None
    };
    rt.ready()?;
    // Physics publishes the site once, before its first state (kept as history).
    let limit = std::time::Duration::from_secs_f64(*f.run.ready_timeout_s.get_ref());
    let mut seen_scene = super::SceneSeen::default();
    let mut planner = match rt.wait_for(&mut scenes, Some(limit), |_| true) {
        Ok(scene) => {
            seen_scene.is_new(&scene);
            PlannerNode::new(loaded.planner_config(), &scene)
        }
        Err(WaitError::Shutdown) => return Ok(()),
        Err(e) => return Err(anyhow::Error::from(e).context("waiting for the scene from physics")),
    };
    let mut report = Report::default();
    let mut next = 0u64;
    let mut first = true;
    // A series (`run.series`): the tick goes back to 0 at every new mission.
    let series = *f.run.series.get_ref();
    let fixed = pref;
    let mut seen: Option<u64> = None;
    let mut new_mission = false;
    let mut mission = 0u64;
    let outcome = 'plans: loop {
        // The state of the next planning tick (lockstep), or the newest at or after it. The
        // first one is taken whatever its tick: a restarted planner joins a running pipeline;
        // so is the first of a series' next mission.
        let st = match rt.wait_for(&mut states, None, |s| {
            // A restarted flocking gets the plan in force as history, even while the planner
            // waits for its next planning tick.
            let _ = plans.update_connections();
            let t = s.header.tick;
            // Strictly back: physics sends a state again while it waits (same tick).
            let back = series && seen.is_some_and(|p| t < p);
            seen = Some(t);
            new_mission |= back;
            match f.run.mode {
                _ if first || back => true,
                Mode::Lockstep => t == next,
                Mode::Realtime => t >= next,
            }
        }) {
            Ok(s) => s,
            Err(WaitError::Shutdown) => break Ok(()),
            Err(e) => break Err(e.into()),
        };
        if std::mem::take(&mut new_mission) {
            // The next mission: its own user (the learner starts again) and targets.
            mission += 1;
            pref = fixed;
        }
        let mut st = st;
        if f.run.mode == Mode::Realtime {
            // The newest queued (two samples borrowed at most).
            loop {
                match states.try_recv() {
                    Ok(Some(newer)) => st = newer,
                    Ok(None) => break,
                    Err(e) => break 'plans Err(e.into()),
                }
            }
        }
        // A planner restarted mid-run in lockstep missed the state of the planning tick that
        // flocking now waits for (at most L ticks back): it plans from the newest state and
        // stamps the plan with that tick, so the pipeline goes on.
        // The first plan (a restarted planner joins a running pipeline) takes the newest Ĥ.
        let rejoining = first;
        let k = match (first && !schedule.plans_at(st.header.tick), f.run.mode) {
            (true, Mode::Lockstep) => {
                report.recovered += 1;
                schedule.planning_tick_of(st.header.tick)
            }
            _ => st.header.tick,
        };
        first = false;
        // A newer site replaces the first.
        match scenes.latest() {
            Ok(Some(scene)) if !seen_scene.is_new(&scene) => {}
            Ok(Some(scene)) => planner.set_scene(&scene),
            Ok(None) => {}
            Err(e) => break Err(e.into()),
        }
        if let Some(feed) = &mut learned {
            match feed.of_tick(&mut rt, k, mission, f.run.mode, rejoining) {
                Ok(Some(h)) => pref = flown(Some(h), pref),
                Ok(None) => {}
                Err(e) => break Err(e),
            }
        }
        let team: Vec<[f64; 3]> = st.active().iter().map(|r| r.meas_pos).collect();
        let t0 = std::time::Instant::now();
        let plan = planner.plan(&team, st.targets_visited, &pref);
        report.add(&plan, t0.elapsed());
        let origin = st.header.publish_ns;
        drop(st);
        if let Err(e) = plans.publish(k, origin, |m| planner.fill(&plan, k, m)) {
            break Err(e.into());
        }
        next = schedule.next_after(k);
        if let Err(e) = rt.tick_done() {
            break Err(e.into());
        }
    };
    rt.write_latency(run_dir)?;
    mpl_config::run_dir::write_json(
        &mpl_config::run_dir::service_report(run_dir, "planner"),
        &json!({
            "service": "planner",
            "period_ticks": schedule.period,
            "lead_ticks": schedule.lead,
            "plans": plans.sent(),
            "state_received": states.stats().received,
            "report": report.json(),
        }),
    )
    .context("writing the planner report")?;
    outcome
}

/// The learner's Ĥ as the planner reads it.
struct PreferenceFeed {
    sub: mpl_runtime::Subscriber<Preference>,
    /// Tick of the last preference looked at.
    seen: Option<u64>,
    /// Mission (of a series) of the last preference looked at: counted where the tick goes
    /// back, as the planner counts states.
    mission: u64,
    series: bool,
}

impl PreferenceFeed {
    /// Ĥ for the state of `tick` of `mission`: in lockstep exactly that tick's (an error, not
    /// a deadlock, if it was overwritten before it was read; the rest of an earlier mission
    /// is skipped), in real time the newest. `rejoining`: the first plan of this planner
    /// (restarted, its subscriber only got the newest Ĥ): that one, if not older than `tick`.
    fn of_tick(
        &mut self,
        rt: &mut Runtime,
        tick: u64,
        mission: u64,
        mode: Mode,
        rejoining: bool,
    ) -> anyhow::Result<Option<[f64; 4]>> {
        match mode {
            Mode::Lockstep => {
                let got = rt.wait_for(&mut self.sub, None, |p| {
                    let t = p.header.tick;
                    // Strictly back: the learner answers a state sent again (same tick).
                    if self.series && self.seen.is_some_and(|s| t < s) {
                        self.mission += 1;
                    }
                    self.seen = Some(t);
                    self.mission >= mission && t >= tick
                });
                match got {
                    Ok(p) if p.header.tick == tick || rejoining => Ok(Some(p.h)),
                    Ok(p) => anyhow::bail!(
                        "the preference of tick {tick} was overwritten before the planner read \
                         it (got tick {}): planner.lead_s is too long for the subscriber buffer",
                        p.header.tick
                    ),
                    Err(WaitError::Shutdown) => Ok(None),
                    Err(e) => Err(e.into()),
                }
            }
            Mode::Realtime => Ok(self.sub.latest()?.map(|p| p.h)),
        }
    }
}

/// What the planner report sums up.
#[derive(Debug, Default)]
struct Report {
    plans: u64,
    /// Plans stamped with a missed planning tick after a restart.
    recovered: u64,
    without_path: u64,
    without_region: u64,
    seconds: Vec<f64>,
    last: Option<serde_json::Value>,
}

impl Report {
    fn add(&mut self, p: &TeamPlan, took: std::time::Duration) {
        self.plans += 1;
        self.without_path += u64::from(p.waypoints.is_empty() && p.target.is_some());
        self.without_region += u64::from(p.region.is_none());
        self.seconds.push(took.as_secs_f64());
        self.last = Some(json!({
            "target": p.target,
            "waypoints": p.waypoints.len(),
            "faces": p.region.as_ref().map(|r| r.faces.len()),
            "max_inner": p.max_inner,
            "max_safety": p.max_safety,
            "notes": p.notes,
        }));
    }

    fn json(&self) -> serde_json::Value {
        let mut s = self.seconds.clone();
        s.sort_by(f64::total_cmp);
        let q = |f: f64| {
            s.get(((s.len() as f64 - 1.0) * f).round() as usize)
                .copied()
        };
        json!({
            "plans": self.plans,
            "plans_recovered": self.recovered,
            "plans_without_path": self.without_path,
            "plans_without_region": self.without_region,
            "compute_s_p50": q(0.5),
            "compute_s_max": s.last(),
            "last": self.last,
        })
    }
}
