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

/// A live run is private to the user who launched it: its shared-memory files are open to
/// their owner only (iceoryx2's node counter aside, which holds no data), and a process of
/// another user can neither join it through `mpl` nor open one of its files. The other-user
/// half needs root (to act as `nobody`); without it the test says so and checks the modes.
#[test]
fn another_user_cannot_join_or_read_a_run() {
    use std::os::unix::fs::PermissionsExt;
    use std::os::unix::process::CommandExt;
    let (_run_dir, mut bg) =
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
    let mut data_file = None;
    for f in &files {
        let mode = std::fs::metadata(f).unwrap().permissions().mode() & 0o777;
        let name = f.file_name().unwrap().to_string_lossy().into_owned();
        if name.ends_with(".global_mgmt") {
            continue;
        }
        assert_eq!(mode & 0o077, 0, "{name} is open to others: mode {mode:o}");
        data_file.get_or_insert(f.clone());
    }
    let root_mode = std::fs::metadata(spec.root_dir())
        .unwrap()
        .permissions()
        .mode();
    assert_eq!(root_mode & 0o007, 0, "the run root is open to others");

    if unsafe { libc::geteuid() } != 0 {
        eprintln!("not root: the join and open as another user were not tried");
    } else {
        // `nobody` may not reach the build's own directory (CI builds under /root), so it
        // runs a copy of `mpl` from a directory it can enter.
        let bin_dir = temp_dir("nobody-bin");
        let bin = bin_dir.join("mpl");
        std::fs::copy(env!("CARGO_BIN_EXE_mpl"), &bin).unwrap();
        for p in [&bin_dir, &bin] {
            std::fs::set_permissions(p, std::fs::Permissions::from_mode(0o755)).unwrap();
        }
        let as_nobody = |cmd: &mut std::process::Command| {
            cmd.current_dir("/")
                .uid(65534)
                .gid(65534)
                .output()
                .unwrap_or_else(|e| panic!("running {cmd:?} as nobody: {e}"))
        };
        let echo = as_nobody(
            std::process::Command::new(&bin)
                .args(["echo", "state", "--count", "1", "--run", &run_id]),
        );
        let err = String::from_utf8_lossy(&echo.stderr);
        assert!(!echo.status.success(), "another user joined the run");
        assert!(
            err.contains("a run can only be joined by the user who launched it"),
            "{err}"
        );
        let open = as_nobody(std::process::Command::new("/bin/cat").arg(data_file.unwrap()));
        let err = String::from_utf8_lossy(&open.stderr);
        assert!(
            !open.status.success() && err.contains("Permission denied"),
            "another user read the run's shared memory: {err}"
        );
        let _ = std::fs::remove_dir_all(&bin_dir);
    }
    bg.signal(libc::SIGINT);
    assert_eq!(bg.wait_exit(Duration::from_secs(10)).0, Some(130));
}
