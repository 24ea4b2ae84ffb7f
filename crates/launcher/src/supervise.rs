//! Supervising a started run: health, restarts under each service's policy, the liveness
//! rule, and stopping every service at the end.

use std::path::Path;
use std::time::{Duration, Instant};

use mpl_config::launch_file::Loaded;
use mpl_runtime::{shutdown, Publisher, RunSpec, Subscriber};
use mpl_schema::{Episode, Health, Observed};

use crate::child::{self, Phase, Supervised};
use crate::director::Director;
use crate::liveness::Liveness;
use crate::start::drain_health;
use crate::{say, summary, Outcome};

/// The launcher's own ports in the run.
pub(crate) struct Ports {
    /// Every service's notices.
    pub health: Subscriber<Health>,
    /// The episodes the director publishes.
    pub episodes: Publisher<Episode>,
    /// Notices that an observer was dropped (no state publisher waits for it any more).
    pub observed: Publisher<Observed>,
}

/// Watches the services until physics completes, a stop is requested or a failure cannot be
/// recovered.
pub(crate) fn supervise(
    loaded: &Loaded,
    spec: &RunSpec,
    run_dir: &Path,
    services: &mut [Supervised],
    ports: &mut Ports,
    director: &mut dyn Director,
) -> anyhow::Result<Outcome> {
    let Ports {
        health,
        episodes,
        observed,
    } = ports;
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
    let mut liveness = Liveness::new(loaded);
    let outcome = loop {
        if shutdown::requested() {
            break Outcome::Interrupted(shutdown::signal());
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
        if let Some(end) = crate::hosts::remote_end(loaded, services, heartbeat_timeout) {
            match end {
                Ok(()) => {
                    // Physics' last notice can overtake its final state on the way here: the
                    // services get a moment to answer that state before they are stopped.
                    std::thread::sleep(crate::hosts::FINAL_STATE_SETTLE);
                    completed = true;
                }
                Err(why) => failure = Some(why),
            }
        }
        for s in services.iter_mut().filter(|s| s.remote.is_none()) {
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
            let mut what = s.exit_reason(&status);
            if let Some(note) = crate::disk::note(&status, run_dir) {
                what = format!("{what}; {note}");
            }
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
                if let Some(b) = mpl_config::registry::built_in(&s.name) {
                    mpl_runtime::observed::publish_dropped(observed, b.source)?;
                }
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
        if let Some(stall) = liveness.check(loaded, services) {
            break Outcome::Stuck(stall);
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    progress.finish_and_clear();
    Ok(outcome)
}

/// Asks every running service to stop (SIGTERM, reverse start order), waits up to `grace`,
/// then kills what is left (SIGKILL to the process group) and reaps everything.
pub(crate) fn stop_all(services: &mut [Supervised], grace: Duration) {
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
