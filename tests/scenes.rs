//! Scene files and the site in a run: `mpl scene generate/show`, hand-written scene files with
//! errors, `[scenario] site` in launch.toml, the `scene` topic and the mission bookkeeping.

mod common;

use std::path::Path;
use std::time::Duration;

use common::*;

fn scene(args: &[&str]) -> std::process::Output {
    mpl().arg("scene").args(args).output().unwrap()
}

#[test]
fn generate_is_deterministic_atomic_and_show_draws_a_png() {
    let dir = temp_dir("scene-gen");
    let (a, b) = (dir.join("a.json"), dir.join("b.json"));
    for f in [&a, &b] {
        let out = scene(&["generate", "--seed", "4", "--out", f.to_str().unwrap()]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    let names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names.len(), 2, "no temporary file is left: {names:?}");
    let png = dir.join("top.png");
    let out = scene(&["show", a.to_str().unwrap(), "--png", png.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(summary["start_reachable"], true);
    assert_eq!(summary["unreachable_targets"], serde_json::json!([]));
    assert!(summary["buildings"].as_u64().unwrap() > 0);
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
}

const GOOD: &str = r#"{"dimension": 3,
 "domain": {"lower": [0, 0, 0], "upper": [100, 100, 50]},
 "boxes": [{"center": [60, 60, 5], "half_extents": [5, 5, 5], "yaw": 0.3}],
 "seed": [20, 20, 10],
 "start": {"center": [20, 20, 10], "half_extents": [8, 8]},
 "targets": [{"pos": [85, 85, 0], "kind": "victim"}, {"pos": [20, 80, 0], "kind": "fire"}]}"#;

fn bad_scene(tag: &str, text: &str, expect: &[&str]) {
    let dir = temp_dir(tag);
    let file = dir.join("hand.json");
    std::fs::write(&file, text).unwrap();
    let out = scene(&["show", file.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{tag}: {stderr}");
    assert!(
        stderr.contains("hand.json"),
        "{tag}: names the file: {stderr}"
    );
    for e in expect {
        assert!(stderr.contains(e), "{tag}: lacks {e:?}: {stderr}");
    }
}

#[test]
fn hand_written_scene_files_are_checked_with_clear_errors() {
    let dir = temp_dir("scene-good");
    let file = dir.join("hand.json");
    std::fs::write(&file, GOOD).unwrap();
    let out = scene(&["show", file.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    bad_scene("json", "{\"domain\": [", &["hand.json:1:"]);
    bad_scene(
        "extent",
        &GOOD.replace("[5, 5, 5]", "[5, -2, 5]"),
        &["boxes[0].half_extents[1]", "> 0"],
    );
    bad_scene(
        "start",
        &GOOD.replace("\"center\": [20, 20, 10]", "\"center\": [58, 58, 10]"),
        &["start", "boxes[0]", "free ground"],
    );
    bad_scene(
        "outside",
        &GOOD.replace("[85, 85, 0]", "[185, 85, 0]"),
        &["targets[0].pos", "outside the domain"],
    );
    bad_scene(
        "kind",
        &GOOD.replace("\"fire\"", "\"smoke\""),
        &["smoke", "victim", "fire"],
    );
    bad_scene(
        "unknown",
        &GOOD.replace("\"seed\"", "\"seeds\""),
        &["seeds"],
    );
    bad_scene(
        "dimension",
        &GOOD.replace("\"dimension\": 3", "\"dimension\": 2"),
        &["dimension", "allowed: 3"],
    );
    // A domain whose reachability grid would not fit in memory (it aborted before).
    bad_scene(
        "huge",
        &GOOD.replace("\"upper\": [100, 100, 50]", "\"upper\": [1e9, 1e9, 50]"),
        &["domain.upper[0]", "allowed: -1000000..=1000000 m"],
    );
    bad_scene(
        "wide",
        &GOOD.replace("\"upper\": [100, 100, 50]", "\"upper\": [100, 90000, 50]"),
        &["domain.upper[1]", "allowed: at most 4000 m"],
    );
}

#[test]
fn a_scene_file_past_its_size_limit_is_refused_without_reading_it_all() {
    let out = scene(&["show", "/dev/zero"]);
    assert_exit(&out, 2);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("/dev/zero") && stderr.contains("allowed at most 16777216 bytes"),
        "{stderr}"
    );
}

#[test]
fn show_into_a_closed_pipe_ends_quietly() {
    let dir = temp_dir("scene-pipe");
    let file = dir.join("hand.json");
    std::fs::write(&file, GOOD).unwrap();
    assert_ends_quietly_on_a_closed_pipe(mpl().args(["scene", "show"]).arg(&file));
}

fn launch_text(scenario: &str) -> String {
    format!("name = \"site\"\n[run]\nticks = 200\n[scenario]\n{scenario}\n[services.physics]\n\n[services.flocking]\ndepends_on = [\"physics\"]\n")
}

fn refused(tag: &str, scenario: &str, expect: &[&str]) {
    let dir = temp_dir(tag);
    std::fs::write(dir.join("site.json"), GOOD).unwrap();
    let file = write_launch(&dir, "launch.toml", &launch_text(scenario));
    let run_dir = dir.join("run");
    let out = launch(&file, &run_dir, &[]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{tag}: {stderr}");
    for e in expect {
        assert!(stderr.contains(e), "{tag}: lacks {e:?}: {stderr}");
    }
    assert!(!run_dir.exists(), "{tag}: no run directory");
}

#[test]
fn a_bad_site_in_launch_toml_is_refused_before_anything_starts() {
    refused(
        "missing",
        "site = \"nope.json\"",
        &["scenario.site", "nope.json"],
    );
    refused(
        "negative",
        "site = { seed = -1 }",
        &["scenario.site", "allowed"],
    );
    refused(
        "typo",
        "site = { sed = 1 }",
        &["scenario.site", "unknown key `sed`"],
    );
    refused("number", "site = 3", &["scenario.site", "allowed"]);
    refused(
        "start-in-building",
        "site = \"site.json\"\nstart = [60.0, 60.0, 5.0]",
        &["scenario.start", "inside obstacle boxes[0]"],
    );
    refused(
        "waypoint-far",
        "site = \"site.json\"\nwaypoints = [[50.0, 50.0, 10.0], [1e308, 0.0, 10.0]]",
        &[
            "scenario.waypoints[1]",
            "outside the site",
            "[0.0, 0.0, 0.0]..[100.0, 100.0, 50.0]",
        ],
    );
    refused(
        "waypoint-nan",
        "site = \"site.json\"\nwaypoints = [[nan, 50.0, 10.0]]",
        &["scenario.waypoints[0]", "finite"],
    );
}

fn mission(run_dir: &Path) -> serde_json::Value {
    json(&run_dir.join("summary.json"))["mission"].clone()
}

#[test]
fn a_run_over_a_scene_file_starts_in_its_start_area_and_books_the_mission() {
    let dir = temp_dir("scene-run");
    std::fs::write(dir.join("site.json"), GOOD).unwrap();
    let file = write_launch(
        &dir,
        "launch.toml",
        &launch_text("site = \"site.json\"\nspacing = 3.0"),
    );
    let run_dir = dir.join("run");
    let out = launch(&file, &run_dir, &["--ticks", "1200"]);
    assert_exit(&out, 0);
    let m = mission(&run_dir);
    assert_eq!(m["targets_total"], 2);
    for key in ["robot_robot", "robot_obstacle", "robot_ground"] {
        assert!(m["collisions"][key].is_u64(), "{key}: {m}");
    }
    assert!(m["mission_time_s"].as_f64().unwrap() > 0.0);
    // The route is the targets nearest first: the fire spot (20, 80) is visited first.
    let t = &m["targets"];
    assert_eq!(t[1]["kind"], "fire");
    let (fire, victim) = (t[1]["visited_at"].as_f64(), t[0]["visited_at"].as_f64());
    assert!(fire.is_some(), "{m}");
    if let Some(v) = victim {
        assert!(v > fire.unwrap());
    }
    // The same episode in one process books the same mission.
    let sim = simulate(&file, &["--set", "run.ticks=1200"]);
    assert_eq!(sim["mission"], m);
    let report = json(&run_dir.join("services").join("physics.json"));
    assert_eq!(report["final_state"], sim["final_state"]);
}

fn announced_run_id(bg: &Background) -> String {
    bg.seen
        .iter()
        .find_map(|l| l.strip_prefix("[mpl] run "))
        .and_then(|l| l.split_whitespace().next())
        .map(str::to_string)
        .expect("the launcher announces its run id")
}

#[test]
fn a_late_subscriber_receives_the_scene() {
    let dir = temp_dir("scene-late");
    std::fs::write(dir.join("site.json"), GOOD).unwrap();
    let file = write_launch(&dir, "launch.toml", &launch_text("site = \"site.json\""));
    let run_dir = dir.join("run");
    let mut bg = Background::start(
        &file,
        &run_dir,
        &["--mode", "realtime", "--ticks", "100000"],
    );
    assert!(
        bg.wait_for_line("episode started", Duration::from_secs(30)),
        "{:?}",
        bg.seen
    );
    let run_id = announced_run_id(&bg);
    // Joins well after physics published the scene.
    std::thread::sleep(Duration::from_millis(500));
    let mut echo = mpl()
        .args(["echo", "scene", "--count", "1", "--run", &run_id])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    while echo.try_wait().unwrap().is_none() && t0.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(50));
    }
    let timed_out = echo.try_wait().unwrap().is_none();
    if timed_out {
        echo.kill().unwrap();
    }
    let echo = echo.wait_with_output().unwrap();
    bg.signal(libc::SIGINT);
    bg.wait_exit(Duration::from_secs(20));
    assert!(!timed_out, "the late subscriber never received the scene");
    assert!(echo.status.success());
    let s: serde_json::Value = serde_json::from_slice(&echo.stdout).unwrap();
    assert_eq!(s["n_obstacles"], 1);
    assert_eq!(s["n_targets"], 2);
    assert_eq!(s["bounds"], serde_json::json!([0.0, 0.0, 100.0, 100.0]));
    assert_eq!(s["start"], serde_json::json!([20.0, 20.0, 10.0]));
    assert_eq!(s["obstacles"][0]["yaw"], 0.3);
    assert_eq!(s["targets"][1]["kind"], 2);
}
