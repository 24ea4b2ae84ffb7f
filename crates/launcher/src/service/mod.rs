//! `mpl service NAME`: one pipeline service as its own process (started by `mpl launch`).

pub(crate) mod console;
pub(crate) mod flocking;
pub(crate) mod journal;
pub(crate) mod learner;
mod logger;
mod oracle;
pub(crate) mod physics;
pub(crate) mod planner;
pub(crate) mod recorder;
mod standin;
mod tunnel;

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use mpl_runtime::RunSpec;

use mpl_config::launch_file::{self, Loaded};

/// What every service shell is started with.
pub struct ServiceArgs {
    /// The run directory (holds launch.toml as used, logs, reports).
    pub run_dir: PathBuf,
    /// The run id (iceoryx2 root and prefix).
    pub run_id: String,
    /// The folder of the original launch file (relative paths resolve against it).
    pub base_dir: PathBuf,
}

fn load(run_dir: &Path, base_dir: &Path) -> anyhow::Result<Loaded> {
    let path = mpl_config::run_dir::launch_file(run_dir);
    launch_file::load_with_base(&path, &[], base_dir).context("loading the run's launch file")
}

/// Runs service `name` until it finishes or is asked to stop. A failure is written to the
/// service's log, if it can be (its log may be on the full disk that made it fail), and ends
/// the process with exit code 1, or [`mpl_config::run_dir::EXIT_NO_SPACE`] when the disk is
/// full: never a panic on a write error.
pub fn run(name: &str, args: &ServiceArgs) -> anyhow::Result<()> {
    let Err(e) = run_service(name, args) else {
        return Ok(());
    };
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "error: {e:#}");
    let latency_full = e.chain().any(|c| {
        matches!(c.downcast_ref::<mpl_runtime::RuntimeError>(),
            Some(mpl_runtime::RuntimeError::LatencyFile { cause, .. })
                if mpl_config::run_dir::is_disk_full(cause))
    });
    let code = match latency_full || mpl_config::run_dir::error_is_disk_full(&e) {
        true => mpl_config::run_dir::EXIT_NO_SPACE,
        false => 1,
    };
    std::process::exit(code)
}

fn run_service(name: &str, args: &ServiceArgs) -> anyhow::Result<()> {
    let loaded = load(&args.run_dir, &args.base_dir)?;
    let trace = *loaded.file.run.trace.get_ref();
    let spec = RunSpec::new(&args.run_id, loaded.file.run.wakeup)?
        .traced(trace.then(|| mpl_runtime::trace::file::dir(&args.run_dir)));
    if let Some(cpu) = loaded
        .service(name)
        .and_then(|s| launch_file::cpu::requested(&s.cpu))
    {
        launch_file::cpu::pin(cpu).with_context(|| format!("pinning {name} to CPU {cpu}"))?;
    }
    std::fs::create_dir_all(args.run_dir.join("services"))
        .context("creating the services report directory")?;
    match name {
        "physics" if loaded.file.replay.is_some() => standin::run(&loaded, &spec, &args.run_dir),
        "physics" => physics::run(&loaded, &spec, &args.run_dir),
        "planner" => planner::run(&loaded, &spec, &args.run_dir),
        "flocking" => flocking::run(&loaded, &spec, &args.run_dir),
        "oracle" => oracle::run(&loaded, &spec, &args.run_dir),
        "console" => console::run(&loaded, &spec, &args.run_dir),
        "learner" => learner::run(&loaded, &spec, &args.run_dir),
        "recorder" => recorder::run(&loaded, &spec, &args.run_dir),
        "logger" => logger::run(&loaded, &spec, &args.run_dir),
        crate::hosts::TUNNEL => tunnel::run(&loaded, &spec, &args.run_dir),
        other => bail!(
            "unknown service '{other}'; available: {} (a user's own node runs its own command)",
            mpl_config::registry::built_in_names()
        ),
    }
}

/// The runtime of built-in service `name`: its node in the run, stamping what it publishes
/// with the registry's source id.
pub(crate) fn runtime(
    spec: &RunSpec,
    name: &str,
) -> Result<mpl_runtime::Runtime, mpl_runtime::RuntimeError> {
    // Every caller names itself with a literal of the registry.
    let source =
        mpl_config::registry::built_in(name).map_or(mpl_schema::SourceId::Tool, |b| b.source);
    mpl_runtime::Runtime::new(spec, source, name)
}

/// The `state` publisher of a run's physics (or its replay stand-in): beside every reader it
/// wakes the planner, which reads one state per planning period, on planning ticks only.
pub(crate) fn state_publisher(
    rt: &mpl_runtime::Runtime,
    loaded: &Loaded,
) -> Result<mpl_runtime::Publisher<mpl_schema::State>, mpl_runtime::RuntimeError> {
    rt.publisher_waking_every(mpl_schema::Topic::State, loaded.plan_schedule().period)
}

/// The `state` subscriber of a stage that answers every state after the learner's Ĥ of it
/// (flocking, the oracle): in lockstep with a learner it sleeps on Ĥ ([`next_state`]), so
/// physics' state need not wake it, and is opened without a wakeup.
pub(crate) fn answering_states(
    rt: &mpl_runtime::Runtime,
    loaded: &Loaded,
) -> Result<mpl_runtime::Subscriber<mpl_schema::State>, mpl_runtime::RuntimeError> {
    let woken_by_learner = loaded.file.run.mode == launch_file::Mode::Lockstep
        && loaded.reaches(mpl_schema::Topic::Preference);
    match woken_by_learner {
        true => rt.subscriber_unwoken(mpl_schema::Topic::State),
        false => rt.subscriber(mpl_schema::Topic::State),
    }
}

/// The learner's Ĥ (normalised) for the state of `tick`: in lockstep exactly that tick's
/// (waiting for it), in real time the newest one (None until one arrived).
pub(crate) fn preference_for(
    rt: &mut mpl_runtime::Runtime,
    sub: &mut mpl_runtime::Subscriber<mpl_schema::Preference>,
    tick: u64,
    mode: launch_file::Mode,
) -> Result<Option<[f64; 4]>, mpl_runtime::WaitError> {
    match mode {
        launch_file::Mode::Lockstep => Ok(Some(rt.wait_tick(sub, tick, None)?.h)),
        launch_file::Mode::Realtime => Ok(sub.latest()?.map(|p| p.h)),
    }
}

/// What a downstream service does next with the `state` topic.
pub(crate) enum NextState {
    /// A state to process.
    New(mpl_runtime::Received<mpl_schema::State>),
    /// Lockstep: physics sent the state of this already answered tick again (it was
    /// restarted, or a peer was slow): send the same answer again.
    Again(u64),
    /// A stop was requested.
    Stop,
}

/// The next state a downstream service processes: in lockstep the next one (a repeat of
/// `last_tick` is [`NextState::Again`]), in real time the newest queued.
///
/// `answers`: lockstep, the learner's Ĥ when this service waits for it after each state; the
/// wait then sleeps on Ĥ (published after its state) and the process wakes once per tick.
pub(crate) fn next_state(
    rt: &mut mpl_runtime::Runtime,
    states: &mut mpl_runtime::Subscriber<mpl_schema::State>,
    last_tick: Option<u64>,
    mode: launch_file::Mode,
    answers: Option<&mpl_runtime::Subscriber<mpl_schema::Preference>>,
) -> anyhow::Result<NextState> {
    let lockstep = mode == launch_file::Mode::Lockstep;
    let wanted = |s: &mpl_schema::State| lockstep || Some(s.header.tick) != last_tick;
    let got = match answers.filter(|_| lockstep) {
        Some(prefs) => rt.wait_for_woken_by(states, prefs, None, wanted),
        None => rt.wait_for(states, None, wanted),
    };
    let mut st = match got {
        Ok(s) => s,
        Err(mpl_runtime::WaitError::Shutdown) => return Ok(NextState::Stop),
        Err(e) => return Err(e.into()),
    };
    if lockstep {
        if Some(st.header.tick) == last_tick {
            return Ok(NextState::Again(st.header.tick));
        }
        return Ok(NextState::New(st));
    }
    while let Some(newer) = states.try_recv()? {
        // The state this one replaces was never answered: its tick's deadline is missed.
        st = newer;
        rt.missed_deadlines(1);
    }
    Ok(NextState::New(st))
}

/// Answers a repeated lockstep state with the answer already given for it (`publisher`
/// must [`keep_last`](mpl_runtime::Publisher::keep_last)).
pub(crate) fn answer_again<T: mpl_schema::Message>(
    publisher: &mut mpl_runtime::Publisher<T>,
    tick: u64,
) -> anyhow::Result<()> {
    if publisher.last_tick() == Some(tick) {
        publisher.republish()?;
    }
    Ok(())
}

/// Tells a new site from physics publishing the same one again (a restarted physics does, and
/// taking it anew would drop what the stage built on it, such as the plan's region walls).
#[derive(Debug, Default)]
pub(crate) struct SceneSeen {
    /// The last scene's bytes after its header.
    last: Option<Vec<u8>>,
}

impl SceneSeen {
    /// True when `scene` differs from the last one seen (which it becomes).
    pub fn is_new(&mut self, scene: &mpl_runtime::Received<mpl_schema::Scene>) -> bool {
        // `header` is the first field of every message (repr(C)).
        let body = &scene.bytes()[std::mem::size_of::<mpl_schema::Header>()..];
        if self.last.as_deref() == Some(body) {
            return false;
        }
        self.last = Some(body.to_vec());
        true
    }
}

/// Tells a new episode's start from the launcher announcing the running one again (it does
/// so whenever a service comes back after a restart).
#[derive(Debug, Default)]
pub(crate) struct EpisodeTracker {
    /// (user id, user index, seed, method) of the running episode's start.
    running: Option<([u8; mpl_schema::ID_LEN], u64, u64, u32)>,
}

impl EpisodeTracker {
    /// True when `e` is a start of an episode other than the running one (which it becomes).
    pub fn is_new_start(&mut self, e: &mpl_schema::Episode) -> bool {
        if e.kind != mpl_schema::EpisodeKind::Start as u32 {
            return false;
        }
        let key = Some((e.user_id, e.user_index, e.seed, e.method));
        let new = self.running != key;
        self.running = key;
        new
    }

    /// The running episode as a string key (user id, index, seed, method), if one runs.
    pub fn running_key(&self) -> Option<String> {
        self.running.map(|(id, index, seed, method)| {
            let id: String = id.iter().map(|b| format!("{b:02x}")).collect();
            format!("{id}:{index}:{seed}:{method}")
        })
    }

    /// No episode runs any more (after a stop).
    pub fn stopped(&mut self) {
        self.running = None;
    }
}
