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
