//! The run lifecycle holds against careless or hostile use: a stage that publishes only
//! invalid messages stops the run (the liveness rule), a run directory is private and taken by
//! one launch at a time, a full disk is named, and every signal that ends a run cleans up.

mod common;

use std::collections::HashMap;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use common::*;

/// A model file of the paper's architecture whose weights are all 1e308: finite, so accepted,
/// but the learner's Ĥ overflows to NaN.
fn overflowing_model(dir: &Path) -> PathBuf {
    let mlp = mpl_learner::mlp::Mlp::paper();
    let params = vec![1e308; mlp.n_params()];
    let model = mpl_learner::weights::Model {
        mlp,
        params,
        meta: HashMap::new(),
        step_sizes: None,
    };
    let path = dir.join("overflowing.safetensors");
    model.save(&path).unwrap();
    path
}

/// Every process of the run is gone and its shared memory removed.
#[track_caller]
fn assert_clean(run_dir: &Path, summary: &serde_json::Value) {
    assert!(
        processes_mentioning(&run_dir.display().to_string()).is_empty(),
        "processes of the run are left"
    );
    let left = leftover_resources(summary);
    assert!(left.is_empty(), "left: {left:?}");
}

fn nan_learner_case(mode: &str) {
    let dir = temp_dir(&format!("nan-{mode}"));
    let model = overflowing_model(&dir);
    let run_dir = dir.join("run");
    let mut bg = Background::start(
        // The repository's launch file, with its learner (and the model given here).
        &repo_launch(),
        &run_dir,
        &[
            "--mode",
            mode,
            "--ticks",
            "100000",
            "--set",
            &format!("learner.model=\"{}\"", model.display()),
            "--set",
            "run.heartbeat_timeout_s=2",
        ],
    );
    // The bound is 2 x 2 s after the episode starts; the limit only keeps a broken build
    // from hanging the test.
    let (code, _) = bg.wait_exit(Duration::from_secs(120));
    assert_eq!(
        code,
        Some(1),
        "{mode}: the run must stop with a failure: {:?}",
        bg.seen
    );
    let said = bg.seen.join("\n");
    assert!(
        said.contains("learner") && said.contains("'preference'") && said.contains("invalid"),
        "{mode}: the launcher names the stage, the topic and the drops: {said}"
    );
    let summary = json(&run_dir.join("summary.json"));
    let stuck = &summary["stuck"];
    assert_eq!(stuck["stage"], "learner", "{mode}: {stuck}");
    assert_eq!(stuck["topic"], "preference", "{mode}: {stuck}");
    assert_eq!(stuck["bound_s"], 4.0, "{mode}: 2 x heartbeat_timeout_s");
    let dropped: u64 = stuck["invalid_dropped"]
        .as_object()
        .unwrap()
        .values()
        .map(|v| v.as_u64().unwrap())
        .sum();
    assert!(dropped > 0, "{mode}: drops counted: {stuck}");
    assert_eq!(summary["success"], false);
    assert_eq!(summary["exit_code"], 1);
    assert!(
        summary["exit_reason"].as_str().unwrap().contains("learner"),
        "{summary}"
    );
    assert_clean(&run_dir, &summary);
}

#[test]
fn a_learner_that_publishes_only_nan_stops_a_lockstep_run() {
    nan_learner_case("lockstep");
}

#[test]
fn a_learner_that_publishes_only_nan_stops_a_realtime_run() {
    nan_learner_case("realtime");
}

#[test]
fn every_signal_that_ends_a_run_stops_it_cleanly_with_summary() {
    for (sig, name) in [
        (libc::SIGHUP, "SIGHUP"),
        (libc::SIGTERM, "SIGTERM"),
        (libc::SIGINT, "SIGINT"),
        (libc::SIGQUIT, "SIGQUIT"),
    ] {
        let (run_dir, mut bg) = Background::ready(
            &format!("sig{sig}"),
            &["--mode", "realtime", "--ticks", "100000"],
        );
        std::thread::sleep(Duration::from_millis(300));
        bg.signal(sig);
        let (code, _) = bg.wait_exit(Duration::from_secs(20));
        assert_eq!(code, Some(128 + sig), "{name}: 128 + signal: {:?}", bg.seen);
        let summary = json(&run_dir.join("summary.json"));
        assert_eq!(summary["exit_reason"], "interrupted", "{name}");
        assert_eq!(summary["signal"], name);
        assert_eq!(summary["exit_code"], 128 + sig, "{name}");
        for s in ["physics", "flocking", "planner"] {
            assert_eq!(
                summary["services"][s]["last_exit"], "exit code 0",
                "{name}: {s} stopped on the request"
            );
        }
        assert_clean(&run_dir, &summary);
    }
}

#[test]
fn a_second_launch_into_a_running_run_directory_is_refused_naming_the_holder() {
    let (run_dir, mut bg) = Background::ready("lock", &["--mode", "realtime", "--ticks", "100000"]);
    let out = launch(&default_launch(), &run_dir, &["--ticks", "5"]);
    assert_exit(&out, 2);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("in use by another launch"), "{err}");
    assert!(err.contains(&format!("pid {}", bg.child.id())), "{err}");
    assert!(err.contains(&bg.run_id()), "{err}");
    // The refused launch touched nothing of the running one.
    assert!(
        service_pid(&run_dir, "physics").is_some(),
        "the first run goes on"
    );
    bg.signal(libc::SIGINT);
    assert_eq!(bg.wait_exit(Duration::from_secs(20)).0, Some(130));
    let summary = json(&run_dir.join("summary.json"));
    assert_clean(&run_dir, &summary);
    // Free again once the first launch ended.
    assert_exit(&launch(&default_launch(), &run_dir, &["--ticks", "5"]), 0);
}

#[test]
fn run_directory_files_are_private_to_their_user() {
    let run_dir = temp_dir("private").join("run");
    let out = launch(&default_launch(), &run_dir, &["--ticks", "5"]);
    assert_exit(&out, 0);
    let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
    for d in [
        run_dir.clone(),
        run_dir.join("logs"),
        run_dir.join("services"),
    ] {
        assert_eq!(mode(&d), 0o700, "{}", d.display());
    }
    for f in [
        "launch.toml",
        "summary.json",
        "run.lock",
        "logs/physics.log",
        "services/physics.json",
    ] {
        assert_eq!(mode(&run_dir.join(f)), 0o600, "{f}");
    }
    // A folder the user named that exists already (`--run-dir /tmp`, say) keeps its mode; the
    // run's own files in it are still private.
    let shared = temp_dir("shared-run-dir");
    std::fs::set_permissions(&shared, std::fs::Permissions::from_mode(0o1777)).unwrap();
    assert_exit(&launch(&default_launch(), &shared, &["--ticks", "5"]), 0);
    let kept = std::fs::metadata(&shared).unwrap().permissions().mode() & 0o7777;
    assert_eq!(kept, 0o1777, "the existing --run-dir's mode was changed");
    assert_eq!(mode(&shared.join("summary.json")), 0o600);
}

/// A tmpfs mounted for one test, unmounted (and its mount point removed) on drop.
struct SmallDisk(PathBuf);

impl SmallDisk {
    fn mount(dir: &Path, size: &str) -> Self {
        std::fs::create_dir_all(dir).unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir)
            .status()
            .unwrap()
            .success();
        assert!(ok, "mounting a tmpfs needs root (the tests run as root)");
        Self(dir.to_path_buf())
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
        let _ = std::fs::remove_dir(&self.0);
    }
}

#[test]
fn a_full_disk_is_named_and_leaves_no_temporary_file() {
    let disk = SmallDisk::mount(&temp_dir("disk").join("mnt"), "200k");
    let run_dir = disk.0.join("run");
    let out = launch(&default_launch(), &run_dir, &["--ticks", "100000"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("the disk is full") || err.contains("no space left on device"),
        "{err}"
    );
    assert!(!err.contains("exit code 101"), "no service panicked: {err}");
    let tmp: Vec<String> = walk(&run_dir)
        .into_iter()
        .filter(|p| p.contains(".tmp."))
        .collect();
    assert!(tmp.is_empty(), "temporary files left: {tmp:?}");
    // The journals that filled the disk are removed at the end, so the summary fits.
    let summary = json(&run_dir.join("summary.json"));
    assert!(
        summary["exit_reason"]
            .as_str()
            .unwrap()
            .contains("no space left on device"),
        "{summary}"
    );
    assert_clean(&run_dir, &summary);
}

fn walk(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p.display().to_string());
        }
    }
    out
}
