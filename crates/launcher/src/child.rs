//! One supervised service process: spawn in its own process group, tied to the launcher's
//! life, with its output in the run's log directory.

use std::fs::OpenOptions;
use std::os::unix::fs::OpenOptionsExt;
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::Instant;

use anyhow::Context;
use mpl_runtime::RunSpec;
use mpl_schema::{Topic, TOPIC_COUNT};

use mpl_config::launch_file::{Loaded, Restart, ServiceSection};
use mpl_config::registry::UserNode;

use crate::exit::describe;

/// Where a service is in its life.
#[derive(Debug, Clone, PartialEq)]
pub enum Phase {
    /// Spawned, not yet ready.
    Starting,
    /// Reported ready.
    Ready,
    /// Exited; waiting for its backoff before a restart.
    Backoff(Instant),
    /// Exited for good.
    Exited,
}

/// A service process and its supervision state.
pub struct Supervised {
    /// Instance name (physics, flocking, ...).
    pub name: String,
    /// Its launch.toml section.
    pub section: ServiceSection,
    /// What it runs when it is a user's own node (else `mpl service NAME`).
    pub user: Option<UserNode>,
    /// The process, while one runs.
    pub child: Option<Child>,
    /// Life phase.
    pub phase: Phase,
    /// Restarts so far.
    pub restarts: u32,
    /// Last exit status seen.
    pub last_exit: Option<ExitStatus>,
    /// Ticks reported by the last health notice.
    pub ticks: u64,
    /// When the process was (re)started.
    pub started: Instant,
    /// When its last health notice arrived (or it was started).
    pub last_heard: Instant,
    /// Why the launcher killed the running process, if it did (no heartbeat).
    pub killed_for: Option<String>,
    /// What went wrong with this service during the run, oldest first.
    pub incidents: Vec<Incident>,
    /// When the failure now being recovered from was seen.
    pub failed_at: Option<Instant>,
    /// Per topic (as `Topic::ALL`): valid messages the running process received, from its
    /// last health notice.
    pub received: [u64; TOPIC_COUNT],
    /// Per topic: invalid messages the running process dropped, from its last health notice.
    pub invalid: [u64; TOPIC_COUNT],
    /// The topic the running process waited on at its last health notice.
    pub waiting: Option<Topic>,
    /// At its last health notice the running process waited for a person's answer.
    pub waits_for_person: bool,
    /// The host it runs on when that is another host (`mpl launch --host`): watched through
    /// its health notices, started and restarted by that host's launcher.
    pub remote: Option<String>,
    /// A remote service's process id, from its last ready notice.
    pub remote_pid: Option<u32>,
    /// Its last notice said it is stopping.
    pub stopping: bool,
}

/// One failure of a service during a run and what the launcher did about it.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Incident {
    /// Seconds since the episode started.
    pub at_s: f64,
    /// Physics' tick at the time, from its last health notice.
    pub physics_tick: u64,
    /// What happened (an exit status, or no heartbeat).
    pub what: String,
    /// `restarted`, `run stopped` or `observer dropped`.
    pub action: &'static str,
    /// Seconds from the failure until the restarted process reported ready.
    pub recovered_after_s: Option<f64>,
}

impl Supervised {
    /// A service not started yet.
    pub fn new(name: &str, section: ServiceSection, user: Option<UserNode>) -> Self {
        Self {
            name: name.to_string(),
            section,
            user,
            child: None,
            phase: Phase::Exited,
            restarts: 0,
            last_exit: None,
            ticks: 0,
            started: Instant::now(),
            last_heard: Instant::now(),
            killed_for: None,
            incidents: Vec::new(),
            failed_at: None,
            received: [0; TOPIC_COUNT],
            invalid: [0; TOPIC_COUNT],
            waiting: None,
            waits_for_person: false,
            remote: None,
            remote_pid: None,
            stopping: false,
        }
    }

    /// Starts the process: `mpl service NAME` (a user node: its command), its own process
    /// group, killed if the launcher dies (PR_SET_PDEATHSIG), output appended to
    /// `logs/NAME.log`.
    pub fn spawn(&mut self, run_dir: &Path, spec: &RunSpec, loaded: &Loaded) -> anyhow::Result<()> {
        if self.remote.is_some() {
            // Another host's launcher starts it; this one waits for its ready notice (or has
            // it already).
            self.phase = match self.remote_pid {
                Some(_) => Phase::Ready,
                None => Phase::Starting,
            };
            self.started = Instant::now();
            self.last_heard = self.started;
            return Ok(());
        }
        let log_path = mpl_config::run_dir::service_log(run_dir, &self.name);
        let log = OpenOptions::new()
            .create(true)
            .append(true)
            .mode(0o600)
            .open(&log_path)
            .with_context(|| format!("opening {}", log_path.display()))?;
        let err = log.try_clone()?;
        let mut cmd = match &self.user {
            Some(node) => super::user_node::command(node, &self.name, run_dir, spec, loaded)?,
            None => {
                let exe = std::env::current_exe().context("locating the mpl executable")?;
                let mut cmd = Command::new(exe);
                cmd.arg("service")
                    .arg(&self.name)
                    .arg("--run-dir")
                    .arg(run_dir)
                    .arg("--run-id")
                    .arg(&spec.run_id)
                    .arg("--base-dir")
                    .arg(&loaded.base_dir);
                cmd
            }
        };
        if std::env::var_os("OPENBLAS_NUM_THREADS").is_none() {
            // The planner's conic fallback calls LAPACK on 6 x 6 matrices: OpenBLAS's worker
            // threads only spin (sched_yield) on the cores the other services need. Set before
            // exec, OpenBLAS never starts them; `mpl_planner::openblas` is the fallback for a
            // process started without it.
            cmd.env("OPENBLAS_NUM_THREADS", "1");
        }
        cmd.stdin(Stdio::null())
            .stdout(Stdio::from(log))
            .stderr(Stdio::from(err))
            .process_group(0);
        // A built-in service pins itself (before it opens a port); a user's node is pinned
        // here, before its program starts.
        let cpu = match self.user {
            Some(_) => mpl_config::launch_file::cpu::requested(&self.section.cpu),
            None => None,
        };
        // SAFETY: prctl and sched_setaffinity (cpu::pin: a stack cpu_set_t, no allocation) are
        // async-signal-safe and touch no memory of the parent.
        unsafe {
            cmd.pre_exec(move || {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                if let Some(cpu) = cpu {
                    mpl_config::launch_file::cpu::pin(cpu)?;
                }
                Ok(())
            });
        }
        let child = cmd
            .spawn()
            .with_context(|| format!("starting service {}", self.name))?;
        self.child = Some(child);
        self.phase = Phase::Starting;
        self.started = Instant::now();
        self.last_heard = self.started;
        self.killed_for = None;
        self.received = [0; TOPIC_COUNT];
        self.invalid = [0; TOPIC_COUNT];
        self.waiting = None;
        self.waits_for_person = false;
        Ok(())
    }

    /// The process id, while one runs.
    pub fn pid(&self) -> Option<u32> {
        self.child.as_ref().map(|c| c.id())
    }

    /// True when process `pid` is the running process or one of its process group (a user
    /// node's command may be a wrapper that starts the node as its child).
    pub fn owns(&self, pid: u32) -> bool {
        if self.remote.is_some() {
            // One instance per name runs in a run, whatever its host.
            return true;
        }
        let Some(own) = self.pid() else {
            return false;
        };
        // SAFETY: plain syscall; a pid that is gone yields -1.
        own == pid || unsafe { libc::getpgid(pid as libc::pid_t) } == own as libc::pid_t
    }

    /// Reaps the process if it has exited.
    pub fn poll_exit(&mut self) -> Option<ExitStatus> {
        let status = self.child.as_mut()?.try_wait().ok()??;
        self.child = None;
        self.last_exit = Some(status);
        Some(status)
    }

    /// True when the policy restarts a service that stopped before the run ended and restarts
    /// are left. Such a stop is a failure whatever the exit status: a service stopped by
    /// someone else's SIGTERM exits 0, yet the pipeline needs it.
    pub fn should_restart(&self) -> bool {
        let wants = match self.section.restart {
            Restart::Never => false,
            Restart::OnFailure | Restart::Always => true,
        };
        wants && self.restarts < self.section.max_restarts
    }

    /// How the last process ended, as a person reads it (with the launcher's reason when it
    /// killed it).
    pub fn exit_reason(&self, status: &ExitStatus) -> String {
        match &self.killed_for {
            Some(why) => format!("{why}; killed"),
            None if status.success() => {
                format!("{}, before the run ended", describe(status))
            }
            None => describe(status),
        }
    }

    /// Backoff before the next restart: backoff_ms doubled per restart, at most 10 s.
    pub fn backoff(&self) -> std::time::Duration {
        let ms = self
            .section
            .backoff_ms
            .saturating_mul(1u64 << self.restarts.min(16))
            .min(10_000);
        std::time::Duration::from_millis(ms)
    }

    /// Sends `signal` to the service's process group.
    pub fn signal(&self, signal: i32) {
        if let Some(pid) = self.pid() {
            // SAFETY: plain syscall; a group that is already gone yields ESRCH, which is fine.
            unsafe {
                libc::kill(-(pid as i32), signal);
            }
        }
    }
}
