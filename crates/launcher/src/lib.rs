//! The launcher layer: `mpl launch` (start the services of a launch file in dependency order,
//! show readiness, supervise them with their restart policies, stop them all cleanly, write
//! the run directory), the service processes (`mpl service NAME`: ports, waits, journals and
//! checkpoints around the node cores of `mpl-nodes`) and `mpl replay` with its stand-in for
//! physics.

pub(crate) mod child;
pub mod director;
mod exit;
pub mod latency;
pub mod replay;
pub mod service;
pub(crate) mod sidecar;
mod summary;
mod user_node;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context;
use mpl_runtime::{shutdown, Publisher, RunSpec, Runtime, Subscriber};
use mpl_schema::{Episode, Health, HealthState, SourceId, Topic};

use child::{Phase, Supervised};
use director::{Director, OneEpisode};
use exit::describe;
use mpl_config::launch_file::{self, Loaded};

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
}

/// How a run ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// Physics simulated every tick.
    Completed,
    /// Ctrl-C or SIGTERM to the launcher.
    Interrupted,
    /// A service failed and its policy did not bring it back.
    Failed(String),
}

impl Outcome {
    /// Process exit code of `mpl launch`.
    pub fn exit_code(&self) -> i32 {
        match self {
            Outcome::Completed => 0,
            Outcome::Failed(_) => 1,
            Outcome::Interrupted => 130,
        }
    }
}

fn say(msg: &str) {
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
    run_loaded(&loaded, args.run_dir, &mut OneEpisode { loaded: &loaded })
}

/// Runs a loaded launch file with `director` deciding its episodes (run directory: `run_dir`
/// or runs/<time>-<name>); returns the process exit code (2: its model or logger could not
/// be prepared).
pub fn run_loaded(
    loaded: &Loaded,
    run_dir: Option<PathBuf>,
    director: &mut dyn Director,
) -> anyhow::Result<i32> {
    let chatty = director.chatty();
    let say = |m: &str| {
        if chatty {
            say(m)
        }
    };
    if loaded.has("learner") {
        if let Err(e) = mpl_train::ensure_model(loaded) {
            eprintln!("error: [learner] model: {e:#}");
            return Ok(2);
        }
    }
    let python_users = match (loaded.has("logger"), user_node::needs_python(loaded)) {
        (true, true) => Some("[logger] and the {python} nodes"),
        (true, false) => Some("[logger]"),
        (false, true) => Some("the {python} nodes"),
        (false, false) => None,
    };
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
        None => unique_dir(Path::new("runs"), &format!("{stamp}-{name}")),
    };
    for sub in ["logs", "services"] {
        std::fs::create_dir_all(run_dir.join(sub))
            .with_context(|| format!("creating {}", run_dir.join(sub).display()))?;
    }
    mpl_config::run_dir::write_atomic(
        &mpl_config::run_dir::launch_file(&run_dir),
        loaded.text.as_bytes(),
    )?;
    let spec = RunSpec::new(&run_id, loaded.file.run.wakeup)?;
    say(&format!("run {run_id} -> {}", run_dir.display()));

    let started = Instant::now();
    let mut services: Vec<Supervised> = loaded
        .order
        .iter()
        .map(|n| {
            let section = loaded.service(n).cloned().unwrap_or_default();
            Supervised::new(n, section, loaded.user_node(n).cloned())
        })
        .collect();
    // Journals and the learner's and flocking's checkpoints serve restarts within one run:
    // none of an earlier run in a reused directory (a learner would resume that run's user,
    // flocking its position on the route).
    remove_journals(&run_dir, &services);
    for s in mpl_config::registry::BUILT_IN {
        for file in s.restart_files {
            let _ = std::fs::remove_file(mpl_config::run_dir::restart_file(&run_dir, file));
        }
    }
    let outcome = {
        let rt = Runtime::new(&spec, SourceId::Launcher, "launcher")?;
        let mut health = rt.subscriber_with_buffer::<Health>(
            Topic::Health,
            mpl_runtime::settings(Topic::Health).max_buffer,
        )?;
        let mut episodes = rt.publisher::<Episode>(Topic::Episode)?;
        let outcome = match start_all(loaded, &spec, &run_dir, &mut services, &mut health, chatty) {
            Ok(()) => match director.begin(&mut episodes) {
                Err(e) => Outcome::Failed(format!("{e:#}")),
                Ok(()) => supervise(
                    loaded,
                    &spec,
                    &run_dir,
                    &mut services,
                    &mut health,
                    &mut episodes,
                    director,
                )
                .unwrap_or_else(|e| Outcome::Failed(format!("{e:#}"))),
            },
            Err(o) => o,
        };
        stop_all(
            &mut services,
            Duration::from_secs_f64(*loaded.file.run.grace_s.get_ref()),
        );
        remove_journals(&run_dir, &services);
        drop((health, episodes));
        if let Err(e) = rt.write_latency(&run_dir) {
            say(&format!("{e}"));
        }
        drop(rt);
        outcome
    };
    let removed = spec.remove_resources();
    let wall = started.elapsed().as_secs_f64();
    summary::write(&run_dir, loaded, &spec, &services, &outcome, wall, removed)?;
    let mut names: Vec<String> = services.iter().map(|s| s.name.clone()).collect();
    names.push("launcher".into());
    if let Err(e) = latency::write(&run_dir, loaded, &spec, &names) {
        say(&format!("latency table not written: {e:#}"));
    }
    match &outcome {
        Outcome::Completed => say(&format!(
            "run completed in {wall:.2} s; summary in {}",
            run_dir.join("summary.json").display()
        )),
        Outcome::Interrupted => say("run interrupted; every service stopped"),
        Outcome::Failed(why) => say(&format!("run failed: {why}")),
    }
    Ok(outcome.exit_code())
}

/// Removes the services' restart journals (they only serve restarts within one run).
fn remove_journals(run_dir: &Path, services: &[Supervised]) {
    for s in services {
        let _ = std::fs::remove_file(crate::service::journal::path(run_dir, &s.name));
    }
}

fn unique_dir(parent: &Path, base: &str) -> PathBuf {
    let mut dir = parent.join(base);
    let mut i = 1;
    while dir.exists() {
        i += 1;
        dir = parent.join(format!("{base}-{i}"));
    }
    dir
}

/// Reads pending health notices; returns the names that reported ready.
fn drain_health(
    health: &mut Subscriber<Health>,
    services: &mut [Supervised],
) -> anyhow::Result<Vec<String>> {
    let mut ready = Vec::new();
    while let Some(h) = health.try_recv()? {
        let Some(s) = services
            .iter_mut()
            .find(|s| s.name == h.name_str() && s.owns(h.pid))
        else {
            continue;
        };
        s.ticks = h.ticks;
        s.last_heard = Instant::now();
        if HealthState::from_u32(h.state) == Some(HealthState::Ready) && s.phase == Phase::Starting
        {
            s.phase = Phase::Ready;
            if let (Some(at), Some(last)) = (s.failed_at.take(), s.incidents.last_mut()) {
                last.recovered_after_s = Some(at.elapsed().as_secs_f64());
            }
            ready.push(s.name.clone());
        }
    }
    Ok(ready)
}

/// Starts every service in order, each only after its dependencies are ready.
fn start_all(
    loaded: &Loaded,
    spec: &RunSpec,
    run_dir: &Path,
    services: &mut [Supervised],
    health: &mut Subscriber<Health>,
    chatty: bool,
) -> Result<(), Outcome> {
    let timeout = Duration::from_secs_f64(*loaded.file.run.ready_timeout_s.get_ref());
    let total = services.len();
    let fail = |m: String| Outcome::Failed(m);
    for i in 0..total {
        services[i]
            .spawn(run_dir, spec, loaded)
            .map_err(|e| fail(format!("{e:#}")))?;
        let t0 = Instant::now();
        loop {
            if shutdown::requested() {
                return Err(Outcome::Interrupted);
            }
            drain_health(health, services).map_err(|e| fail(format!("{e:#}")))?;
            if services[i].phase == Phase::Ready {
                break;
            }
            if let Some(status) = services[i].poll_exit() {
                services[i].phase = Phase::Exited;
                return Err(fail(format!(
                    "service {} exited before it was ready ({}); see {}",
                    services[i].name,
                    describe(&status),
                    mpl_config::run_dir::service_log(run_dir, &services[i].name).display()
                )));
            }
            if t0.elapsed() > timeout {
                return Err(fail(format!(
                    "service {} did not report ready within {:?}",
                    services[i].name, timeout
                )));
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        let ready = services.iter().filter(|s| s.phase == Phase::Ready).count();
        if !chatty {
            continue;
        }
        match services.get(i + 1) {
            Some(next) => say(&format!("{ready}/{total} ready, waiting for {}", next.name)),
            None => say(&format!("{ready}/{total} ready; episode started")),
        }
    }
    Ok(())
}

/// Watches the services until physics completes, a stop is requested or a failure cannot be
/// recovered.
fn supervise(
    loaded: &Loaded,
    spec: &RunSpec,
    run_dir: &Path,
    services: &mut [Supervised],
    health: &mut Subscriber<Health>,
    episodes: &mut Publisher<Episode>,
    director: &mut dyn Director,
) -> anyhow::Result<Outcome> {
    let total_ticks = *loaded.file.run.ticks.get_ref();
    let progress = match director.tick_bar() {
        true => indicatif::ProgressBar::new(total_ticks),
        false => indicatif::ProgressBar::hidden(),
    };
    progress.set_style(
        indicatif::ProgressStyle::with_template(
            "[mpl] {bar:30} {pos}/{len} ticks ({per_sec}, {eta} left)",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let launched = Instant::now();
    let heartbeat_timeout = Duration::from_secs_f64(*loaded.file.run.heartbeat_timeout_s.get_ref());
    let ready_timeout = Duration::from_secs_f64(*loaded.file.run.ready_timeout_s.get_ref());
    let outcome = loop {
        if shutdown::requested() {
            break Outcome::Interrupted;
        }
        for name in drain_health(health, services)? {
            say(&format!("{name} is ready again"));
            // A restarted service waits for the episode: announce the running one again.
            director.announce(episodes)?;
        }
        if let Err(e) = director.poll(episodes, run_dir) {
            break Outcome::Failed(format!("{e:#}"));
        }
        if let Some(p) = services.iter().find(|s| s.name == "physics") {
            progress.set_position(p.ticks.min(total_ticks));
        }
        let mut failure = None;
        let mut completed = false;
        let physics_tick = services
            .iter()
            .find(|s| s.name == "physics")
            .map_or(0, |p| p.ticks);
        for s in services.iter_mut() {
            if let Phase::Backoff(at) = s.phase {
                if Instant::now() >= at {
                    s.restarts += 1;
                    say(&format!(
                        "restarting {} (restart {}/{})",
                        s.name, s.restarts, s.section.max_restarts
                    ));
                    s.spawn(run_dir, spec, loaded)?;
                }
                continue;
            }
            // A ready service that went silent is stopped (SIGSTOP) or hung, and so is a
            // restarted one that never reports ready: kill it, and let its policy decide as
            // for any other failure.
            let silent = s.phase == Phase::Ready && s.last_heard.elapsed() > heartbeat_timeout;
            let stuck = s.phase == Phase::Starting && s.started.elapsed() > ready_timeout;
            if (silent || stuck) && s.killed_for.is_none() {
                let why = match silent {
                    true => format!(
                        "no heartbeat for {:.1} s (stopped or hung)",
                        s.last_heard.elapsed().as_secs_f64()
                    ),
                    false => format!("not ready within {ready_timeout:?} of its restart"),
                };
                say(&format!("{}: {why}; killing it", s.name));
                s.signal(libc::SIGKILL);
                s.signal(libc::SIGCONT);
                s.killed_for = Some(why);
            }
            let Some(status) = s.poll_exit() else {
                continue;
            };
            if s.name == "physics" && status.success() && summary::physics_finished(run_dir) {
                s.phase = Phase::Exited;
                completed = true;
                continue;
            }
            let what = s.exit_reason(&status);
            let mut incident = child::Incident {
                at_s: launched.elapsed().as_secs_f64(),
                physics_tick,
                what: what.clone(),
                action: "restarted",
                recovered_after_s: None,
            };
            if s.should_restart() {
                say(&format!(
                    "{} stopped ({what}); restarting in {:?}",
                    s.name,
                    s.backoff()
                ));
                s.phase = Phase::Backoff(Instant::now() + s.backoff());
                s.failed_at = Some(Instant::now());
            } else if loaded.is_observer(&s.name) {
                s.phase = Phase::Exited;
                incident.action = "observer dropped";
                say(&format!(
                    "{} died ({what}); the run goes on without it (what it wrote so far is kept)",
                    s.name
                ));
            } else {
                s.phase = Phase::Exited;
                incident.action = "run stopped";
                let why = if s.section.restart == mpl_config::launch_file::Restart::Never {
                    format!(
                        "service {} died ({what}) and its restart policy is \"never\"",
                        s.name
                    )
                } else {
                    format!(
                        "service {} died ({what}) after {} restarts (max_restarts = {})",
                        s.name, s.restarts, s.section.max_restarts
                    )
                };
                failure = Some(why);
            }
            s.incidents.push(incident);
        }
        if let Some(why) = failure {
            break Outcome::Failed(why);
        }
        if completed {
            break Outcome::Completed;
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    progress.finish_and_clear();
    Ok(outcome)
}

/// Asks every running service to stop (SIGTERM, reverse start order), waits up to `grace`,
/// then kills what is left (SIGKILL to the process group) and reaps everything.
fn stop_all(services: &mut [Supervised], grace: Duration) {
    for s in services.iter().rev() {
        s.signal(libc::SIGTERM);
    }
    let t0 = Instant::now();
    while services.iter().any(|s| s.child.is_some()) && t0.elapsed() < grace {
        for s in services.iter_mut() {
            s.poll_exit();
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    for s in services.iter_mut() {
        if let Some(mut c) = s.child.take() {
            say(&format!(
                "{} did not stop within {grace:?}; killing it",
                s.name
            ));
            s.signal(libc::SIGKILL);
            let _ = c.kill();
            if let Ok(status) = c.wait() {
                s.last_exit = Some(status);
            }
        }
        if matches!(s.phase, Phase::Backoff(_)) {
            s.phase = Phase::Exited;
        }
    }
}
