//! `mpl doctor`: checks what a run needs from this machine (shared memory, permissions, stale
//! files, Python for the logger, the default model) and says what to fix.

use std::os::unix::fs::PermissionsExt;
use std::path::Path;
use std::process::Command;

use mpl_runtime::run::{known_runs, live_runs, runs_root, RunSpec, Wakeup, SHM_DIR};
use mpl_runtime::sweep;

/// Free space below which /dev/shm is reported (a 1000-robot run maps about this much).
const SHM_MIN_FREE: u64 = 256 << 20;

/// How one check came out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Level {
    Ok,
    Warn,
    Fail,
}

struct Report {
    worst: Level,
}

impl Report {
    fn line(&mut self, level: Level, what: &str, detail: &str) {
        let tag = match level {
            Level::Ok => "ok  ",
            Level::Warn => "warn",
            Level::Fail => "FAIL",
        };
        println!("{tag}  {what}: {detail}");
        self.worst = self.worst.max(level);
    }
}

/// (total, available) bytes of the file system holding `path`.
fn space(path: &Path) -> Option<(u64, u64)> {
    mpl_launcher::disk::space(path).map(|(free, total)| (total, free))
}

fn mib(b: u64) -> String {
    format!("{:.0} MiB", b as f64 / (1u64 << 20) as f64)
}

/// Files and directories of live runs that other users could read (mode bits for "other",
/// or for the group on shared memory).
fn too_open() -> Vec<String> {
    let mut out = Vec::new();
    for id in live_runs() {
        let Ok(spec) = RunSpec::new(&id, Wakeup::Event) else {
            continue;
        };
        for f in spec.resources() {
            let Ok(m) = std::fs::metadata(&f) else {
                continue;
            };
            let mode = m.permissions().mode() & 0o777;
            let shm = f.starts_with(SHM_DIR);
            if mode & 0o007 != 0 || (shm && mode & 0o070 != 0) {
                out.push(format!("{} ({mode:o})", f.display()));
            }
        }
    }
    out
}

fn check_shm(r: &mut Report) {
    let shm = Path::new(SHM_DIR);
    match space(shm) {
        None => r.line(
            Level::Fail,
            "shared memory",
            &format!("{SHM_DIR} is missing: iceoryx2 needs a tmpfs there (mount -t tmpfs tmpfs /dev/shm)"),
        ),
        Some((total, free)) if free < SHM_MIN_FREE => r.line(
            Level::Warn,
            "shared memory",
            &format!(
                "{SHM_DIR} has {} free of {}; large runs need {} (docker: --shm-size=1g; \
                 host: mount -o remount,size=1G {SHM_DIR})",
                mib(free),
                mib(total),
                mib(SHM_MIN_FREE)
            ),
        ),
        Some((total, free)) => r.line(
            Level::Ok,
            "shared memory",
            &format!("{SHM_DIR}: {} free of {}", mib(free), mib(total)),
        ),
    }
    let probe = shm.join(format!("mpl-doctor-{}", std::process::id()));
    match std::fs::write(&probe, b"x") {
        Ok(()) => {
            let _ = std::fs::remove_file(&probe);
        }
        Err(e) => r.line(
            Level::Fail,
            "shared memory",
            &format!("cannot create a file in {SHM_DIR}: {e}"),
        ),
    }
    let root = runs_root();
    match mpl_runtime::private::ensure_dir(&root) {
        Ok(()) => r.line(
            Level::Ok,
            "run root",
            &format!("{} is yours and private (700)", root.display()),
        ),
        Err(e) => r.line(Level::Fail, "run root", &e.to_string()),
    }
}

fn check_runs(r: &mut Report) {
    let live = live_runs();
    let known = known_runs();
    r.line(
        Level::Ok,
        "runs",
        &format!(
            "{} live, {} with files under {}",
            live.len(),
            known.len(),
            runs_root().display()
        ),
    );
    let stale = sweep::find();
    if stale.runs.is_empty() && stale.files.is_empty() {
        r.line(Level::Ok, "stale files", "none");
    } else {
        r.line(
            Level::Warn,
            "stale files",
            &format!(
                "{} run(s) and {} file(s) left by launchers that did not exit cleanly; \
                 `mpl doctor --fix` (or the next `mpl launch`) removes them",
                stale.runs.len(),
                stale.files.len()
            ),
        );
    }
    let open = too_open();
    if open.is_empty() {
        r.line(
            Level::Ok,
            "permissions",
            "run files are readable by their owner only (besides iceoryx2's node-counter \
             segment, world-writable by design and holding no data)",
        );
    } else {
        r.line(
            Level::Fail,
            "permissions",
            &format!("readable by other users: {}", open.join(", ")),
        );
    }
}

fn check_python(r: &mut Report) {
    match Command::new("python3").arg("--version").output() {
        Ok(o) if o.status.success() => {
            let v = String::from_utf8_lossy(&o.stdout).trim().to_string();
            r.line(
                Level::Ok,
                "python",
                &format!("{v} (only the rerun logger sidecar needs it)"),
            );
        }
        _ => r.line(
            Level::Warn,
            "python",
            "python3 not found: the rerun logger cannot run (apt install python3 python3-venv), \
             or set [services.logger] off",
        ),
    }
}

fn check_model(r: &mut Report, launch: &Path) {
    let Ok(loaded) = mpl_config::launch_file::load(launch, &[]) else {
        r.line(
            Level::Warn,
            "launch file",
            &format!(
                "{} does not load: `mpl launch` will say why",
                launch.display()
            ),
        );
        return;
    };
    r.line(
        Level::Ok,
        "launch file",
        &format!("{} is valid", launch.display()),
    );
    if loaded.has("learner") {
        let model = loaded.file.learner.model_path(&loaded.base_dir);
        if model.exists() {
            r.line(Level::Ok, "model", &format!("{} is there", model.display()));
        } else {
            r.line(
                Level::Ok,
                "model",
                &format!(
                    "{} is missing: the first `mpl launch` trains it (about a minute)",
                    model.display()
                ),
            );
        }
    }
}

/// `mpl doctor [--fix] [--launch FILE]`; exit code 0 when nothing failed, 1 otherwise.
pub fn run(fix: bool, launch: &Path) -> anyhow::Result<i32> {
    let mut r = Report { worst: Level::Ok };
    if fix {
        let swept = sweep::sweep();
        println!(
            "fixed: removed {} stale run(s) and {} file(s)",
            swept.runs.len(),
            swept.files.len()
        );
    }
    check_shm(&mut r);
    check_runs(&mut r);
    check_python(&mut r);
    check_model(&mut r, launch);
    Ok(if r.worst == Level::Fail { 1 } else { 0 })
}
