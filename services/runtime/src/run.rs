//! One run's identity: its id, its iceoryx2 root and prefix, its wakeup mode.

use std::io::Write;
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};

use iceoryx2::config::Config;
use iceoryx2::prelude::{FileName, SemanticString};

use crate::error::RuntimeError;

/// How a waiting port wakes up.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Wakeup {
    /// Sleep on an iceoryx2 event until the publisher notifies (default; no CPU while idle).
    #[default]
    Event,
    /// Spin on the subscriber queue (lowest latency, one core per waiting service).
    BusyPoll,
}

impl Wakeup {
    /// Name as in launch.toml.
    pub fn name(self) -> &'static str {
        match self {
            Wakeup::Event => "event",
            Wakeup::BusyPoll => "busy-poll",
        }
    }

    /// The mode with this launch.toml name.
    pub fn from_name(name: &str) -> Option<Self> {
        [Wakeup::Event, Wakeup::BusyPoll]
            .into_iter()
            .find(|w| w.name() == name)
    }
}

/// Directory under which every run of this user keeps its iceoryx2 node and service files:
/// `/tmp/mpl-iox-<uid>`, 0700 (one per user, so that no user can squat or read another's).
pub fn runs_root() -> PathBuf {
    PathBuf::from(format!("/tmp/mpl-iox-{}", crate::private::uid()))
}

/// Directory where POSIX shared memory appears on Linux.
pub const SHM_DIR: &str = "/dev/shm";

/// What a process needs to join a run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunSpec {
    /// Run id, e.g. `20261212-071500-sar-1a2b`; letters, digits, `-` and `_` only.
    pub run_id: String,
    /// Wakeup mode of every port of the run.
    pub wakeup: Wakeup,
    /// Where the services write their spans (`<run dir>/trace`); None: no tracing.
    pub trace_dir: Option<PathBuf>,
}

impl RunSpec {
    /// A run spec after checking that the id is usable in file names.
    pub fn new(run_id: &str, wakeup: Wakeup) -> Result<Self, RuntimeError> {
        if run_id.is_empty()
            || run_id.len() > 64
            || !run_id
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
        {
            return Err(RuntimeError::InvalidRunId {
                run_id: run_id.to_string(),
                reason: "use 1 to 64 letters, digits, '-' or '_'".into(),
            });
        }
        Ok(Self {
            run_id: run_id.to_string(),
            wakeup,
            trace_dir: None,
        })
    }

    /// The same run with its services tracing into `dir` (None: not tracing).
    pub fn traced(mut self, dir: Option<PathBuf>) -> Self {
        self.trace_dir = dir;
        self
    }

    /// The iceoryx2 file prefix of the run: `mpl<8 hex digits>_`, unique per run id.
    pub fn prefix(&self) -> String {
        format!(
            "mpl{:08x}_",
            mpl_schema::layout::fnv1a64(self.run_id.as_bytes()) as u32
        )
    }

    /// The run's iceoryx2 root directory.
    ///
    /// Named after the prefix, not the id: iceoryx2's event sockets live there, and a Unix
    /// socket path may have at most 107 bytes, which a long run id would exceed. The id is
    /// kept in the root's `run_id` file ([`known_runs`] reads it).
    pub fn root_dir(&self) -> PathBuf {
        runs_root().join(self.prefix().trim_end_matches('_'))
    }

    /// Makes the per-user runs root and the run's root (both 0700, checked to be this user's
    /// alone) and writes the run's id into it; every process of the run may call it.
    pub fn claim_root(&self) -> Result<(), RuntimeError> {
        crate::private::ensure_dir(&runs_root())?;
        crate::private::ensure_inner_dir(&self.root_dir())?;
        let file = self.root_dir().join(ID_FILE);
        let created = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(0o600)
            .open(&file);
        match created {
            Ok(mut f) => f
                .write_all(self.run_id.as_bytes())
                .map_err(|e| crate::private::refuse(&file, format!("cannot write it: {e}"))),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Ok(()),
            Err(e) => Err(crate::private::refuse(
                &file,
                format!("cannot create it: {e}"),
            )),
        }
    }

    /// The explicit iceoryx2 configuration of the run (never the machine's global one).
    pub fn iceoryx_config(&self) -> Result<Config, RuntimeError> {
        let bad = |reason: String| RuntimeError::InvalidRunId {
            run_id: self.run_id.clone(),
            reason,
        };
        let mut config = Config::default();
        config.global.prefix =
            FileName::new(self.prefix().as_bytes()).map_err(|e| bad(format!("{e:?}")))?;
        let root = format!("{}/", self.root_dir().display());
        let root =
            iceoryx2::prelude::Path::new(root.as_bytes()).map_err(|e| bad(format!("{e:?}")))?;
        config.global.set_root_path(&root);
        config.global.node.cleanup_dead_nodes_on_creation = true;
        config.global.service.cleanup_dead_nodes_on_open = true;
        Ok(config)
    }

    /// Every file the run holds in shared memory and under its root (for leak checks).
    pub fn resources(&self) -> Vec<PathBuf> {
        let prefix = self.prefix();
        let mut out: Vec<PathBuf> = std::fs::read_dir(SHM_DIR)
            .into_iter()
            .flatten()
            .flatten()
            .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
            .map(|e| e.path())
            .collect();
        fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
            for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
                let p = e.path();
                if p.is_dir() {
                    walk(&p, out);
                } else {
                    out.push(p);
                }
            }
        }
        walk(&self.root_dir(), &mut out);
        out
    }

    /// Removes every resource of the run. Only call when no process of the run is alive.
    /// Returns how many files were removed.
    pub fn remove_resources(&self) -> usize {
        let files = self.resources();
        let mut removed = 0;
        for f in &files {
            if std::fs::remove_file(f).is_ok() {
                removed += 1;
            }
        }
        let _ = std::fs::remove_dir_all(self.root_dir());
        removed
    }
}

/// The file in a run's root that holds its id.
const ID_FILE: &str = "run_id";

/// The id a run root holds, if it holds a valid one that names this root.
fn id_of_root(dir: &Path) -> Option<String> {
    use std::io::Read;
    let mut text = String::new();
    std::fs::File::open(dir.join(ID_FILE))
        .ok()?
        .take(65)
        .read_to_string(&mut text)
        .ok()?;
    let spec = RunSpec::new(text.trim(), Wakeup::Event).ok()?;
    (spec.root_dir() == dir).then_some(spec.run_id)
}

/// The directories under this user's runs root, each with the run id it holds (None: a root
/// whose id file is missing or does not match, left by a crash while it was being made).
pub fn run_roots() -> Vec<(PathBuf, Option<String>)> {
    let mut roots: Vec<(PathBuf, Option<String>)> = std::fs::read_dir(runs_root())
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| e.file_type().is_ok_and(|t| t.is_dir()))
        .map(|e| {
            let id = id_of_root(&e.path());
            (e.path(), id)
        })
        .collect();
    roots.sort();
    roots
}

/// Run ids that have a root directory on this machine (live or stale).
pub fn known_runs() -> Vec<String> {
    let mut runs: Vec<String> = run_roots().into_iter().filter_map(|(_, id)| id).collect();
    runs.sort();
    runs
}

/// Run ids with at least one live iceoryx2 node.
pub fn live_runs() -> Vec<String> {
    use iceoryx2::node::{Node, NodeState};
    use iceoryx2::prelude::{ipc, CallbackProgression};
    known_runs()
        .into_iter()
        .filter(|id| {
            let Ok(spec) = RunSpec::new(id, Wakeup::Event) else {
                return false;
            };
            let Ok(config) = spec.iceoryx_config() else {
                return false;
            };
            let mut alive = false;
            let _ = Node::<ipc::Service>::list(&config, |state| {
                if matches!(state, NodeState::Alive(_)) {
                    alive = true;
                    CallbackProgression::Stop
                } else {
                    CallbackProgression::Continue
                }
            });
            alive
        })
        .collect()
}
