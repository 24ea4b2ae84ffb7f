//! A user's own node declared in a launch file (`[services.NAME] command = [...]`): the Python
//! example `examples/python/goal_seeker.py` replaces flocking, joins the run in lockstep, is
//! supervised (restarted after a kill) and recorded like a built-in service; bad declarations
//! are refused with the field and the allowed values.
//!
//! The Python node needs iceoryx2's Python binding: tools/test points `MPL_LOGGER_VENV` at an
//! environment that has it (the logger's pins).

mod common;

use std::path::{Path, PathBuf};

use common::*;

/// The repository's root.
fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A launch file beside a copy of the Python example, which it names by a relative path
/// (resolved against the launch file's folder): physics, the recorder and the example node in
/// place of flocking, heading for (150, 60, 10).
fn seeker_launch(extra: &str) -> PathBuf {
    let dir = temp_dir("seeker");
    std::fs::copy(
        repo().join("examples/python/goal_seeker.py"),
        dir.join("goal_seeker.py"),
    )
    .unwrap();
    let text = format!(
        "name = \"seeker\"\nseed = 3\n[run]\nticks = 200\n[scenario]\nsite = {{ open = true }}\n\
         [services.physics]\n[services.recorder]\n\
         [services.seeker]\ncommand = [\"{{python}}\", \"goal_seeker.py\", \"--goal\", \"150\", \"60\", \"10\"]\n\
         inputs = [\"state\"]\noutputs = [\"command\"]\ndepends_on = [\"physics\"]\n{extra}"
    );
    write_launch(&dir, "launch.toml", &text)
}

fn centroid(state: &serde_json::Value) -> [f64; 3] {
    let robots = state.as_array().unwrap();
    let mut c = [0.0; 3];
    for r in robots {
        for (k, ck) in c.iter_mut().enumerate() {
            *ck += r["pos"][k].as_f64().unwrap() / robots.len() as f64;
        }
    }
    c
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}

#[test]
fn a_python_node_replaces_flocking_in_lockstep_and_is_recorded() {
    let run_dir = temp_dir("seeker-run").join("run");
    let out = launch(&seeker_launch(""), &run_dir, &[]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let summary = json(&run_dir.join("summary.json"));
    let physics = &summary["services"]["physics"]["report"];
    // Lockstep: physics advanced every tick on the node's command of that tick.
    assert_eq!(physics["ticks"], 200, "{physics}");
    assert_eq!(physics["commands_received"], 200, "{physics}");
    assert!(summary["services"]["seeker"].is_object(), "{summary}");
    // The node's law flew the team toward its goal (200 ticks at 4 m/s: 40 m of flight).
    let goal = [150.0, 60.0, 10.0];
    let before = distance(start_centroid(), goal);
    let report = json(&run_dir.join("services/physics.json"));
    let after = distance(centroid(&report["final_state"]), goal);
    assert!(
        after < before - 20.0,
        "the team did not head for the goal: {before:.1} m from it, then {after:.1} m"
    );
    // Recorded like any service: every command the node sent is in the MCAP file (one per
    // state: the 200 physics flew on and the answer to the final state).
    let rec = &summary["services"]["recorder"]["report"]["topics"]["command"];
    assert_eq!(rec["written"], 201, "{rec}");
    assert_eq!(rec["lost"], 0, "{rec}");
    // Its output went to its log; nothing of the run is left behind.
    let log = std::fs::read_to_string(run_dir.join("logs/seeker.log")).unwrap();
    assert!(log.contains("seeker: answered"), "{log}");
    assert!(leftover_resources(&summary).is_empty());
    assert!(processes_mentioning(&run_dir.display().to_string()).is_empty());
}

/// Where the team starts on the open site: the centroid after one tick of physics alone.
fn start_centroid() -> [f64; 3] {
    let text = "name = \"start\"\nseed = 3\n[run]\nticks = 1\n[scenario]\nsite = { open = true }\n\
                [services.physics]\n";
    let file = write_launch(&temp_dir("seeker-start"), "launch.toml", text);
    centroid(&simulate(&file, &[])["final_state"])
}

/// The pid of the user node `name` of the run in `run_dir` (found by its environment).
fn node_pid(run_dir: &Path, name: &str) -> Option<u32> {
    let want = [
        format!("MPL_RUN_DIR={}", run_dir.display()),
        format!("MPL_NODE_NAME={name}"),
    ];
    std::fs::read_dir("/proc")
        .unwrap()
        .flatten()
        .filter_map(|e| e.file_name().to_str()?.parse::<u32>().ok())
        .find(|pid| {
            let env = std::fs::read(format!("/proc/{pid}/environ")).unwrap_or_default();
            let vars: Vec<String> = env
                .split(|b| *b == 0)
                .map(|v| String::from_utf8_lossy(v).into_owned())
                .collect();
            want.iter().all(|w| vars.contains(w))
        })
}

#[test]
fn a_killed_user_node_is_restarted_under_on_failure_and_the_run_completes() {
    let file = seeker_launch("restart = \"on-failure\"\nmax_restarts = 2\n");
    let run_dir = temp_dir("seeker-restart").join("run");
    let mut bg = Background::start(
        &file,
        &run_dir,
        &[
            "--mode",
            "realtime",
            "--ticks",
            "600",
            "--set",
            "run.speed=5.0",
        ],
    );
    assert!(
        bg.wait_for_line("ready; episode started", std::time::Duration::from_secs(60)),
        "{:?}",
        bg.seen
    );
    let pid = node_pid(&run_dir, "seeker").expect("the node runs");
    unsafe { libc::kill(pid as i32, libc::SIGKILL) };
    assert!(
        bg.wait_for_line("restarting seeker", std::time::Duration::from_secs(10)),
        "{:?}",
        bg.seen
    );
    let (code, _) = bg.wait_exit(std::time::Duration::from_secs(60));
    assert_eq!(code, Some(0), "{:?}", bg.seen);
    let summary = json(&run_dir.join("summary.json"));
    assert_eq!(summary["ticks"], 600);
    assert_eq!(summary["services"]["seeker"]["restarts"], 1, "{summary}");
    assert!(leftover_resources(&summary).is_empty());
    assert!(node_pid(&run_dir, "seeker").is_none());
}

/// The examples cargo built beside this test (`target/<profile>/examples/`).
fn example(name: &str) -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let profile = exe.parent().and_then(Path::parent).unwrap();
    let path = profile.join("examples").join(name);
    assert!(path.exists(), "{} is not built", path.display());
    path
}

#[test]
fn a_rust_node_built_from_the_examples_flies_the_team_in_lockstep() {
    let text = format!(
        "name = \"climb\"\nseed = 3\n[run]\nticks = 200\n[scenario]\nsite = {{ open = true }}\n\
         [services.physics]\n[services.climb]\ncommand = [\"{}\"]\ninputs = [\"state\"]\n\
         outputs = [\"command\"]\ndepends_on = [\"physics\"]\n",
        example("climb_node").display()
    );
    let height = flown_height(&write_launch(&temp_dir("climb"), "launch.toml", &text), 200);
    assert!(
        (height - 15.0).abs() < 1.0,
        "mean height {height:.2} m after 10 s"
    );
}

/// Launches `file` (lockstep, `ticks` ticks), checks that physics advanced on a command every
/// tick and that nothing was left behind; the team's final mean height, m.
fn flown_height(file: &Path, ticks: u64) -> f64 {
    let run_dir = temp_dir("height-run").join("run");
    let out = launch(file, &run_dir, &[]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report = json(&run_dir.join("services/physics.json"));
    assert_eq!(report["commands_received"], ticks, "{report}");
    let summary = json(&run_dir.join("summary.json"));
    assert!(leftover_resources(&summary).is_empty());
    centroid(&report["final_state"])[2]
}

#[test]
fn a_python_node_that_publishes_the_preference_takes_the_learners_place() {
    // Flocking flies whatever Ĥ the node publishes: height 0.8 of 0..30 m, where the fixed
    // preference of the file would fly at 10 m.
    let dir = temp_dir("known");
    std::fs::copy(
        repo().join("examples/python/known_preference.py"),
        dir.join("known_preference.py"),
    )
    .unwrap();
    let text = "name = \"known\"\nseed = 3\n[run]\nticks = 400\n[scenario]\nsite = { open = true }\n\
                waypoints = [[300.0, 300.0, 10.0]]\n[preference]\nfixed = [3.5, 10.0, 5.0, 1.5]\n\
                [services.physics]\n[services.flocking]\ndepends_on = [\"physics\", \"known\"]\n\
                [services.known]\ncommand = [\"{python}\", \"known_preference.py\", \"--h\", \"0.5\", \"0.8\", \"0.4\", \"0.5\"]\n\
                inputs = [\"state\"]\noutputs = [\"preference\"]\ndepends_on = [\"physics\"]\n";
    let height = flown_height(&write_launch(&dir, "launch.toml", text), 400);
    assert!(
        (height - 24.0).abs() < 3.0,
        "mean height {height:.2} m, not the node's 24 m"
    );
}

#[test]
fn mpl_simulate_refuses_a_launch_file_with_a_node_of_its_own() {
    let out = mpl()
        .arg("simulate")
        .arg(seeker_launch(""))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("services.seeker is a user's own node, which runs only under mpl launch"),
        "{stderr}"
    );
}
