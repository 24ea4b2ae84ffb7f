//! The launcher supervises: Ctrl-C stops everything within the grace period and leaves
//! nothing behind; a killed service is restarted under "on-failure"; a killed or frozen one
//! stops the run under "never"; introspection works against a live run.

mod common;

use std::time::Duration;

use common::*;

#[test]
fn sigint_in_realtime_stops_everything_within_the_grace_period() {
    let (run_dir, mut bg) = Background::ready(
        "sigint",
        &[
            "--mode",
            "realtime",
            "--ticks",
            "100000",
            "--set",
            "run.grace_s=2.0",
        ],
    );
    std::thread::sleep(Duration::from_millis(700));
    assert!(service_pid(&run_dir, "physics").is_some(), "physics runs");
    bg.signal(libc::SIGINT);
    let (code, _) = bg.wait_exit(Duration::from_secs(10));
    assert_eq!(code, Some(130), "interrupted runs exit 130: {:?}", bg.seen);
    // Within the grace period: the launcher had to kill nobody.
    assert!(
        !bg.seen.iter().any(|l| l.contains("did not stop within")),
        "{:?}",
        bg.seen
    );
    assert!(
        processes_mentioning(&run_dir.display().to_string()).is_empty(),
        "processes of the run are left"
    );
    let summary = json(&run_dir.join("summary.json"));
    assert_eq!(summary["exit_reason"], "interrupted");
    assert_eq!(summary["mode"], "realtime");
    assert!(
        leftover_resources(&summary).is_empty(),
        "left: {:?}",
        leftover_resources(&summary)
    );
    // Real time at 20 Hz: in ~0.7 s physics did about 14 ticks, not the thousands of lockstep.
    let ticks = summary["services"]["physics"]["report"]["ticks"]
        .as_u64()
        .unwrap();
    assert!((1..1000).contains(&ticks), "ticks {ticks}");
    // Every service stopped on the request (exit 0), none had to be killed.
    for s in ["physics", "flocking"] {
        assert_eq!(summary["services"][s]["last_exit"], "exit code 0", "{s}");
    }
}

/// Kills `service` mid-run under "on-failure": it comes back and the run completes.
fn restart_case(service: &str) {
    // 30 s of simulated flight at 50x real time: long enough to kill the service mid-run.
    let (run_dir, mut bg) = Background::ready(
        &format!("restart-{service}"),
        &[
            "--mode",
            "realtime",
            "--ticks",
            "600",
            "--set",
            "run.speed=50.0",
        ],
    );
    std::thread::sleep(Duration::from_millis(200));
    let pid = wait_for_pid(&run_dir, service);
    unsafe { libc::kill(pid as i32, libc::SIGKILL) };
    assert!(
        bg.wait_for_line(&format!("restarting {service}"), Duration::from_secs(10)),
        "{:?}",
        bg.seen
    );
    let (code, _) = bg.wait_exit(Duration::from_secs(60));
    assert_eq!(code, Some(0), "{:?}", bg.seen);
    let summary = json(&run_dir.join("summary.json"));
    assert_eq!(summary["success"], true);
    assert_eq!(summary["ticks"], 600);
    assert_eq!(summary["services"][service]["restarts"], 1);
    assert!(
        leftover_resources(&summary).is_empty(),
        "left: {:?}",
        leftover_resources(&summary)
    );
    assert!(processes_mentioning(&run_dir.display().to_string()).is_empty());
}

#[test]
fn a_killed_flocking_is_restarted_under_on_failure_and_the_run_completes() {
    restart_case("flocking");
}

#[test]
fn a_killed_oracle_is_restarted_under_on_failure_and_the_run_completes() {
    restart_case("oracle");
}

/// Sends `signal` to flocking under "never": the run stops with a reason that `says` what
/// happened, and leaves nothing behind.
fn never_case(tag: &str, signal: i32, says: &str) {
    let (run_dir, mut bg) = Background::ready(
        tag,
        &[
            "--mode",
            "realtime",
            "--ticks",
            "100000",
            "--set",
            "services.flocking.restart=\"never\"",
            "--set",
            "run.heartbeat_timeout_s=3.0",
        ],
    );
    let pid = wait_for_pid(&run_dir, "flocking");
    unsafe { libc::kill(pid as i32, signal) };
    let (code, _) = bg.wait_exit(Duration::from_secs(20));
    assert_eq!(code, Some(1), "{:?}", bg.seen);
    assert!(
        !bg.seen.iter().any(|l| l.contains("did not stop within")),
        "{:?}",
        bg.seen
    );
    let summary = json(&run_dir.join("summary.json"));
    let reason = summary["exit_reason"].as_str().unwrap();
    assert!(
        reason.contains("flocking") && reason.contains(says) && reason.contains("never"),
        "{reason}"
    );
    assert!(
        bg.seen.iter().any(|l| l.contains("service flocking died")),
        "{:?}",
        bg.seen
    );
    assert_eq!(
        summary["services"]["flocking"]["incidents"][0]["action"],
        "run stopped"
    );
    assert!(leftover_resources(&summary).is_empty());
    assert!(processes_mentioning(&run_dir.display().to_string()).is_empty());
}

#[test]
fn a_killed_service_stops_the_run_under_never() {
    never_case("never", libc::SIGKILL, "signal 9");
}

/// A frozen service (SIGSTOP) sends no heartbeat: the launcher kills it, and "never" stops
/// the run.
#[test]
fn a_frozen_service_stops_the_run_under_never() {
    never_case("frozen-never", libc::SIGSTOP, "no heartbeat");
}

#[test]
fn topics_echo_and_hz_work_on_a_live_run() {
    let (_run_dir, mut bg) =
        Background::ready("introspect", &["--mode", "realtime", "--ticks", "100000"]);
    let run_id = announced_run_id(&bg);

    let topics = mpl().args(["topics", "--run", &run_id]).output().unwrap();
    let text = String::from_utf8_lossy(&topics.stdout);
    assert!(
        topics.status.success(),
        "{}",
        String::from_utf8_lossy(&topics.stderr)
    );
    let state_line = text
        .lines()
        .find(|l| l.starts_with("state "))
        .unwrap_or_else(|| panic!("{text}"));
    assert!(state_line.contains("mpl::State"), "{state_line}");
    let cols: Vec<&str> = state_line.split_whitespace().collect();
    assert_eq!(cols[2], "1", "one state publisher: {state_line}");
    assert!(cols[3].parse::<u32>().unwrap() >= 1, "{state_line}");

    let echo = mpl()
        .args(["echo", "state", "--count", "3", "--run", &run_id])
        .output()
        .unwrap();
    assert!(
        echo.status.success(),
        "{}",
        String::from_utf8_lossy(&echo.stderr)
    );
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&echo.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 3);
    assert_eq!(lines[0]["n_robots"], 5);
    assert_eq!(
        lines[0]["robots"].as_array().unwrap().len(),
        5,
        "arrays are trimmed to the robots in use"
    );
    let t0 = lines[0]["header"]["tick"].as_u64().unwrap();
    assert!(lines[2]["header"]["tick"].as_u64().unwrap() > t0);

    let hz = mpl()
        .args(["hz", "state", "--seconds", "2.5", "--run", &run_id])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&hz.stdout);
    let mean: f64 = text
        .lines()
        .last()
        .and_then(|l| l.split("mean ").nth(1))
        .and_then(|s| s.trim_end_matches(" Hz").parse().ok())
        .unwrap_or_else(|| panic!("{text}"));
    assert!(
        (10.0..30.0).contains(&mean),
        "state at 20 Hz, measured {mean}"
    );

    // The oracle publishes h* every tick.
    let truth = mpl()
        .args(["echo", "truth", "--count", "2", "--run", &run_id])
        .output()
        .unwrap();
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&truth.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 2, "{}", String::from_utf8_lossy(&truth.stderr));
    assert_eq!(lines[0]["h_star"].as_array().unwrap().len(), 4);
    assert_eq!(lines[0]["header"]["source"], 5, "published by the oracle");

    let bad = mpl()
        .args(["echo", "nosuch", "--run", &run_id])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("unknown topic 'nosuch'"));

    bg.signal(libc::SIGINT);
    assert_eq!(bg.wait_exit(Duration::from_secs(10)).0, Some(130));
}

/// The run id the launcher announced on its first line ("[mpl] run <id> -> <dir>").
fn announced_run_id(bg: &Background) -> String {
    bg.run_id()
}
