//! The learner process: adapts the preference model to the supervisor's instructions and
//! publishes Ĥ for every state. Never reads `truth`.

use std::collections::VecDeque;
use std::path::Path;

use mpl_runtime::{RunSpec, Runtime};
use mpl_schema::{Episode, EpisodeKind, Instruction, Preference, SourceId, State, Topic};
use serde_json::json;

use crate::launch_file::Loaded;

/// States whose features are kept for instructions that refer to them.
const RECENT: usize = 256;

/// Runs until stopped.
pub fn run(loaded: &Loaded, spec: &RunSpec, run_dir: &Path) -> anyhow::Result<()> {
    let mut learner = crate::pipeline::adapter(loaded)?;
    let mut rt = Runtime::new(spec, SourceId::Learner, "learner")?;
    let mut states = rt.subscriber::<State>(Topic::State)?;
    let mut instructions = rt.subscriber_with_buffer::<Instruction>(Topic::Instruction, 16)?;
    let mut episodes = rt.subscriber::<Episode>(Topic::Episode)?;
    let mut prefs = rt.publisher::<Preference>(Topic::Preference)?;
    rt.ready()?;
    let mut recent: VecDeque<(u64, [f64; 20])> = VecDeque::with_capacity(RECENT);
    let mut tracker = super::EpisodeTracker::default();
    let mut used = 0u64;
    let mut last_tick = None;
    let outcome = (|| -> anyhow::Result<()> {
        loop {
            let Some(st) =
                super::next_state(&mut rt, &mut states, last_tick, loaded.file.run.mode)?
            else {
                return Ok(());
            };
            // A new user (or a reset) goes back to the meta-trained weights.
            while let Some(e) = episodes.try_recv()? {
                if e.kind == EpisodeKind::Reset as u32 || tracker.is_new_start(&e) {
                    learner.reset();
                }
            }
            // Instructions of earlier ticks are in (lockstep: published before this state).
            while let Some(ins) = instructions.try_recv()? {
                if ins.intervening == 1 {
                    if let Some((_, x)) = recent.iter().find(|(t, _)| *t == ins.state_tick) {
                        learner.instruct(x, &ins.ins);
                        used += 1;
                    }
                }
            }
            let tick = st.header.tick;
            let origin = st.header.publish_ns;
            if recent.len() == RECENT {
                recent.pop_front();
            }
            recent.push_back((tick, st.features));
            let (h, h_physical) = crate::pipeline::preference_of(&learner.predict(&st.features));
            drop(st);
            prefs.publish(tick, origin, |p| {
                p.h = h;
                p.h_physical = h_physical;
                p.updates = learner.updates();
                p.reserved = 0;
            })?;
            last_tick = Some(tick);
            rt.tick_done()?;
        }
    })();
    rt.write_latency(run_dir)?;
    crate::run_dir::write_json(
        &crate::run_dir::service_report(run_dir, "learner"),
        &json!({
            "service": "learner",
            "ticks": rt.ticks(),
            "model": loaded.file.learner.model_path(&loaded.base_dir),
            "instructions_used": used,
            "updates_current_user": learner.updates(),
            "instruction_invalid_dropped": instructions.stats().invalid,
        }),
    )?;
    outcome
}
