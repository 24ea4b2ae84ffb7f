//! Helpers shared by the cross-process tests: start `mpl`, write launch files, look for
//! leftover processes and shared memory.

#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// The `mpl` binary built by cargo for these tests.
pub fn mpl() -> Command {
    Command::new(env!("CARGO_BIN_EXE_mpl"))
}

/// A fresh temporary directory for one test.
pub fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "mpl-test-{tag}-{}-{}",
        std::process::id(),
        rand_suffix()
    ));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn rand_suffix() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64
        % 1_000_000_007
}

/// The repository's launch file.
pub fn repo_launch() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("launch.toml")
}

/// `text` without the section `[services.NAME]` (up to the next service section or the end).
pub fn without_service(text: &str, name: &str) -> String {
    let head = format!("[services.{name}]");
    let start = text
        .find(&head)
        .unwrap_or_else(|| panic!("the launch file lists no {head}"));
    let end = text[start..]
        .find("\n[services.")
        .map(|i| start + i + 1)
        .unwrap_or(text.len());
    format!("{}{}", &text[..start], &text[end..])
}

/// The repository's default launch file without its learner service (so that tests do not
/// need a trained model) and without its observers (recorder, logger: the tests of recording
/// add them), written to a temporary folder.
pub fn default_launch() -> PathBuf {
    let text = std::fs::read_to_string(repo_launch()).unwrap();
    let text = ["learner", "recorder", "logger"]
        .iter()
        .fold(text, |t, s| without_service(&t, s))
        .replace(
            "depends_on = [\"physics\", \"learner\"]",
            "depends_on = [\"physics\"]",
        );
    let dir = temp_dir("launch");
    write_launch(&dir, "launch.toml", &text)
}

/// The interpreter with `mcap`, `jsonschema`, `rerun-sdk` and `iceoryx2` (tools/test sets it).
pub fn python() -> PathBuf {
    PathBuf::from(std::env::var("MPL_RECORDING_PYTHON").expect(
        "MPL_RECORDING_PYTHON is not set: run the tests with tools/test, which creates the \
         Python environment these checks read recordings with",
    ))
}

/// Runs a Python snippet with `args`; returns its standard output parsed as JSON.
pub fn py(code: &str, args: &[&str]) -> serde_json::Value {
    let out = std::process::Command::new(python())
        .arg("-c")
        .arg(code)
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "python failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// A small MAML model for the learner in `dir` (the default one takes minutes to train).
pub fn small_model(dir: &Path) -> PathBuf {
    let out = dir.join("maml.safetensors");
    let o = mpl()
        .args([
            "train", "--algo", "maml", "--users", "300", "--steps", "300",
        ])
        .args(["--seed", "0", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    out
}

/// Runs `mpl launch` on `file` with extra arguments, waiting for it to finish.
pub fn launch(file: &Path, run_dir: &Path, args: &[&str]) -> Output {
    mpl()
        .arg("launch")
        .arg(file)
        .arg("--run-dir")
        .arg(run_dir)
        .args(args)
        .output()
        .unwrap()
}

/// Parses a JSON file.
pub fn json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

/// Pids of live processes whose command line mentions `needle`.
pub fn processes_mentioning(needle: &str) -> Vec<u32> {
    let me = std::process::id();
    std::fs::read_dir("/proc")
        .unwrap()
        .flatten()
        .filter_map(|e| e.file_name().to_str()?.parse::<u32>().ok())
        .filter(|pid| *pid != me)
        .filter(|pid| {
            let cmd = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
            let state = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
            // Zombies are already dead; their parent reaps them.
            let zombie = state
                .rsplit(')')
                .next()
                .map(|s| s.trim_start().starts_with('Z'))
                .unwrap_or(false);
            !zombie
                && String::from_utf8_lossy(&cmd)
                    .replace('\0', " ")
                    .contains(needle)
        })
        .collect()
}

/// Shared-memory files and iceoryx2 root files left by the run of `summary`.
pub fn leftover_resources(summary: &serde_json::Value) -> Vec<String> {
    let prefix = summary["iceoryx2_prefix"].as_str().unwrap().to_string();
    let mut left: Vec<String> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(&prefix))
        .collect();
    let root = PathBuf::from(summary["iceoryx2_root"].as_str().unwrap());
    if root.exists() {
        left.push(root.display().to_string());
    }
    left
}

/// A `mpl launch` running in the background with its stderr read line by line.
pub struct Background {
    /// The launcher process.
    pub child: Child,
    lines: std::sync::mpsc::Receiver<String>,
    /// Every stderr line read so far.
    pub seen: Vec<String>,
}

impl Background {
    /// Starts `mpl launch` on `file`.
    pub fn start(file: &Path, run_dir: &Path, args: &[&str]) -> Self {
        let mut child = mpl()
            .arg("launch")
            .arg(file)
            .arg("--run-dir")
            .arg(run_dir)
            .args(args)
            .stderr(Stdio::piped())
            .stdout(Stdio::null())
            .spawn()
            .unwrap();
        let stderr = child.stderr.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Self {
            child,
            lines: rx,
            seen: Vec::new(),
        }
    }

    /// Starts `mpl launch` on the default launch file in a fresh directory and waits until
    /// the episode has started. Returns the run directory and the launcher.
    pub fn ready(tag: &str, args: &[&str]) -> (PathBuf, Self) {
        let run_dir = temp_dir(tag).join("run");
        let mut bg = Self::start(&default_launch(), &run_dir, args);
        assert!(
            bg.wait_for_line("episode started", Duration::from_secs(30)),
            "{tag}: never ready: {:?}",
            bg.seen
        );
        (run_dir, bg)
    }

    /// The run id the launcher announced ("[mpl] run ID -> DIR").
    pub fn run_id(&self) -> String {
        self.seen
            .iter()
            .find_map(|l| l.strip_prefix("[mpl] run "))
            .and_then(|l| l.split_whitespace().next())
            .map(str::to_string)
            .expect("the launcher announces its run id")
    }

    /// Waits until a stderr line contains `needle`.
    pub fn wait_for_line(&mut self, needle: &str, limit: Duration) -> bool {
        let t0 = Instant::now();
        while t0.elapsed() < limit {
            match self.lines.recv_timeout(Duration::from_millis(50)) {
                Ok(l) => {
                    let hit = l.contains(needle);
                    self.seen.push(l);
                    if hit {
                        return true;
                    }
                }
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
                Err(_) => return false,
            }
        }
        false
    }

    /// Sends `signal` to the launcher.
    pub fn signal(&self, signal: i32) {
        unsafe {
            libc::kill(self.child.id() as i32, signal);
        }
    }

    /// Waits for the launcher to exit (at most `limit`); returns its exit code and the time.
    pub fn wait_exit(&mut self, limit: Duration) -> (Option<i32>, Duration) {
        let t0 = Instant::now();
        while t0.elapsed() < limit {
            if let Some(status) = self.child.try_wait().unwrap() {
                let took = t0.elapsed();
                // The reader thread may still hold the last lines: read until it sees the end
                // of the pipe.
                while let Ok(l) = self.lines.recv_timeout(Duration::from_secs(2)) {
                    self.seen.push(l);
                }
                return (status.code(), took);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
        (None, t0.elapsed())
    }
}

impl Drop for Background {
    /// A test that fails before the launcher exits must not leave a run behind: Ctrl-C it
    /// (it stops its services and removes its shared memory), and kill it after 10 s.
    fn drop(&mut self) {
        if !matches!(self.child.try_wait(), Ok(None)) {
            return;
        }
        self.signal(libc::SIGINT);
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(10) {
            if !matches!(self.child.try_wait(), Ok(None)) {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Asserts that a finished `mpl` command exited with `code`, showing its stderr otherwise.
#[track_caller]
pub fn assert_exit(out: &Output, code: i32) {
    assert_eq!(
        out.status.code(),
        Some(code),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Writes a launch file into `dir` and returns its path.
pub fn write_launch(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// Runs `mpl simulate` on `file` with extra arguments; returns its JSON (final state, oracle).
pub fn simulate(file: &Path, args: &[&str]) -> serde_json::Value {
    let out = mpl().arg("simulate").arg(file).args(args).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// The pid of `service` of the run in `run_dir`, if it runs.
pub fn service_pid(run_dir: &std::path::Path, service: &str) -> Option<u32> {
    let needle = format!("service {service} --run-dir {}", run_dir.display());
    processes_mentioning(&needle).first().copied()
}

/// Waits (up to 5 s) for `service` of the run in `run_dir` to run; its pid.
pub fn wait_for_pid(run_dir: &std::path::Path, service: &str) -> u32 {
    for _ in 0..500 {
        if let Some(p) = service_pid(run_dir, service) {
            return p;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    panic!("service {service} never appeared");
}

/// Runs `cmd` with its stdout a pipe whose reader has gone (`mpl ... | head -1`): it must end
/// by SIGPIPE, as any Unix filter does, without a panic.
pub fn assert_ends_quietly_on_a_closed_pipe(cmd: &mut Command) {
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let out = cmd.stdout(writer).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    use std::os::unix::process::ExitStatusExt;
    assert_eq!(out.status.signal(), Some(libc::SIGPIPE), "{stderr}");
}
