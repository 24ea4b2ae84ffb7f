//! The oracle process: a simulated supervisor. Publishes `truth` (h*, situation) every tick
//! and `instruction` at the end of every instruction period.

use std::path::Path;

use mpl_oracle::{sample_user, Supervisor};
use mpl_runtime::{RunSpec, WaitError};
use mpl_schema::{trim_nul, Episode, EpisodeKind, Instruction, Preference, Topic, Truth};
use serde_json::json;

use mpl_config::launch_file::Loaded;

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
    u32::try_from(e.user_index)
        .ok()
        .and_then(|i| sample_user(seed, split, o.family, i))
        .unwrap_or_else(|| loaded.user.clone())
}

/// The episodes the oracle has supervised: the current one and those before it.
struct Episodes {
    current: Supervisor,
    judging: bool,
    finished: Vec<serde_json::Value>,
    /// Which episode runs (re-announcements are ignored).
    tracker: super::EpisodeTracker,
    /// New starts applied so far.
    starts: u64,
}

impl Episodes {
    /// Applies an `episode` message: start (a new user), reset (same user, from scratch) or
    /// stop (archive; truths go on, instructions pause until the next start).
    fn apply(&mut self, loaded: &Loaded, e: &Episode) {
        let cfg = loaded.file.oracle.supervisor();
        let archive = |ep: &mut Self| {
            if ep.judging {
                ep.finished.push(mpl_nodes::oracle::report(&ep.current));
            }
        };
        match e.kind {
            k if k == EpisodeKind::Start as u32 => {
                if !self.tracker.is_new_start(e) {
                    return;
                }
                archive(self);
                self.current = Supervisor::new(cfg, user_for(loaded, e));
                self.judging = true;
                self.starts += 1;
            }
            k if k == EpisodeKind::Reset as u32 => {
                archive(self);
                self.current = Supervisor::new(cfg, self.current.user().clone());
                self.judging = true;
            }
            _ => {
                archive(self);
                self.judging = false;
                self.tracker.stopped();
            }
        }
    }

    /// The report: the current episode at top level, every episode under `episodes`.
    fn report(&self) -> serde_json::Value {
        let mut all = self.finished.clone();
        let mut report = mpl_nodes::oracle::report(&self.current);
        if self.judging {
            all.push(report.clone());
        }
        report["episodes"] = json!(all);
        report
    }
}

/// Values in one journal record: tick, behaviour R, features I, Ĥ.
const JOURNAL_RECORD: usize = 1 + 4 + 20 + 4;

/// Writes into `r` the journal record of what the oracle observed at `tick`.
fn pack(r: &mut Vec<f64>, tick: u64, behaviour: &[f64; 4], features: &[f64; 20], h: &[f64; 4]) {
    r.clear();
    r.push(tick as f64);
    r.extend_from_slice(behaviour);
    r.extend_from_slice(features);
    r.extend_from_slice(h);
}

/// Publishes the truth of `tick` (h*, situation).
fn publish_truth(
    truths: &mut mpl_runtime::Publisher<Truth>,
    tick: u64,
    origin: u64,
    truth: &mpl_oracle::supervisor::Truth,
) -> anyhow::Result<()> {
    truths.publish(tick, origin, |t| mpl_nodes::oracle::fill_truth(truth, t))?;
    Ok(())
}

/// The inverse of [`pack`].
fn unpack(r: &[f64]) -> (u64, [f64; 4], [f64; 20], [f64; 4]) {
    let mut b = [0.0; 4];
    let mut x = [0.0; 20];
    let mut h = [0.0; 4];
    b.copy_from_slice(&r[1..5]);
    x.copy_from_slice(&r[5..25]);
    h.copy_from_slice(&r[25..29]);
    (r[0] as u64, b, x, h)
}

/// Runs until stopped; writes the intervention log at exit.
pub fn run(loaded: &Loaded, spec: &RunSpec, run_dir: &Path) -> anyhow::Result<()> {
    let fixed = loaded.fixed_preference()?.normalised();
    let mut rt = super::runtime(spec, "oracle")?;
    let mut states = super::answering_states(&rt, loaded)?;
    let mut prefs = rt.subscriber::<Preference>(Topic::Preference)?;
    let mut episodes = rt.subscriber::<Episode>(Topic::Episode)?;
    let mut instructions = rt.publisher::<Instruction>(Topic::Instruction)?;
    let mut truths = rt.publisher::<Truth>(Topic::Truth)?;
    truths.keep_last();
    rt.ready()?;
    let mut ep = Episodes {
        current: Supervisor::new(loaded.file.oracle.supervisor(), loaded.user.clone()),
        judging: false,
        finished: Vec::new(),
        tracker: super::EpisodeTracker::default(),
        starts: 0,
    };
    let series = *loaded.file.run.series.get_ref();
    // New starts applied when the running mission began (a series: one per mission).
    let mut starts_at_mission = 0;
    let mut h_hat = fixed;
    let learner = loaded.reaches(Topic::Preference);
    let shadow = loaded.file.oracle.shadow;
    let mut last_tick: Option<u64> = None;
    let mut journal = None;
    let mut record = Vec::with_capacity(JOURNAL_RECORD);
    let mut resumed_at = None;
    let outcome = (|| -> anyhow::Result<()> {
        match rt.wait_for(&mut episodes, None, |e| e.kind == EpisodeKind::Start as u32) {
            Ok(e) => ep.apply(loaded, &e),
            Err(WaitError::Shutdown) => return Ok(()),
            Err(e) => return Err(e.into()),
        }
        if super::journal::kept(loaded, "oracle") {
            // A restarted oracle judges on from where its predecessor was: it replays what
            // that one observed, and answers its last state again.
            let path = super::journal::path(run_dir, "oracle");
            let (j, records) = super::journal::Journal::open(&path, JOURNAL_RECORD)?;
            let mut last = None;
            for r in &records {
                let (tick, behaviour, features, h) = unpack(r);
                last = Some((
                    tick,
                    ep.current.observe(tick, &behaviour, &features, Some(&h)).0,
                ));
                h_hat = h;
            }
            if let Some((tick, truth)) = last {
                publish_truth(&mut truths, tick, 0, &truth)?;
                last_tick = Some(tick);
                resumed_at = Some(tick + 1);
                tracing::info!(tick, "resumed from the journal of a previous oracle");
            }
            journal = Some(j);
        }
        loop {
            let st = match super::next_state(
                &mut rt,
                &mut states,
                last_tick,
                loaded.file.run.mode,
                learner.then_some(&prefs),
            )? {
                super::NextState::New(st) => st,
                super::NextState::Again(tick) => {
                    super::answer_again(&mut truths, tick)?;
                    continue;
                }
                super::NextState::Stop => return Ok(()),
            };
            // One running pipeline can serve many users one after another.
            while let Some(e) = episodes.try_recv()? {
                let starts = ep.starts;
                ep.apply(loaded, &e);
                if e.kind != EpisodeKind::Start as u32 || ep.starts != starts {
                    // A reset, stop or new user: what was journalled no longer applies.
                    if let Some(j) = &mut journal {
                        j.clear()?;
                    }
                }
            }
            // A series: the tick goes back at the next mission, whose start must be applied
            // before its first state is judged (it may still be on its way).
            let new_mission = last_tick.is_none_or(|t| st.header.tick <= t);
            if series && new_mission {
                while ep.starts == starts_at_mission {
                    let start = EpisodeKind::Start as u32;
                    match rt.wait_for(&mut episodes, None, |e| e.kind == start) {
                        Ok(e) => ep.apply(loaded, &e),
                        Err(WaitError::Shutdown) => return Ok(()),
                        Err(e) => return Err(e.into()),
                    }
                }
                starts_at_mission = ep.starts;
            }
            if learner {
                // Lockstep: the learner's Ĥ of this very tick (deterministic patience).
                match super::preference_for(
                    &mut rt,
                    &mut prefs,
                    st.header.tick,
                    loaded.file.run.mode,
                ) {
                    Ok(Some(h)) => h_hat = h,
                    Ok(None) => {}
                    Err(WaitError::Shutdown) => return Ok(()),
                    Err(e) => return Err(e.into()),
                }
            }
            let tick = st.header.tick;
            let origin = st.header.publish_ns;
            if journal.is_some() {
                pack(&mut record, tick, &st.behaviour, &st.features, &h_hat);
            }
            let (truth, report) =
                ep.current
                    .observe(tick, &st.behaviour, &st.features, Some(&h_hat));
            drop(st);
            // A shadow beside a person only judges (its report), and instructs nobody.
            if let (Some(r), true, false) = (report, ep.judging, shadow) {
                instructions.publish(tick, origin, |m| {
                    mpl_nodes::oracle::fill_instruction(&r, tick, m)
                })?;
            }
            // Journalled once the instruction is out, so a replay never withholds one (an
            // oracle killed in between sends it again; the learner ignores the repeat).
            if let Some(j) = &mut journal {
                j.append(&record)?;
            }
            // Truth last: in lockstep physics waits for it, so the instruction of the tick is
            // out before physics moves on.
            publish_truth(&mut truths, tick, origin, &truth)?;
            last_tick = Some(tick);
            rt.tick_done()?;
        }
    })();
    rt.write_latency(run_dir)?;
    let mut report = ep.report();
    report["ticks"] = json!(rt.ticks());
    report["shadow"] = json!(shadow);
    report["resumed_at_tick"] = json!(resumed_at);
    report["state_invalid_dropped"] = json!(states.stats().invalid);
    mpl_config::run_dir::write_json(
        &mpl_config::run_dir::service_report(run_dir, "oracle"),
        &report,
    )?;
    outcome
}
