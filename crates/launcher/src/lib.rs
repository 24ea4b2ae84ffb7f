//! The launcher layer: `mpl launch` (start the services of a launch file in dependency order,
//! show readiness, supervise them with their restart policies, stop them all cleanly, write
//! the run directory), the service processes (`mpl service NAME`: ports, waits, journals and
//! checkpoints around the node cores of `mpl-nodes`) and `mpl replay` with its stand-in for
//! physics.

pub(crate) mod child;
pub mod director;
pub mod disk;
mod exit;
pub mod hosts;
pub mod latency;
pub mod liveness;
pub mod replay;
mod run_lock;
pub mod service;
pub(crate) mod sidecar;
mod start;
mod summary;
mod supervise;
pub mod trace;
mod user_node;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use mpl_runtime::{shutdown, RunSpec, Runtime};
use mpl_schema::{Episode, Health, Observed, SourceId, Topic};

use child::Supervised;
use director::{Director, OneEpisode};
use liveness::Stall;
use mpl_config::launch_file::{self, Loaded};
use start::start_all;
use supervise::{stop_all, supervise};

/// Options of `mpl launch`.
pub struct LaunchArgs {
    /// The launch file.
    pub file: PathBuf,
    /// `--ticks N`.
    pub ticks: Option<u64>,
    /// `--mode lockstep|realtime`.
    pub mode: Option<String>,
    /// `--run-dir DIR`.
    pub run_dir: Option<PathBuf>,
    /// `--set section.key=value`.
    pub sets: Vec<String>,
    /// `--host NAME`: start only that host's services (and its tunnel to the others).
    pub host: Option<String>,
}

/// How a run ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// Physics simulated every tick.
    Completed,
    /// A stop signal to the launcher (SIGINT, SIGTERM, SIGHUP or SIGQUIT; None: a stop
    /// requested otherwise).
    Interrupted(Option<i32>),
    /// A service failed and its policy did not bring it back.
    Failed(String),
    /// The liveness rule stopped the run: no tick within its bound, or a stage that publishes
    /// only invalid messages.
    Stuck(Stall),
}

impl Outcome {
    /// Process exit code of `mpl launch`: 0 completed, 1 failed or stuck, 128 + the signal
    /// when a signal ended the run (130 for Ctrl-C, as shells and systemd count it).
    pub fn exit_code(&self) -> i32 {
        match self {
            Outcome::Completed => 0,
            Outcome::Failed(_) | Outcome::Stuck(_) => 1,
            Outcome::Interrupted(sig) => 128 + sig.unwrap_or(libc::SIGINT),
        }
    }
}

pub(crate) fn say(msg: &str) {
    eprintln!("[mpl] {msg}");
}

/// Runs `mpl launch`; returns the process exit code.
pub fn launch(args: LaunchArgs) -> anyhow::Result<i32> {
    let mut overrides = args.sets.clone();
    if let Some(t) = args.ticks {
        overrides.push(format!("run.ticks={t}"));
    }
    if let Some(m) = &args.mode {
        overrides.push(format!("run.mode=\"{m}\""));
    }
    let loaded = match launch_file::load(&args.file, &overrides) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(2);
        }
    };
    let host = match hosts::chosen(&loaded, args.host.as_deref()) {
        Ok(h) => h,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(2);
        }
    };
    if host.is_none() && !loaded.hosts().is_empty() {
        say("[hosts] declared, no --host: every service runs on this machine");
    }
    run_loaded_on(
        &loaded,
        args.run_dir,
        &mut OneEpisode { loaded: &loaded },
        host.as_deref(),
    )
}

/// Runs a loaded launch file with `director` deciding its episodes (run directory: `run_dir`
/// or runs/<time>-<name>); returns the process exit code (2: its model or logger could not
/// be prepared).
pub fn run_loaded(
    loaded: &Loaded,
    run_dir: Option<PathBuf>,
    director: &mut dyn Director,
) -> anyhow::Result<i32> {
    run_loaded_on(loaded, run_dir, director, None)
}

/// As [`run_loaded`], on host `host` of the launch file's `[hosts]` (None: every service
/// here): that host's services and its tunnel; the owner (physics' host) directs the
/// episodes and writes `summary.json`, every other host `host.json`.
pub fn run_loaded_on(
    loaded: &Loaded,
    run_dir: Option<PathBuf>,
    director: &mut dyn Director,
    host: Option<&str>,
) -> anyhow::Result<i32> {
    let plan = match host.map(|h| hosts::plan(loaded, h)).transpose() {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e:#}");
            return Ok(2);
        }
    };
    // A service of this launch runs here: every one without hosts, this host's with them.
    let here = |n: &str| loaded.has(n) && host.is_none_or(|h| loaded.host_of(n) == Some(h));
    let mut follower = director::Follower;
    let director: &mut dyn Director = match &plan {
        Some(p) if !p.owns() => &mut follower,
        _ => director,
    };
    if let Some(h) = host {
        // Every service learns its host from here (the tunnel needs it).
        std::env::set_var(hosts::HOST_VAR, h);
    }
    let chatty = director.chatty();
    let say = |m: &str| {
        if chatty {
            say(m)
        }
    };
    if here("learner") {
        if let Err(e) = mpl_train::ensure_model(loaded) {
            eprintln!("error: [learner] model: {e:#}");
            return Ok(2);
        }
    }
    let python_users = match (here("logger"), user_node::needs_python(loaded)) {
        (true, true) => Some("[logger] and the {python} nodes"),
        (true, false) => Some("[logger]"),
        (false, true) => Some("the {python} nodes"),
        (false, false) => None,
    };
    if here("logger") {
        if let Err(e) = sidecar::live_ports_free(&loaded.file.logger) {
            eprintln!("error: {e}");
            return Ok(2);
        }
    }
    if here("console") {
        let c = &loaded.file.console;
        if let Err(e) = std::net::TcpListener::bind((c.bind, c.port)) {
            eprintln!(
                "error: the console cannot listen on {}:{} ({e}); is another run's console \
                 still open? Choose another port with --set console.port=N",
                c.bind, c.port
            );
            return Ok(2);
        }
    }
    if let Some(who) = python_users {
        if let Err(e) = sidecar::ensure_venv() {
            eprintln!("error: {who}: {e:#}");
            return Ok(2);
        }
    }
    shutdown::install();
    let swept = mpl_runtime::sweep::sweep();
    if !swept.runs.is_empty() || !swept.files.is_empty() {
        say(&format!(
            "swept {} stale run(s) and {} file(s) left by a launcher that did not exit cleanly",
            swept.runs.len(),
            swept.files.len()
        ));
    }
    let stamp = chrono::Local::now().format("%Y%m%d-%H%M%S").to_string();
    let name = loaded.file.name.get_ref().clone();
    let run_id = format!("{stamp}-{name}-{:04x}", std::process::id() & 0xffff);
    let run_dir = match run_dir {
        Some(d) => d,
        None => default_run_dir(&stamp, &name),
    };
    // Everything the run writes is private to its user (files 0600, folders 0700; the
    // services inherit the mask), the mask restored when the run ends.
    let _umask = run_lock::PrivateUmask::set();
    if let Err(e) = run_lock::private_dirs(&run_dir) {
        eprintln!("error: {e:#}");
        return Ok(2);
    }
    // Held until this function returns: a second launch into the same folder is refused.
    let _lock = match run_lock::RunLock::take(&run_dir, &run_id) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("error: {e:#}");
            return Ok(2);
        }
    };
    mpl_config::run_dir::write_atomic(
        &mpl_config::run_dir::launch_file(&run_dir),
        loaded.text.as_bytes(),
    )?;
    let spec = RunSpec::new(&run_id, loaded.file.run.wakeup)?;
    say(&format!("run {run_id} -> {}", run_dir.display()));

    let started = Instant::now();
    let mut services: Vec<Supervised> = match host {
        Some(h) => hosts::services(loaded, h),
        None => loaded
            .order
            .iter()
            .map(|n| {
                let section = loaded.service(n).cloned().unwrap_or_default();
                Supervised::new(n, section, loaded.user_node(n).cloned())
            })
            .collect(),
    };
    // Journals and the learner's and flocking's checkpoints serve restarts within one run:
    // none of an earlier run in a reused directory (a learner would resume that run's user,
    // flocking its position on the route).
    remove_journals(&run_dir, &services);
    remove_recordings(&run_dir, say);
    if loaded.has("console") {
        // The run's token, read by the console (and by a restarted one: the URL stays).
        let token = match &loaded.file.console.token {
            Some(t) => t.get_ref().clone(),
            None => mpl_console::access::new_token(),
        };
        mpl_config::run_dir::write_atomic(
            &mpl_config::run_dir::restart_file(&run_dir, service::console::TOKEN_FILE),
            token.as_bytes(),
        )?;
    }
    for s in mpl_config::registry::BUILT_IN {
        for file in s.restart_files {
            let _ = std::fs::remove_file(mpl_config::run_dir::restart_file(&run_dir, file));
        }
    }
    let mut missing: Vec<String> = Vec::new();
    let outcome = {
        let rt = Runtime::new(&spec, SourceId::Launcher, "launcher")?;
        let mut ports = supervise::Ports {
            health: rt.subscriber_with_buffer::<Health>(
                Topic::Health,
                mpl_runtime::settings(Topic::Health).max_buffer,
            )?,
            episodes: rt.publisher::<Episode>(Topic::Episode)?,
            observed: rt.publisher::<Observed>(Topic::Observed)?,
        };
        let started = start_all(
            loaded,
            &spec,
            &run_dir,
            &mut services,
            &mut ports.health,
            chatty,
        );
        let outcome = match started {
            Ok(()) => match director.begin(&mut ports.episodes) {
                Err(e) => Outcome::Failed(format!("{e:#}")),
                Ok(()) => supervise(loaded, &spec, &run_dir, &mut services, &mut ports, director)
                    .unwrap_or_else(|e| Outcome::Failed(format!("{e:#}"))),
            },
            Err(o) => o,
        };
        let grace = Duration::from_secs_f64(*loaded.file.run.grace_s.get_ref());
        // The tunnel stops last: the reports cross it first.
        let (tunnel, pipeline) = match plan.is_some() {
            true => services.split_at_mut(1),
            false => services.split_at_mut(0),
        };
        stop_all(pipeline, grace);
        // Reports cross only a tunnel that connected.
        let connected = tunnel
            .first()
            .is_some_and(|t| t.phase == child::Phase::Ready);
        let heartbeat = Duration::from_secs_f64(*loaded.file.run.heartbeat_timeout_s.get_ref());
        let lost = hosts::silent(pipeline, heartbeat);
        if let Some(p) = plan.as_ref().filter(|_| connected) {
            let limit = grace + Duration::from_secs(10);
            match p.owns() {
                _ if lost.contains(&p.owner) => {}
                true => match hosts::take_over(&rt, &run_dir, p, &lost, limit) {
                    Ok(m) => missing = m.into_iter().chain(lost.iter().cloned()).collect(),
                    Err(e) => say(&format!("the other hosts' reports: {e:#}")),
                },
                false => {
                    if let Err(e) = hosts::hand_over(&rt, &run_dir, p, pipeline, limit) {
                        say(&format!("{e:#}"));
                    }
                }
            }
        }
        stop_all(tunnel, grace);
        remove_journals(&run_dir, &services);
        drop(ports);
        if let Err(e) = rt.write_latency(&run_dir) {
            say(&format!("{e}"));
        }
        drop(rt);
        outcome
    };
    let removed = spec.remove_resources();
    let wall = started.elapsed().as_secs_f64();
    let hosts_block = plan
        .as_ref()
        .map(|p| hosts::summary_block(&run_dir, p, &missing));
    let file = match &plan {
        Some(p) if !p.owns() => "host.json",
        _ => "summary.json",
    };
    let kept = summary::write(
        &run_dir,
        loaded,
        &spec,
        &services,
        &outcome,
        wall,
        removed,
        summary::Extra {
            file,
            hosts: hosts_block,
        },
    )?;
    // A host that does not own the run has only its own services' latency files.
    let mut names: Vec<String> = services
        .iter()
        .filter(|s| s.remote.is_none() || plan.as_ref().is_some_and(|p| p.owns()))
        .map(|s| s.name.clone())
        .collect();
    names.push("launcher".into());
    if let Err(e) = latency::write(&run_dir, loaded, &spec, &names, file) {
        say(&format!("latency table not written: {e:#}"));
    }
    // The spans go into the rerun log where the logger wrote it.
    let timeline = match here("logger") {
        true => trace::rerun_log::add(&run_dir, loaded),
        false => Ok(None),
    };
    match &outcome {
        Outcome::Completed => say(&format!(
            "run completed in {wall:.2} s; summary in {}",
            run_dir.join(file).display()
        )),
        Outcome::Interrupted(sig) => say(&format!(
            "run interrupted{}; every service stopped",
            sig.map(|s| format!(" by {}", shutdown::signal_name(s)))
                .unwrap_or_default()
        )),
        Outcome::Failed(why) => say(&format!("run failed: {why}")),
        Outcome::Stuck(stall) => say(&format!("run stopped: {}", stall.why)),
    }
    // Said even when the director is quiet: an incomplete recording cannot be reviewed whole
    // nor replayed.
    for k in &kept {
        match k.lost {
            Some(0) => say(&format!(
                "{}: {} complete, nothing lost",
                k.name,
                k.file.as_deref().unwrap_or("its file")
            )),
            None => crate::say(&format!(
                "{} left no report: what it lost is unknown (logs/{}.log)",
                k.name, k.name
            )),
            Some(n) => crate::say(&format!(
                "{} lost {n} messages (services/{}.json has them per topic)",
                k.name, k.name
            )),
        }
    }
    let trace_json = run_dir.join("trace.json");
    if trace_json.exists() {
        let rrd = match timeline {
            Ok(Some(file)) => format!("; its spans are in {file} under /latency/stages"),
            Ok(None) => String::new(),
            Err(e) => format!("; its spans were not added to the rerun log: {e:#}"),
        };
        say(&format!(
            "timeline: {} (Perfetto UI, chrome://tracing){rrd}",
            trace_json.display()
        ));
        if let Some(line) = std::fs::read_to_string(run_dir.join("latency.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .and_then(|d| d["critical_path"]["line"].as_str().map(str::to_string))
        {
            say(&line);
        }
    }
    Ok(outcome.exit_code())
}

/// Removes the recordings an earlier run left in a reused run directory (`recording.mcap`,
/// `recording.rrd`, those of restarted observers `recording.N.*`, a series' `mission-*`): the
/// observers of this run write theirs, and a restarted one goes on in the next free name.
fn remove_recordings(run_dir: &Path, say: impl Fn(&str)) {
    let Ok(entries) = std::fs::read_dir(run_dir) else {
        return;
    };
    let mut removed = 0;
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let ours = (name.starts_with("recording.") || name.starts_with("mission-"))
            && (name.ends_with(".mcap") || name.ends_with(".rrd"));
        if ours
            && e.file_type().is_ok_and(|t| t.is_file())
            && std::fs::remove_file(e.path()).is_ok()
        {
            removed += 1;
        }
    }
    if removed > 0 {
        say(&format!(
            "removed {removed} recording(s) of an earlier run in {}",
            run_dir.display()
        ));
    }
}

/// Removes the services' restart journals (they only serve restarts within one run).
fn remove_journals(run_dir: &Path, services: &[Supervised]) {
    for s in services {
        let _ = std::fs::remove_file(crate::service::journal::path(run_dir, &s.name));
    }
}

/// `runs/<stamp>-<name>`, with `-2`, `-3`, ... added when that folder exists.
pub(crate) fn default_run_dir(stamp: &str, name: &str) -> PathBuf {
    let parent = Path::new("runs");
    let base = format!("{stamp}-{name}");
    let mut dir = parent.join(&base);
    let mut i = 1;
    while dir.exists() {
        i += 1;
        dir = parent.join(format!("{base}-{i}"));
    }
    dir
}
