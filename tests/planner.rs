//! The planner in the pipeline: plans computed from state k are used from tick k + L, the
//! multi-process run equals the in-process one bit for bit, and the flock follows the plans.

mod common;

use common::*;

/// The default launch file (without the learner), which runs a planner.
fn with_planner() -> std::path::PathBuf {
    let file = default_launch();
    let text = std::fs::read_to_string(&file).unwrap();
    assert!(
        text.contains("[services.planner]"),
        "the default runs a planner"
    );
    file
}

/// The same without the planner (flocking flies the straight route over the targets).
fn without_planner() -> std::path::PathBuf {
    let text = std::fs::read_to_string(default_launch()).unwrap();
    let start = text.find("[services.planner]").unwrap();
    let end = start + text[start..].find("\n[services.").unwrap() + 1;
    let text = format!("{}{}", &text[..start], &text[end..]).replace(
        "depends_on = [\"physics\", \"planner\"]",
        "depends_on = [\"physics\"]",
    );
    write_launch(&temp_dir("no-planner"), "launch.toml", &text)
}

fn run_ok(file: &std::path::Path, tag: &str, args: &[&str]) -> std::path::PathBuf {
    let run_dir = temp_dir(tag).join("run");
    let out = launch(file, &run_dir, args);
    assert_exit(&out, 0);
    let summary = json(&run_dir.join("summary.json"));
    assert_eq!(summary["success"], true);
    assert!(leftover_resources(&summary).is_empty(), "{summary}");
    run_dir
}

fn report(run_dir: &std::path::Path, service: &str) -> serde_json::Value {
    json(&run_dir.join("services").join(format!("{service}.json")))
}

#[test]
fn lockstep_with_the_planner_equals_in_process_and_flies_its_plans() {
    let file = with_planner();
    let args = ["--ticks", "600"];
    let run = run_ok(&file, "planner-lockstep", &args);
    let physics = report(&run, "physics");
    let sim = simulate(&file, &["--set", "run.ticks=600"]);
    assert_eq!(
        sim["final_state"], physics["final_state"],
        "multi-process equals in-process"
    );
    // Period 1 s = 20 ticks, lead 0.2 s = 4 ticks: plans of ticks 0, 20, ..., 580 are used at
    // 4, 24, ..., 584.
    let flocking = report(&run, "flocking");
    assert_eq!(flocking["plans_used"], 30, "{flocking}");
    let planner = report(&run, "planner");
    assert_eq!(planner["period_ticks"], 20);
    assert_eq!(planner["lead_ticks"], 4);
    assert!(planner["plans"].as_u64().unwrap() >= 30, "{planner}");
    let r = &planner["report"];
    assert_eq!(r["plans_without_path"], 0, "{r}");
    assert!(r["last"]["faces"].as_u64().unwrap() > 0, "{r}");
    assert!(r["last"]["max_inner"].as_f64().unwrap() > 0.0, "{r}");
    // The plans matter: without a planner the flock flies the straight route.
    let plain = simulate(&without_planner(), &["--set", "run.ticks=600"]);
    assert_ne!(plain["final_state"], sim["final_state"]);
    // It flew the mission without touching a building.
    let mission = &json(&run.join("summary.json"))["mission"];
    assert!(
        mission["targets_visited"].as_u64().unwrap() >= 1,
        "{mission}"
    );
    assert_eq!(mission["collisions"]["robot_obstacle"], 0, "{mission}");
}

#[test]
fn real_time_flocking_takes_each_plan_when_it_is_due() {
    let run = run_ok(
        &with_planner(),
        "planner-realtime",
        &[
            "--ticks",
            "120",
            "--mode",
            "realtime",
            "--set",
            "run.speed=4",
        ],
    );
    let used = report(&run, "flocking")["plans_used"].as_u64().unwrap();
    // Plans of ticks 0, 20, ..., 100 (those computed in time); at least most of them.
    assert!((3..=6).contains(&used), "{used}");
}

#[test]
fn planner_settings_are_checked_against_the_tick() {
    let file = with_planner();
    for (set, field) in [
        ("planner.lead_s=0.07", "planner.lead_s"),
        ("planner.lead_s=2.0", "planner.lead_s"),
        ("planner.period_s=0", "planner.period_s"),
        ("planner.cell_m=100", "planner.cell_m"),
    ] {
        let out = launch(&file, &temp_dir("planner-bad").join("run"), &["--set", set]);
        assert_exit(&out, 2);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains(field) && err.contains("allowed") || err.contains("ticks"),
            "{set}: {err}"
        );
    }
}

/// The reason for a planner (spec/flocking.md 3.1): the goal term alone gets trapped among
/// the buildings; with A* waypoints the flock reaches the targets.
#[test]
fn with_the_planner_the_flock_visits_targets_the_straight_route_does_not() {
    let args = ["--set", "run.ticks=3000"];
    let planned = simulate(&with_planner(), &args);
    let straight = simulate(&without_planner(), &args);
    let visited = |s: &serde_json::Value| s["mission"]["targets_visited"].as_u64().unwrap();
    assert!(
        visited(&planned) >= visited(&straight) + 3,
        "planned {} vs straight {}",
        visited(&planned),
        visited(&straight)
    );
    assert_eq!(planned["mission"]["collisions"]["robot_obstacle"], 0);
}

#[test]
fn a_killed_planner_is_restarted_in_lockstep_and_the_run_completes() {
    let (run_dir, mut bg) = Background::ready("restart-planner-lockstep", &["--ticks", "8000"]);
    std::thread::sleep(std::time::Duration::from_millis(200));
    let pid = wait_for_pid(&run_dir, "planner");
    unsafe { libc::kill(pid as i32, libc::SIGKILL) };
    let (code, _) = bg.wait_exit(std::time::Duration::from_secs(120));
    assert_eq!(code, Some(0), "{:?}", bg.seen);
    let summary = json(&run_dir.join("summary.json"));
    assert_eq!(summary["ticks"], 8000);
    assert_eq!(summary["services"]["planner"]["restarts"], 1, "{summary}");
    assert!(leftover_resources(&summary).is_empty(), "{summary}");
}
