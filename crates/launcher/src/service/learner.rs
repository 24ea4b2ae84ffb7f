//! The learner process: adapts the preference model to the supervisor's instructions and
//! publishes Ĥ for every state. Never reads `truth`.

use std::path::Path;

use mpl_learner::online::Checkpoint;
use mpl_nodes::learner::LearnerNode;
use mpl_runtime::RunSpec;
use mpl_schema::{Episode, EpisodeKind, Instruction, Preference, State, Topic};
use serde_json::json;

use mpl_config::launch_file::Loaded;

/// Where the learner keeps the running user's adapted state (written after every update).
fn checkpoint_path(run_dir: &Path) -> std::path::PathBuf {
    mpl_config::run_dir::restart_file(run_dir, mpl_config::registry::LEARNER_CHECKPOINT)
}

/// What the checkpoint file holds.
#[derive(serde::Serialize)]
struct CheckpointFile<'a> {
    /// The running episode's key (user id, index, seed, method).
    episode: &'a Option<String>,
    /// The state tick of the last instruction used.
    tick: u64,
    /// The adapted user.
    state: &'a Checkpoint,
}

/// Writes the checkpoint after an update, atomically: compact JSON straight from the
/// checkpoint (some 120 KB of numbers, written on the critical path of its tick).
fn save_checkpoint(
    run_dir: &Path,
    episode: &Option<String>,
    tick: u64,
    state: &Checkpoint,
) -> anyhow::Result<()> {
    let text = serde_json::to_vec(&CheckpointFile {
        episode,
        tick,
        state,
    })?;
    Ok(mpl_config::run_dir::write_atomic(
        &checkpoint_path(run_dir),
        &text,
    )?)
}

/// The checkpoint a previous learner process of this run left: (episode key, state, state
/// tick of the last instruction it used).
fn saved_checkpoint(run_dir: &Path) -> Option<(String, Checkpoint, Option<u64>)> {
    let text = std::fs::read_to_string(checkpoint_path(run_dir)).ok()?;
    let v: serde_json::Value = match serde_json::from_str(&text) {
        Ok(v) => v,
        Err(e) => {
            tracing::warn!("ignoring an unreadable learner checkpoint: {e}");
            return None;
        }
    };
    let key = v["episode"].as_str()?.to_string();
    let tick = v["tick"].as_u64();
    match serde_json::from_value(v["state"].clone()) {
        Ok(c) => Some((key, c, tick)),
        Err(e) => {
            tracing::warn!("ignoring an unreadable learner checkpoint: {e}");
            None
        }
    }
}

/// Runs until stopped.
pub fn run(loaded: &Loaded, spec: &RunSpec, run_dir: &Path) -> anyhow::Result<()> {
    let mut learner = LearnerNode::new(loaded.adapter()?);
    let mut rt = super::runtime(spec, "learner")?;
    let mut states = rt.subscriber::<State>(Topic::State)?;
    let mut instructions = rt.subscriber_with_buffer::<Instruction>(Topic::Instruction, 16)?;
    let mut episodes = rt.subscriber::<Episode>(Topic::Episode)?;
    let mut prefs = rt.publisher::<Preference>(Topic::Preference)?;
    prefs.keep_last();
    rt.ready()?;
    let mut tracker = super::EpisodeTracker::default();
    let mut used = 0u64;
    let mut last_tick = None;
    let mut saved = saved_checkpoint(run_dir);
    let mut resumed_at = None;
    let series = *loaded.file.run.series.get_ref();
    let outcome = (|| -> anyhow::Result<()> {
        loop {
            let st = match super::next_state(
                &mut rt,
                &mut states,
                last_tick,
                loaded.file.run.mode,
                None,
            )? {
                super::NextState::New(st) => st,
                super::NextState::Again(tick) => {
                    super::answer_again(&mut prefs, tick)?;
                    continue;
                }
                super::NextState::Stop => return Ok(()),
            };
            // A series' next mission (the tick goes back): a new user from the meta-trained
            // weights; instructions about the last mission's states find nothing to refer to.
            if series && last_tick.is_some_and(|t| st.header.tick <= t) {
                learner.reset(true);
            }
            // A new user (or a reset) goes back to the meta-trained weights.
            while let Some(e) = episodes.try_recv()? {
                if e.kind == EpisodeKind::Reset as u32 {
                    learner.reset(false);
                    saved = None;
                } else if tracker.is_new_start(&e) {
                    learner.reset(false);
                    // A restarted learner resumes the user it was adapting to.
                    if let Some((key, c, tick)) = saved.take() {
                        if tracker.running_key().as_deref() == Some(key.as_str()) {
                            match learner.restore(&c, tick) {
                                Ok(()) => resumed_at = Some(c.updates),
                                Err(e) => tracing::warn!("not resuming the checkpoint: {e}"),
                            }
                        }
                    }
                }
            }
            // Instructions of earlier ticks are in (lockstep: published before this state).
            while let Some(ins) = instructions.try_recv()? {
                if learner.instruct(&ins) {
                    used += 1;
                    save_checkpoint(
                        run_dir,
                        &tracker.running_key(),
                        ins.state_tick,
                        &learner.checkpoint(),
                    )?;
                }
            }
            let tick = st.header.tick;
            let origin = st.header.publish_ns;
            let features = st.features;
            drop(st);
            prefs.publish(tick, origin, |p| learner.predict(tick, &features, p))?;
            last_tick = Some(tick);
            rt.tick_done()?;
        }
    })();
    rt.write_latency(run_dir)?;
    mpl_config::run_dir::write_json(
        &mpl_config::run_dir::service_report(run_dir, "learner"),
        &json!({
            "service": "learner",
            "ticks": rt.ticks(),
            "model": loaded.file.learner.model_path(&loaded.base_dir),
            "instructions_used": used,
            "updates_current_user": learner.updates(),
            "resumed_at_update": resumed_at,
            "instruction_invalid_dropped": instructions.stats().invalid,
        }),
    )?;
    outcome
}
