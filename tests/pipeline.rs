//! The whole pipeline (physics + flocking as separate processes) in lockstep: completes,
//! is deterministic, equals the in-process run of the same libraries, and two runs side by
//! side do not interfere.

mod common;

use common::*;

fn final_state(run_dir: &std::path::Path) -> serde_json::Value {
    json(&run_dir.join("services").join("physics.json"))["final_state"].clone()
}

fn run_ok(tag: &str, args: &[&str]) -> (std::path::PathBuf, serde_json::Value) {
    let dir = temp_dir(tag);
    let run_dir = dir.join("run");
    let out = launch(&default_launch(), &run_dir, args);
    assert_eq!(
        out.status.code(),
        Some(0),
        "launch failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary = json(&run_dir.join("summary.json"));
    assert_eq!(summary["success"], true);
    assert!(
        leftover_resources(&summary).is_empty(),
        "leftover iceoryx2 resources: {:?}",
        leftover_resources(&summary)
    );
    (run_dir, summary)
}

#[test]
fn lockstep_2000_ticks_is_bit_identical_across_runs_and_matches_in_process() {
    let (a, sa) = run_ok("det-a", &["--ticks", "2000"]);
    let (b, _) = run_ok("det-b", &["--ticks", "2000"]);
    assert_eq!(sa["ticks"], 2000);
    assert_eq!(
        sa["services"]["physics"]["report"]["commands_received"],
        2000
    );
    // The rate counts the flight only: from physics' first state, after every service's
    // start-up, so within its wall time.
    let flying = sa["physics_flying_s"].as_f64().unwrap();
    let wall = sa["physics_wall_s"].as_f64().unwrap();
    assert!(
        flying > 0.0 && flying < wall,
        "flying {flying} s, wall {wall} s"
    );
    let rate = sa["ticks_per_s"].as_f64().unwrap();
    assert!(
        (rate - 2000.0 / flying).abs() < 1e-6 * rate,
        "ticks_per_s {rate}"
    );
    let fa = final_state(&a);
    assert_eq!(fa.as_array().unwrap().len(), 5);
    assert_eq!(fa, final_state(&b), "same seed, same final state");

    // The robots really flew: far from the start area.
    let x = fa[0]["pos"][0].as_f64().unwrap();
    assert!(x > 100.0, "robot 0 ended at x = {x}");

    let sim = simulate(&default_launch(), &["--set", "run.ticks=2000"]);
    assert_eq!(
        sim["final_state"], fa,
        "multi-process must equal in-process bit for bit"
    );
    let oracle = json(&a.join("services").join("oracle.json"));
    assert_eq!(
        sim["oracle"]["intervention_log"], oracle["intervention_log"],
        "the supervisor too"
    );
    assert_eq!(
        oracle["intervention_log"],
        json(&b.join("services").join("oracle.json"))["intervention_log"]
    );

    let (c, _) = run_ok("det-c", &["--ticks", "2000", "--set", "seed=8"]);
    assert_ne!(final_state(&c), fa, "another seed gives another trajectory");
}

#[test]
fn busy_polling_gives_the_same_result_as_event_wakeup() {
    let (a, _) = run_ok("wake-event", &["--ticks", "500"]);
    let (b, sb) = run_ok(
        "wake-busy",
        &["--ticks", "500", "--set", "run.wakeup=busy-poll"],
    );
    assert_eq!(sb["wakeup"], "busy-poll");
    assert_eq!(final_state(&a), final_state(&b));
}

#[test]
fn two_runs_started_together_do_not_interfere() {
    let dir = temp_dir("parallel");
    let runs: Vec<_> = (0..2)
        .map(|i| {
            let run_dir = dir.join(format!("run{i}"));
            let seed = format!("seed={}", 100 + i);
            let h = std::thread::spawn({
                let run_dir = run_dir.clone();
                move || {
                    launch(
                        &default_launch(),
                        &run_dir,
                        &["--ticks", "1500", "--set", &seed],
                    )
                }
            });
            (run_dir, h)
        })
        .collect();
    for (i, (run_dir, h)) in runs.into_iter().enumerate() {
        let out = h.join().unwrap();
        assert_exit(&out, 0);
        let seed = format!("seed={}", 100 + i);
        let sim = simulate(
            &default_launch(),
            &["--set", "run.ticks=1500", "--set", &seed],
        );
        assert_eq!(
            final_state(&run_dir),
            sim["final_state"],
            "run {i} was disturbed by the other run"
        );
    }
}

#[test]
fn a_run_of_physics_alone_completes_and_hovers() {
    let dir = temp_dir("alone");
    let file = write_launch(
        &dir,
        "alone.toml",
        "name = \"alone\"\n[run]\nticks = 300\n[physics]\npreset = \"airsim\"\n[services.physics]\n",
    );
    let out = launch(&file, &dir.join("run"), &[]);
    assert_exit(&out, 0);
    let report = json(&dir.join("run").join("services").join("physics.json"));
    assert_eq!(report["ticks"], 300);
    assert_eq!(report["commands_received"], 0);
    // Told nothing, point masses hover: only the outer noise moves them, by centimetres.
    for r in report["final_state"].as_array().unwrap() {
        assert!(
            (r["pos"][2].as_f64().unwrap() - 10.0).abs() < 1e-9,
            "height is held"
        );
    }
}

/// `physics.model = "quadrotor"`: rigid-body vehicles with real gravity fly the same mission
/// through the pipeline, bit for bit as in process, and not as the point masses fly it.
#[test]
fn the_quadrotor_model_flies_the_mission_and_matches_in_process() {
    let quad = ["--ticks", "600", "--set", "physics.model=\"quadrotor\""];
    let (q, summary) = run_ok("quadrotor", &quad);
    assert_eq!(summary["ticks"], 600);
    let fq = final_state(&q);
    let sim = simulate(
        &default_launch(),
        &[
            "--set",
            "run.ticks=600",
            "--set",
            "physics.model=\"quadrotor\"",
        ],
    );
    assert_eq!(sim["final_state"], fq, "multi-process equals in-process");
    let (p, _) = run_ok("point-mass", &["--ticks", "600"]);
    assert_ne!(final_state(&p), fq, "another agent model, another flight");
    // It flew (left the start area) and stayed airborne.
    for r in fq.as_array().unwrap() {
        assert!(r["pos"][2].as_f64().unwrap() > 0.5, "{r}");
    }
    assert_eq!(summary["mission"]["collisions"]["robot_ground"], 0);

    // A step that is not a whole number of quadrotor steps is refused up front.
    let bad = launch(
        &default_launch(),
        &temp_dir("quad-bad").join("run"),
        &[
            "--set",
            "physics.model=\"quadrotor\"",
            "--set",
            "run.tick_s=0.0505",
        ],
    );
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("run.tick_s"));
}
