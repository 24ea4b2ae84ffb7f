//! The flocking process: answers `state` k with `command` k (desired velocities).

use std::path::Path;

use mpl_flocking::{HumanPreference, Params};
use mpl_runtime::{Runtime, WaitError};
use mpl_schema::{Command, Preference, SourceId, State, Topic};
use serde_json::json;

use crate::launch_file::Loaded;
use crate::pipeline::flocking_step;

/// Runs until stopped.
pub fn run(loaded: &Loaded, spec: &mpl_runtime::RunSpec, run_dir: &Path) -> anyhow::Result<()> {
    let f = &loaded.file;
    let mut pref = crate::pipeline::fixed_preference(loaded)?;
    let mut route = crate::pipeline::route(loaded);
    // A restarted flocking process resumes the route where its predecessor was.
    route.skip_to(checkpoint::load(run_dir));
    let params = Params::default();
    let mut rt = Runtime::new(spec, SourceId::Flocking, "flocking")?;
    let mut states = rt.subscriber::<State>(Topic::State)?;
    let mut commands = rt.publisher::<Command>(Topic::Command)?;
    // With a learner the preference is its Ĥ; without one, the launch file's fixed H.
    let mut learned = if loaded.has("learner") {
        Some(rt.subscriber::<Preference>(Topic::Preference)?)
    } else {
        None
    };
    rt.ready()?;
    let mut last_tick: Option<u64> = None;
    let outcome = loop {
        let st = match super::next_state(&mut rt, &mut states, last_tick, f.run.mode) {
            Ok(Some(s)) => s,
            Ok(None) => break Ok(()),
            Err(e) => break Err(e),
        };
        if let Some(sub) = &mut learned {
            match super::preference_for(&mut rt, sub, st.header.tick, f.run.mode) {
                Ok(Some(h)) => pref = HumanPreference::from_normalised(h).unwrap_or(pref),
                Ok(None) => {}
                Err(WaitError::Shutdown) => break Ok(()),
                Err(e) => break Err(e.into()),
            }
        }
        let robots = st.active();
        let own: Vec<[f64; 3]> = robots.iter().map(|r| r.meas_pos).collect();
        let shared: Vec<[f64; 3]> = robots.iter().map(|r| r.shared_pos).collect();
        let before = route.index();
        let v = flocking_step(&own, &shared, &mut route, &pref, &params);
        if route.index() != before {
            checkpoint::save(run_dir, route.index())?;
        }
        let tick = st.header.tick;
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
    crate::run_dir::write_json(
        &crate::run_dir::service_report(run_dir, "flocking"),
        &json!({
            "service": "flocking",
            "ticks": rt.ticks(),
            "last_tick": last_tick,
            "waypoint_index": route.index(),
            "state_received": states.stats().received,
            "state_invalid_dropped": states.stats().invalid,
            "commands_sent": commands.sent(),
        }),
    )?;
    outcome
}

/// The route position of the flocking process, kept in the run directory so that a restarted
/// process resumes it.
mod checkpoint {
    use std::path::{Path, PathBuf};

    fn path(run_dir: &Path) -> PathBuf {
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
