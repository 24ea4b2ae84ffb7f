//! The learner: `mpl train` and `mpl golden`, and the learner service in the pipeline, where
//! it must cut the supervisor's instructions against the fixed-preference baseline.

mod common;

use common::*;

fn train(
    dir: &std::path::Path,
    algo: &str,
    seed: u64,
    steps: &str,
) -> (std::path::PathBuf, serde_json::Value) {
    let out = dir.join(format!("{algo}-{seed}.safetensors"));
    let o = mpl()
        .args([
            "train",
            "--algo",
            algo,
            "--users",
            "300",
            "--steps",
            steps,
            "--seed",
            &seed.to_string(),
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    (out, serde_json::from_slice(&o.stdout).unwrap())
}

#[test]
fn training_reduces_the_validation_loss_and_is_deterministic() {
    let dir = temp_dir("train");
    let (a, ra) = train(&dir, "maml", 3, "400");
    let (b, _) = train(&dir, "maml", 3, "400");
    assert_eq!(
        std::fs::read(&a).unwrap(),
        std::fs::read(&b).unwrap(),
        "same seed, same weights"
    );
    let (_, untrained) = train(&dir, "scratch", 3, "400");
    let t = &ra["test_loss_after_steps"];
    let (l0, l2) = (t["0"].as_f64().unwrap(), t["2"].as_f64().unwrap());
    assert!(l2 < l0, "adaptation helps: {t}");
    let val = ra["val_l2"].as_f64().unwrap();
    let val_scratch = untrained["val_l2"].as_f64().unwrap();
    assert!(
        val < 0.5 * val_scratch,
        "meta-training lowers the validation loss after 2 steps: {val} vs untrained {val_scratch}"
    );
    let (c, _) = train(&dir, "maml", 4, "400");
    assert_ne!(std::fs::read(&a).unwrap(), std::fs::read(&c).unwrap());
}

#[test]
fn golden_command_prints_the_peer_fields() {
    let o = mpl().arg("golden").output().unwrap();
    assert!(o.status.success());
    let g: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let peer: serde_json::Value = serde_json::from_str(include_str!(
        "../services/learner/tests/fixtures/jax_golden.json"
    ))
    .unwrap();
    for key in [
        "support_loss",
        "meta_grad_2nd_norm",
        "hvp_ones_over_10_norm",
        "reptile_k5_grad_norm",
    ] {
        let (a, b) = (g[key].as_f64().unwrap(), peer[key].as_f64().unwrap());
        assert!((a - b).abs() <= 1e-9 * b.abs(), "{key}: {a} vs {b}");
    }
    assert_eq!(
        g["instructions_with_ys_as_H"],
        peer["instructions_with_ys_as_H"]
    );
}

#[test]
fn the_learner_cuts_instructions_and_the_pipeline_equals_the_in_process_run() {
    let dir = temp_dir("learner-run");
    let model = dir.join("models").join("maml.safetensors");
    let file = write_launch(
        &dir,
        "launch.toml",
        &std::fs::read_to_string(repo_launch()).unwrap(),
    );
    let sets = [
        "--set",
        "learner.train_steps=1500",
        "--set",
        "learner.train_users=1500",
    ];
    // First use trains the missing model.
    let out = launch(
        &file,
        &dir.join("run"),
        &[&sets[..], &["--ticks", "1200"]].concat(),
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{err}");
    assert!(err.contains("training maml") && model.exists(), "{err}");
    let with = json(&dir.join("run").join("summary.json"));
    assert!(
        with["services"]["learner"]["report"]["instructions_used"]
            .as_u64()
            .unwrap()
            > 0
    );

    // The same user with the fixed preference and no learner.
    let baseline = launch(&default_launch(), &dir.join("base"), &["--ticks", "1200"]);
    assert_eq!(baseline.status.code(), Some(0));
    let without = json(&dir.join("base").join("summary.json"));
    assert_eq!(
        with["interventions"]["user"],
        without["interventions"]["user"]
    );
    let (w, wo) = (
        with["interventions"]["instruction_steps"].as_u64().unwrap(),
        without["interventions"]["instruction_steps"]
            .as_u64()
            .unwrap(),
    );
    assert!(
        w * 3 < wo,
        "instruction steps with the learner {w}, with the fixed preference {wo}"
    );

    let sim = simulate(
        &file,
        &[&sets[..], &["--set", "run.ticks=1200"][..]].concat(),
    );
    assert_eq!(
        sim["oracle"]["intervention_log"],
        with["interventions"]["log"]
    );
    assert_eq!(
        sim["final_state"],
        json(&dir.join("run").join("services").join("physics.json"))["final_state"]
    );

    // A model file of another architecture is refused before anything starts.
    std::fs::write(&model, b"garbage").unwrap();
    let out = launch(&file, &dir.join("bad"), &sets);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("maml.safetensors") && err.contains("not a valid model file"),
        "{err}"
    );
}

#[test]
fn offline_evaluation_accepts_a_user_file() {
    let dir = temp_dir("eval-users");
    let users = dir.join("users.toml");
    let o = mpl()
        .args(["users", "sample", "--seed", "9", "--count", "4", "--out"])
        .arg(&users)
        .output()
        .unwrap();
    assert!(o.status.success());
    let models = dir.join("models");
    let run = |file: &std::path::Path| {
        mpl()
            .args([
                "eval",
                "offline",
                "--methods",
                "maml,pooled-tuned",
                "--users",
                "200",
                "--steps",
                "300",
                "--models",
            ])
            .arg(&models)
            .arg("--user-file")
            .arg(file)
            .output()
            .unwrap()
    };
    let o = run(&users);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows: Vec<serde_json::Value> = String::from_utf8_lossy(&o.stdout)
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    // 2 methods x (iid, single) x (labels, instr), each with the peer's fields.
    assert_eq!(rows.len(), 8);
    assert!(rows.iter().all(|r| r["event"] == "eval"
        && r["loss_after_steps"]["2"].is_number()
        && r["sd_over_users"]["2"].is_number()));
    assert!(
        models.join("maml.safetensors").exists() && models.join("pooled.safetensors").exists(),
        "missing models are trained and kept"
    );
    // pooled-tuned: the pooled model at the α the validation users preferred.
    let tuned: Vec<&serde_json::Value> = rows
        .iter()
        .filter(|r| r["method"] == "pooled-tuned")
        .collect();
    assert_eq!(tuned.len(), 4);
    let alpha = tuned[0]["alpha"].as_f64().unwrap();
    assert!(
        [0.1, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0].contains(&alpha),
        "{alpha}"
    );
    std::fs::write(
        &users,
        "[[user]]\nid = \"x\"\ntype = \"grumpy\"\na = 0.0\nc = 0.0\nb = [0.0, 0.0, 0.0, 0.0]\n",
    )
    .unwrap();
    let o = run(&users);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("unknown variant `grumpy`"));
}

#[test]
fn f32_training_follows_f64_training() {
    let dir = temp_dir("train-f32");
    let run = |precision: &str| -> serde_json::Value {
        let o = mpl()
            .args([
                "train",
                "--algo",
                "maml",
                "--users",
                "300",
                "--steps",
                "300",
                "--precision",
                precision,
                "--out",
            ])
            .arg(dir.join(format!("{precision}.safetensors")))
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let (a, b) = (run("f64"), run("f32"));
    let (va, vb) = (a["val_l2"].as_f64().unwrap(), b["val_l2"].as_f64().unwrap());
    assert!(
        (va - vb).abs() < 1e-3 * va,
        "validation loss f64 {va} vs f32 {vb}"
    );
    let bad = mpl()
        .args([
            "train",
            "--precision",
            "f16",
            "--users",
            "10",
            "--steps",
            "1",
            "--out",
        ])
        .arg(dir.join("x"))
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("allowed: f64, f32"));
}

/// A learner killed mid-run (SIGKILL, restart on failure) resumes its user from the checkpoint
/// it wrote after its last update instead of starting over, and the run completes. (Not bit
/// for bit the undisturbed run: instructions published while it was down are not replayed.)
#[test]
fn a_killed_learner_resumes_its_user_and_the_run_is_unchanged() {
    let dir = temp_dir("learner-resume");
    let (model, _) = train(&dir, "maml", 0, "300");
    let model_set = format!("learner.model={:?}", model.display().to_string());
    let args = ["--ticks", "1500", "--set", &model_set];
    let reference = launch(&repo_launch(), &dir.join("ref"), &args);
    assert!(reference.status.success());
    let reference = json(&dir.join("ref").join("summary.json"));

    let run_dir = dir.join("killed");
    let mut bg = Background::start(&repo_launch(), &run_dir, &args);
    let checkpoint = run_dir.join("services").join("learner-checkpoint.json");
    let needle = format!("service learner --run-dir {}", run_dir.display());
    let mut killed = false;
    for _ in 0..2000 {
        if checkpoint.exists() {
            if let Some(pid) = processes_mentioning(&needle).first() {
                unsafe { libc::kill(*pid as i32, libc::SIGKILL) };
                killed = true;
                break;
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    assert!(killed, "the learner wrote no checkpoint: {:?}", bg.seen);
    let (code, _) = bg.wait_exit(std::time::Duration::from_secs(60));
    assert_eq!(code, Some(0), "{:?}", bg.seen);
    let summary = json(&run_dir.join("summary.json"));
    let learner = &summary["services"]["learner"];
    assert_eq!(learner["restarts"], 1, "{learner}");
    let resumed = learner["report"]["resumed_at_update"].as_u64().unwrap_or(0);
    assert!(resumed >= 1, "{learner}");
    // It went on from there: the count of the user's updates never went back to 0.
    assert!(
        learner["report"]["updates_current_user"].as_u64().unwrap() >= resumed,
        "{learner}"
    );
    assert_eq!(summary["ticks"], reference["ticks"]);
    assert_eq!(
        summary["interventions"]["user"],
        reference["interventions"]["user"]
    );
    // A new run in a reused directory starts its user afresh: the checkpoint of the killed
    // run's learner is not resumed, and the run equals the reference.
    let again = launch(&repo_launch(), &run_dir, &args);
    assert!(again.status.success());
    let again = json(&run_dir.join("summary.json"));
    let learner = &again["services"]["learner"];
    assert!(
        learner["report"]["resumed_at_update"].is_null(),
        "{learner}"
    );
    assert_eq!(again["interventions"], reference["interventions"]);
}

/// `--states flights`: users sampled over a bank of states recorded from simulated flights
/// over generated sites; an unknown source is refused with the allowed ones.
#[test]
fn training_over_recorded_flights() {
    let dir = temp_dir("flights");
    let out = dir.join("m.safetensors");
    let o = mpl()
        .args([
            "train",
            "--users",
            "300",
            "--states",
            "flights",
            "--flights",
            "2",
        ])
        .args(["--steps", "300", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("recorded 480 states from 2 flights"), "{err}");
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(
        v["data"].as_str().unwrap().contains("recorded flights"),
        "{v}"
    );
    let after = v["test_loss_after_steps"]["2"].as_f64().unwrap();
    assert!(after.is_finite() && after < v["test_loss_after_steps"]["0"].as_f64().unwrap());
    assert!(out.exists());

    let bad = mpl()
        .args(["train", "--users", "30", "--states", "bogus", "--out"])
        .arg(dir.join("x.safetensors"))
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("allowed: synth, flights"));
}
