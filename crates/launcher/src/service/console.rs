//! The console process: serves the supervisor's page (`mpl_console`), shows it the newest
//! state, and publishes the person's `instruction` at the end of every period. In lockstep a
//! period's end waits for the person's "send" (physics waits for that instruction).

use std::path::Path;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use anyhow::Context;
use mpl_console::{Console, ConsoleConfig};
use mpl_nodes::console::{near_obstacle, site, ConsoleNode, Shown};
use mpl_runtime::observed::HELLO_EVERY;
use mpl_runtime::{Acknowledger, RunSpec, WaitError};
use mpl_schema::{Instruction, Plan, Preference, Scene, SourceId, State, Topic};
use serde_json::json;

use mpl_config::launch_file::{Loaded, Mode};

/// The file in the run directory that holds the run's console token (written by the
/// launcher before the console starts, so a restarted console keeps the URL).
pub const TOKEN_FILE: &str = "console.token";

/// How long one wait for the person's answer lasts before the process beats and looks for a
/// stop request.
const ANSWER_SLICE: Duration = Duration::from_millis(100);

fn now_unix_ms() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64() * 1e3)
}

/// Runs until stopped.
pub fn run(loaded: &Loaded, spec: &RunSpec, run_dir: &Path) -> anyhow::Result<()> {
    let f = &loaded.file;
    let lockstep = f.run.mode == Mode::Lockstep;
    let token_path = mpl_config::run_dir::restart_file(run_dir, TOKEN_FILE);
    let token = std::fs::read_to_string(&token_path)
        .with_context(|| format!("reading the console token {}", token_path.display()))?;
    let mut console = Console::start(ConsoleConfig {
        bind: f.console.bind,
        port: f.console.port,
        token: token.trim().to_string(),
        lockstep,
        max_rate_hz: *f.console.max_rate_hz.get_ref(),
    })?;
    let fixed = loaded.fixed_preference()?.normalised();
    let mut rt = super::runtime(spec, "console")?;
    // Physics waits for the console only at a period's end (and, in lockstep, lets it fall
    // at most the observer window behind): its queues hold a window's states and Ĥ.
    let depth = mpl_runtime::settings(Topic::State).max_buffer;
    let mut states = rt.subscriber_with_buffer::<State>(Topic::State, depth)?;
    let mut scenes = rt.subscriber::<Scene>(Topic::Scene)?;
    let mut plans = match loaded.reaches(Topic::Plan) {
        true => Some(rt.subscriber::<Plan>(Topic::Plan)?),
        false => None,
    };
    let learner = loaded.reaches(Topic::Preference);
    let mut prefs = rt.subscriber_with_buffer::<Preference>(Topic::Preference, depth)?;
    let mut instructions = rt.publisher::<Instruction>(Topic::Instruction)?;
    instructions.keep_last();
    // Lockstep: physics runs at most a window of states ahead of what the console took.
    let mut acks = Acknowledger::new(&rt, SourceId::Console)?;
    rt.ready()?;
    tracing::info!(address = %console.address(), "console listening");
    let pace_s = *f.run.tick_s.get_ref() / *f.run.speed.get_ref();
    let mut node = ConsoleNode::new(*f.oracle.period_ticks.get_ref(), pace_s);
    // A restarted console goes on with the interventions of its predecessor.
    let log_path = mpl_config::run_dir::restart_file(run_dir, mpl_config::registry::CONSOLE_LOG);
    if let Some(saved) = std::fs::read(&log_path)
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok())
    {
        node.resume(saved);
        tracing::info!("resumed the intervention log of a previous console");
    }
    let mut seen_scene = super::SceneSeen::default();
    let mut bounds = [0.0, 0.0, 400.0, 400.0];
    let mut plan: Option<Box<Plan>> = None;
    let (mut h_hat, mut updates) = (fixed, None);
    // When the last instruction went out and when Ĥ's update count last changed (the page
    // measures its answers' latency from them: `mpl bench console`).
    let (mut answered_at, mut updated_at) = (None, None);
    let mut last_tick = None;
    let outcome = (|| -> anyhow::Result<()> {
        // Lockstep: until its first state the console says hello, so that a restarted one
        // does not hold physics (which waits for what the console took, as for an observer).
        let mut first = None;
        while lockstep && first.is_none() {
            match rt.wait_for(&mut states, Some(HELLO_EVERY), |_| true) {
                Ok(st) => first = Some(st),
                Err(WaitError::Timeout { .. }) => acks.send(0)?,
                Err(WaitError::Shutdown) => return Ok(()),
                Err(e) => return Err(e.into()),
            }
        }
        loop {
            let next = match first.take() {
                Some(st) => super::NextState::New(st),
                None => super::next_state(&mut rt, &mut states, last_tick, f.run.mode, None)?,
            };
            let st = match next {
                super::NextState::New(st) => st,
                super::NextState::Again(tick) => {
                    super::answer_again(&mut instructions, tick)?;
                    continue;
                }
                super::NextState::Stop => return Ok(()),
            };
            if let Some(scene) = scenes.latest()? {
                if seen_scene.is_new(&scene) {
                    bounds = scene.bounds;
                    console.show_site(&site(&scene));
                }
            }
            if let Some(p) = plans.as_mut().map(|p| p.latest()).transpose()?.flatten() {
                plan = Some(Box::new(*p));
            }
            if learner {
                // Lockstep: the learner's Ĥ of this very tick; real time: the newest.
                let p = match f.run.mode {
                    Mode::Lockstep => match rt.wait_tick(&mut prefs, st.header.tick, None) {
                        Ok(p) => Some(p),
                        Err(WaitError::Shutdown) => return Ok(()),
                        Err(e) => return Err(e.into()),
                    },
                    Mode::Realtime => prefs.latest()?,
                };
                if let Some(p) = p {
                    if updates != Some(p.updates) {
                        updated_at = Some(now_unix_ms());
                    }
                    (h_hat, updates) = (p.h, Some(p.updates));
                }
            }
            let tick = st.header.tick;
            let origin = st.header.publish_ns;
            if lockstep {
                acks.took_state(&st.header);
                acks.send(0)?;
            }
            let ended = node.observe(tick, &st.behaviour);
            if ended.is_some() || console.frame_due() {
                let shown = Shown {
                    h_hat,
                    updates,
                    plan: plan.as_deref(),
                    ended: ended.as_ref().filter(|_| lockstep),
                    bounds,
                    taken_unix_ms: now_unix_ms(),
                    answered_unix_ms: answered_at,
                    updated_unix_ms: updated_at,
                };
                let frame = node.frame(&st, &shown);
                console.show(&frame);
            }
            if let Some(end) = ended {
                let near = near_obstacle(&st.features);
                drop(st);
                let ins = match lockstep {
                    false => console.take(),
                    true => {
                        rt.waiting_for_person(true);
                        let got = loop {
                            if let Some(ins) = console.await_answer(end.period, ANSWER_SLICE) {
                                break Some(ins);
                            }
                            rt.heartbeat()?;
                            if rt.stop_requested() {
                                break None;
                            }
                        };
                        rt.waiting_for_person(false);
                        match got {
                            Some(ins) => ins,
                            None => return Ok(()),
                        }
                    }
                };
                instructions.publish(tick, origin, |m| node.answer(&end, ins, near, m))?;
                answered_at = Some(now_unix_ms());
                mpl_config::run_dir::write_atomic(&log_path, &serde_json::to_vec(&node.saved())?)?;
            }
            last_tick = Some(tick);
            rt.tick_done()?;
        }
    })();
    rt.write_latency(run_dir)?;
    let (presses, pages) = console.counts();
    let mut report = node.report();
    report["ticks"] = json!(rt.ticks());
    report["presses"] = json!(presses);
    report["pages_at_end"] = json!(pages);
    report["address"] = json!(console.address().to_string());
    mpl_config::run_dir::write_json(
        &mpl_config::run_dir::service_report(run_dir, "console"),
        &report,
    )?;
    outcome
}
