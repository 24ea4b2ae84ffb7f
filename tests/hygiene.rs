//! Shared-memory hygiene: what a launcher killed with SIGKILL leaves behind is reported by
//! `mpl doctor` and swept by the next `mpl launch`, which says so. The sweep is machine-wide,
//! so `.config/nextest.toml` runs this test alone.

mod common;

use std::time::{Duration, SystemTime};

use common::*;
use mpl_runtime::{RunSpec, Wakeup};

#[test]
fn a_crashed_launchers_files_are_reported_and_swept_by_the_next_launch() {
    let (run_dir, mut bg) =
        Background::ready("crashed", &["--mode", "realtime", "--ticks", "100000"]);
    let run_id = bg.run_id();
    let spec = RunSpec::new(&run_id, Wakeup::Event).unwrap();
    // Kill the launcher and every service at once: nobody gets to clean up.
    for pid in processes_mentioning(&run_dir.display().to_string()) {
        unsafe { libc::kill(pid as i32, libc::SIGKILL) };
    }
    bg.signal(libc::SIGKILL);
    bg.wait_exit(Duration::from_secs(10));
    let left = spec.resources();
    assert!(!left.is_empty(), "a SIGKILLed run leaves files");
    // Pretend the crash was a minute ago (younger files could belong to a run starting up).
    let backdate = || {
        let past = SystemTime::now() - Duration::from_secs(60);
        std::fs::File::open(spec.root_dir())
            .unwrap()
            .set_modified(past)
            .unwrap();
    };
    backdate();

    let doctor = mpl()
        .args(["doctor", "--launch"])
        .arg(repo_launch())
        .output()
        .unwrap();
    let report = String::from_utf8_lossy(&doctor.stdout);
    assert!(
        report.lines().any(|l| l.starts_with("warn  stale files:")),
        "{report}"
    );

    // Looking at a run's nodes may tidy its dead ones (and touch the directory).
    backdate();
    let next_dir = temp_dir("after-crash").join("run");
    let out = launch(&default_launch(), &next_dir, &["--ticks", "5"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("stale run(s)"), "{stderr}");
    assert!(spec.resources().is_empty(), "left: {:?}", spec.resources());
    assert!(!spec.root_dir().exists());
}

/// A local user made for one test (`useradd`), removed again (`userdel -r`) when dropped.
struct TestUser {
    name: String,
    uid: u32,
    gid: u32,
}

impl TestUser {
    fn create(tag: &str) -> Self {
        let name = format!("mpl{tag}{}", std::process::id() % 100_000);
        let out = std::process::Command::new("useradd")
            .args([
                "--system",
                "--no-create-home",
                "--shell",
                "/usr/sbin/nologin",
                &name,
            ])
            .output()
            .expect("useradd runs");
        assert!(out.status.success(), "useradd {name}: {out:?}");
        let id = |flag: &str| -> u32 {
            let out = std::process::Command::new("id")
                .args([flag, &name])
                .output()
                .unwrap();
            String::from_utf8_lossy(&out.stdout).trim().parse().unwrap()
        };
        Self {
            uid: id("-u"),
            gid: id("-g"),
            name,
        }
    }

    /// Runs `program args` as this user alone (no group of root's), from `/`.
    fn run(&self, program: &std::path::Path, args: &[&str]) -> std::process::Output {
        std::process::Command::new("setpriv")
            .arg(format!("--reuid={}", self.uid))
            .arg(format!("--regid={}", self.gid))
            .args(["--clear-groups", "--"])
            .arg(program)
            .args(args)
            .current_dir("/")
            .output()
            .unwrap_or_else(|e| panic!("running {} as {}: {e}", program.display(), self.name))
    }

    /// Runs a shell line as this user; true when it succeeded.
    fn sh(&self, line: &str) -> (bool, String) {
        let out = self.run(std::path::Path::new("/bin/sh"), &["-c", line]);
        (
            out.status.success(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    }
}

impl Drop for TestUser {
    fn drop(&mut self) {
        let _ = std::process::Command::new("userdel")
            .arg(&self.name)
            .output();
        let _ = std::fs::remove_dir_all(format!("/tmp/mpl-iox-{}", self.uid));
    }
}

/// A live run is private to the user who launched it: its root and every one of its
/// shared-memory files (iceoryx2's node counter included, which iceoryx2 alone would make
/// world-writable) are open to their owner only. Another local user, made by the test, can
/// neither join the run through `mpl`, nor read, write or truncate its files, nor make files
/// in its root, but runs their own launch beside it; and a restart after all those tries
/// still works. The other-user half needs
/// root (`useradd`); without it the test says so and checks the modes.
#[test]
fn another_user_can_neither_read_write_nor_disrupt_a_run() {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    let (run_dir, mut bg) =
        Background::ready("private", &["--mode", "realtime", "--ticks", "100000"]);
    let run_id = bg.run_id();
    let spec = RunSpec::new(&run_id, Wakeup::Event).unwrap();
    let files: Vec<std::path::PathBuf> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(&spec.prefix()))
        .map(|e| e.path())
        .collect();
    assert!(files.len() > 10, "the run's shared memory: {files:?}");
    for f in &files {
        let mode = std::fs::metadata(f).unwrap().permissions().mode() & 0o777;
        assert_eq!(
            mode & 0o077,
            0,
            "{} is open to others: mode {mode:o}",
            f.display()
        );
    }
    let counter = files
        .iter()
        .find(|f| f.to_string_lossy().ends_with(".global_mgmt"))
        .expect("the run's node counter segment")
        .clone();
    let data_file = files
        .iter()
        .find(|f| f.to_string_lossy().ends_with(".data"))
        .expect("a data segment")
        .clone();
    let root = mpl_runtime::run::runs_root();
    let root_mode = std::fs::metadata(&root).unwrap().permissions().mode() & 0o777;
    assert_eq!(root_mode, 0o700, "{} is mode {root_mode:o}", root.display());

    if unsafe { libc::geteuid() } != 0 {
        eprintln!("not root: the tries as another user were not made");
    } else {
        let other = TestUser::create("iso");
        // The other user may not reach the build's own directory (CI builds under /root), so
        // it runs a copy of `mpl` from a directory it can enter.
        let bin_dir = temp_dir("other-user-bin");
        let bin = bin_dir.join("mpl");
        std::fs::copy(env!("CARGO_BIN_EXE_mpl"), &bin).unwrap();
        for p in [&bin_dir, &bin] {
            std::fs::set_permissions(p, std::fs::Permissions::from_mode(0o755)).unwrap();
        }
        let echo = other.run(&bin, &["echo", "state", "--count", "1", "--run", &run_id]);
        let err = String::from_utf8_lossy(&echo.stderr);
        assert!(!echo.status.success(), "another user joined the run");
        assert!(err.contains("runs are private"), "{err}");
        let tries = [
            (
                "read a data segment",
                format!("cat {}", data_file.display()),
            ),
            (
                "write the node counter",
                format!("printf garbage-garbage-garbage > {}", counter.display()),
            ),
            (
                "truncate the node counter",
                format!("truncate -s 0 {}", counter.display()),
            ),
            ("list the runs root", format!("ls {}", root.display())),
            (
                "make a file in the run root",
                format!("touch {}/x", spec.root_dir().display()),
            ),
        ];
        for (what, line) in tries {
            let (ok, err) = other.sh(&line);
            assert!(
                !ok && err.contains("Permission denied"),
                "another user could {what}: {err}"
            );
        }
        // Anyone may make a name in /dev/shm, the run's prefix too: it must not stop the run.
        let squat = format!("/dev/shm/{}squatted.data", spec.prefix());
        let (ok, err) = other.sh(&format!("touch {squat}"));
        assert!(ok, "{err}");
        // The other user runs their own launch beside ours, under their own runs root.
        let home = temp_dir("other-user-home");
        let file = write_launch(
            &home,
            "launch.toml",
            "name = \"other\"\n[run]\nticks = 5\n[scenario]\nsite = { open = true }\n\
             [services.physics]\n[services.flocking]\ndepends_on = [\"physics\"]\n",
        );
        std::os::unix::fs::chown(&home, Some(other.uid), Some(other.gid)).unwrap();
        let (ok, err) = other.sh(&format!(
            "{} launch {} --run-dir {}/run",
            bin.display(),
            file.display(),
            home.display()
        ));
        assert!(ok, "the other user's own run failed beside ours: {err}");
        let theirs = std::fs::metadata(format!("/tmp/mpl-iox-{}", other.uid)).unwrap();
        assert_eq!(
            (theirs.uid(), theirs.permissions().mode() & 0o777),
            (other.uid, 0o700)
        );
        let _ = std::fs::remove_dir_all(&home);
        let _ = std::fs::remove_dir_all(&bin_dir);
    }
    // A restart creates a node, which takes a new id from the node counter.
    let flocking = service_pid(&run_dir, "flocking").expect("flocking's pid");
    unsafe { libc::kill(flocking as i32, libc::SIGKILL) };
    assert!(
        bg.wait_for_line("flocking is ready again", Duration::from_secs(30)),
        "flocking was not restarted"
    );
    bg.signal(libc::SIGINT);
    assert_eq!(bg.wait_exit(Duration::from_secs(10)).0, Some(130));
    let _ = std::fs::remove_file(format!("/dev/shm/{}squatted.data", spec.prefix()));
}
