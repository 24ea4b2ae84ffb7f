//! The oracle process: a simulated supervisor. Publishes `truth` (h*, situation) every tick
//! and `instruction` at the end of every instruction period.

use std::path::Path;

use mpl_oracle::{sample_users, Supervisor};
use mpl_runtime::{RunSpec, Runtime, WaitError};
use mpl_schema::{
    trim_nul, Episode, EpisodeKind, Instruction, Preference, SourceId, State, Topic, Truth,
};
use serde_json::json;

use crate::launch_file::{Loaded, Mode};

/// The user an `episode` start names: the id from the user file, else the sampled index.
fn user_for(loaded: &Loaded, e: &Episode) -> mpl_oracle::User {
    let id = String::from_utf8_lossy(trim_nul(&e.user_id)).into_owned();
    if id == loaded.user.id {
        return loaded.user.clone();
    }
    let o = &loaded.file.oracle;
    if let Some(file) = &o.users {
        if let Ok(users) = mpl_oracle::load_users(&loaded.base_dir.join(file.get_ref())) {
            if let Some(u) = users.into_iter().find(|u| u.id == id) {
                return u;
            }
        }
    }
    let (seed, split) = o
        .sample
        .as_ref()
        .map(|s| (s.get_ref().seed, s.get_ref().split.split()))
        .unwrap_or((0, mpl_oracle::Split::Test));
    sample_users(seed, split, o.family, e.user_index as usize + 1)
        .pop()
        .unwrap_or_else(|| loaded.user.clone())
}

/// Runs until stopped; writes the intervention log at exit.
pub fn run(loaded: &Loaded, spec: &RunSpec, run_dir: &Path) -> anyhow::Result<()> {
    let cfg = loaded.file.oracle.supervisor();
    let fixed = crate::pipeline::fixed_preference(loaded)?.normalised();
    let mut rt = Runtime::new(spec, SourceId::Oracle, "oracle")?;
    let mut states = rt.subscriber::<State>(Topic::State)?;
    let mut prefs = rt.subscriber::<Preference>(Topic::Preference)?;
    let mut episodes = rt.subscriber::<Episode>(Topic::Episode)?;
    let mut instructions = rt.publisher::<Instruction>(Topic::Instruction)?;
    let mut truths = rt.publisher::<Truth>(Topic::Truth)?;
    rt.ready()?;
    let mut sup = Supervisor::new(cfg, loaded.user.clone());
    let mut h_hat = fixed;
    let mut last_tick: Option<u64> = None;
    let outcome = (|| -> anyhow::Result<()> {
        let start = match rt.wait_for(&mut episodes, None, |e| e.kind == EpisodeKind::Start as u32)
        {
            Ok(e) => e,
            Err(WaitError::Shutdown) => return Ok(()),
            Err(e) => return Err(e.into()),
        };
        sup = Supervisor::new(cfg, user_for(loaded, &start));
        drop(start);
        loop {
            let mut st = match rt.wait_for(&mut states, None, |s| Some(s.header.tick) != last_tick)
            {
                Ok(s) => s,
                Err(WaitError::Shutdown) => return Ok(()),
                Err(e) => return Err(e.into()),
            };
            if loaded.file.run.mode == Mode::Realtime {
                while let Some(newer) = states.try_recv()? {
                    st = newer;
                }
            }
            if let Some(p) = prefs.latest()? {
                h_hat = p.h;
            }
            let tick = st.header.tick;
            let origin = st.header.publish_ns;
            let (truth, report) = sup.observe(tick, &st.behaviour, &st.features, Some(&h_hat));
            drop(st);
            if let Some(r) = report {
                instructions.publish(tick, origin, |m| {
                    m.ins = r.judgement.ins;
                    m.judged = r.judgement.judged;
                    m.intervening = u32::from(r.judgement.intervening());
                    m.behaviour = r.behaviour;
                    m.state_tick = tick;
                })?;
            }
            // Truth last: in lockstep physics waits for it, so the instruction of the tick is
            // out before physics moves on.
            truths.publish(tick, origin, |t| {
                t.h_star = truth.h_star;
                t.situation = truth.situation;
                t.reserved = 0;
            })?;
            last_tick = Some(tick);
            rt.tick_done()?;
        }
    })();
    let mut report = crate::pipeline::oracle_report(&sup);
    report["ticks"] = json!(rt.ticks());
    report["state_invalid_dropped"] = json!(states.stats().invalid);
    crate::run_dir::write_json(&crate::run_dir::service_report(run_dir, "oracle"), &report)?;
    outcome
}
