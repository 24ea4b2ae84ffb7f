//! Starting a run's services in dependency order, each after its dependencies reported ready.

use std::path::Path;
use std::time::{Duration, Instant};

use mpl_config::launch_file::Loaded;
use mpl_runtime::{shutdown, RunSpec, Subscriber};
use mpl_schema::{Health, HealthState};

use crate::child::{Phase, Supervised};
use crate::exit::describe;
use crate::{say, Outcome};

/// Reads pending health notices; returns the names that reported ready.
pub(crate) fn drain_health(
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
        s.received = h.received;
        s.invalid = h.invalid;
        s.waiting = h.waiting_topic();
        s.waits_for_person = h.waits_for_person();
        let state = HealthState::from_u32(h.state);
        s.stopping = state == Some(HealthState::Stopping);
        if s.remote.is_some() {
            // Only a ready notice counts (a heartbeat may come before the service has opened
            // its ports); one that comes before this launcher reached the service in the order
            // is kept (`remote_pid`) for then. A ready notice of a new process is a restart.
            if state == Some(HealthState::Ready) {
                let restarted = s.phase == Phase::Ready && s.remote_pid.is_some_and(|p| p != h.pid);
                s.remote_pid = Some(h.pid);
                if s.phase == Phase::Starting || restarted {
                    s.phase = Phase::Ready;
                    ready.push(s.name.clone());
                }
            }
            continue;
        }
        if state == Some(HealthState::Ready) && s.phase == Phase::Starting {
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
pub(crate) fn start_all(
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
                return Err(Outcome::Interrupted(shutdown::signal()));
            }
            drain_health(health, services).map_err(|e| fail(format!("{e:#}")))?;
            if services[i].phase == Phase::Ready {
                break;
            }
            if let Some(status) = services[i].poll_exit() {
                services[i].phase = Phase::Exited;
                let log = mpl_config::run_dir::service_log(run_dir, &services[i].name);
                let why = match services[i].name == crate::hosts::TUNNEL {
                    true => format!(": {}", crate::hosts::last_line(&log)),
                    false => String::new(),
                };
                return Err(fail(format!(
                    "service {} exited before it was ready ({}{}){why}; see {}",
                    services[i].name,
                    describe(&status),
                    crate::disk::note(&status, run_dir)
                        .map(|n| format!("; {n}"))
                        .unwrap_or_default(),
                    mpl_config::run_dir::service_log(run_dir, &services[i].name).display()
                )));
            }
            if t0.elapsed() > timeout {
                let elsewhere = match &services[i].remote {
                    Some(h) => format!(
                        " on host {h} (is `mpl launch {} --host {h}` running there?)",
                        loaded.file.name.get_ref()
                    ),
                    None if services[i].name == crate::hosts::TUNNEL => {
                        let log = mpl_config::run_dir::service_log(run_dir, "tunnel");
                        return Err(fail(format!(
                            "service tunnel did not report ready within {timeout:?}: the other \
                             hosts did not answer ({}); see {}",
                            crate::hosts::why_unanswered(&log),
                            log.display()
                        )));
                    }
                    None => String::new(),
                };
                return Err(fail(format!(
                    "service {}{elsewhere} did not report ready within {:?}",
                    services[i].name, timeout
                )));
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        if services[i].name == "logger" && loaded.file.logger.serve {
            // The sidecar reports ready once its gRPC server and web viewer listen.
            say(&format!(
                "live view: {} (rerun web viewer; gRPC rerun+http://{}:{}/proxy)",
                loaded.file.logger.live_url(),
                mpl_config::launch_file::LIVE_ADDRESS,
                loaded.file.logger.grpc_port
            ));
        }
        if services[i].name == "console" {
            console_ready(loaded, run_dir);
        }
        let ready = services.iter().filter(|s| s.phase == Phase::Ready).count();
        if !chatty {
            continue;
        }
        match services.get(i + 1) {
            Some(next) if next.remote.is_some() => say(&format!(
                "{ready}/{total} ready, waiting for {} on host {}",
                next.name,
                next.remote.as_deref().unwrap_or("?")
            )),
            Some(next) => say(&format!("{ready}/{total} ready, waiting for {}", next.name)),
            None => say(&format!("{ready}/{total} ready; episode started")),
        }
    }
    Ok(())
}

/// Prints where the person supervises: the console's URL with the run's token, and its keys.
fn console_ready(loaded: &Loaded, run_dir: &Path) {
    let path = mpl_config::run_dir::restart_file(run_dir, crate::service::console::TOKEN_FILE);
    let token = std::fs::read_to_string(path).unwrap_or_default();
    let c = &loaded.file.console;
    let remote = match c.bind.is_loopback() {
        true => String::new(),
        false => format!(
            " (listening on {}: from another machine use this host's address)",
            c.bind
        ),
    };
    say(&format!("console: {}{remote}", c.url(token.trim())));
    say("console keys: A/Q inner distance less/more, S/W height, D/E speed, F/R safety distance; Enter sends (lockstep)");
}
