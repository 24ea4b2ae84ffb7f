//! `mpl eval`: the in-process run equals the multi-process one (the pipeline adds no behaviour
//! of its own), bad input is refused before anything runs, the report has its parts.

mod common;

use common::*;
use std::path::Path;

/// A small eval: 3 users (one per type), 3 methods (the paper's maml, issue 24's Meta-SGD on
/// online-protocol tasks with the per-situation buffer, pooled), 400-tick missions, small
/// models trained into `models` (shared by the runs of a test).
fn eval(out: &Path, models: &Path, extra: &[&str]) -> std::process::Output {
    eval_methods("maml,metasgd-online-sit,pooled", out, models, extra)
}

/// [`eval`] with other methods.
fn eval_methods(methods: &str, out: &Path, models: &Path, extra: &[&str]) -> std::process::Output {
    mpl()
        .current_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join(".."))
        .args(["eval", "--test-users", "3", "--methods", methods])
        .args(["--ticks", "400"])
        .args(["--train-steps", "300", "--train-users", "500", "--models"])
        .arg(models)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

#[test]
fn in_process_and_multi_process_runs_write_the_same_results() {
    let dir = temp_dir("eval-same");
    let models = dir.join("models");
    let inproc = eval(&dir.join("inproc"), &models, &["--inproc", "--no-figures"]);
    assert_exit(&inproc, 0);
    let piped = eval(&dir.join("pipeline"), &models, &[]);
    assert_exit(&piped, 0);
    let a = std::fs::read_to_string(dir.join("inproc").join("results.json")).unwrap();
    let b = std::fs::read_to_string(dir.join("pipeline").join("results.json")).unwrap();
    assert!(
        a == b,
        "results.json differ:\n--- inproc\n{a}\n--- pipeline\n{b}"
    );

    let r = json(&dir.join("pipeline").join("results.json"));
    for m in ["maml", "metasgd-online-sit", "pooled"] {
        for g in ["all", "aggressive", "medium", "reserved"] {
            let x = &r["online"][m][g];
            let by_cause: u64 = [
                "cold_start",
                "situation_change",
                "realisation",
                "within_situation",
            ]
            .iter()
            .map(|c| x["causes"][c]["total"].as_u64().unwrap())
            .sum();
            let interventions =
                x["interventions_mean"].as_f64().unwrap_or(0.0) * x["users"].as_f64().unwrap();
            assert!(
                (by_cause as f64 - interventions).abs() < 1e-9,
                "online.{m}.{g}: every intervention has one cause: {x}"
            );
            if m != "pooled" {
                let d = &r["paired_to_pooled"][m][g]["interventions"];
                assert_eq!(d["pairs"], x["users"], "{d}");
            }
            for k in [
                "users",
                "interventions_mean",
                "interventions_sd",
                "duration_mean",
                "duration_sd",
                "instruction_steps_mean",
                "collisions",
                "mission_time_mean",
            ] {
                assert!(x.get(k).is_some(), "online.{m}.{g}.{k} missing: {x}");
            }
        }
        assert_eq!(r["online"][m]["all"]["users"], 3);
        assert_eq!(r["online"][m]["aggressive"]["users"], 1);
    }
    let missions = r["missions"].as_array().unwrap();
    assert_eq!(missions.len(), 9);
    // 400 ticks and the final state: 20 judged periods per mission.
    assert!(missions.iter().all(|m| m["periods"] == 20), "{missions:?}");
    assert!(r["offline"]["rows"].as_array().unwrap().len() >= 4);
    // One launch per method, every user served by it one after another.
    let oracle = json(
        &dir.join("pipeline")
            .join("runs")
            .join("maml-site0")
            .join("services")
            .join("oracle.json"),
    );
    assert_eq!(oracle["episodes"].as_array().unwrap().len(), 3);

    let report = std::fs::read_to_string(dir.join("pipeline").join("report.md")).unwrap();
    for part in [
        "loss after k updates",
        "| maml | aggressive |",
        "Ratio to the pooled baseline",
        "Interventions by cause",
        "Paired by user: method − pooled",
        "| metasgd-online-sit | reserved |",
        "12.6 ± 3.7",
        "21.9 ± 17",
        "metaloss.png",
        "trace.png",
    ] {
        assert!(report.contains(part), "report.md lacks {part:?}:\n{report}");
    }
    for png in ["metaloss.png", "interventions.png", "trace.png"] {
        let bytes = std::fs::read(dir.join("pipeline").join(png)).unwrap();
        assert!(bytes.starts_with(b"\x89PNG"), "{png} is not a PNG");
    }
}

#[test]
fn bad_input_is_refused_before_anything_runs() {
    let dir = temp_dir("eval-bad");
    let users = dir.join("volunteers.toml");
    std::fs::write(
        &users,
        "[[user]]\nid = \"v1\"\ntype = \"reserved\"\na = -0.7\nc = 0.3\nb = [0.0, 0.0, 0.0, 0.0]\n\n\
         [[user]]\nid = \"v2\"\ntype = \"timid\"\na = 0.0\nc = 0.0\nb = [0.0, 0.0, 0.0, 0.0]\n",
    )
    .unwrap();
    let out = dir.join("out");
    let models = dir.join("models");
    let run = mpl()
        .current_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join(".."))
        .args(["eval", "--users"])
        .arg(&users)
        .arg("--models")
        .arg(&models)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_exit(&run, 2);
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(
        err.contains("volunteers.toml:") && err.contains("entry 2") && err.contains("timid"),
        "{err}"
    );
    assert!(
        !out.exists() && !models.exists(),
        "nothing may run before the check"
    );

    let run = eval_methods("maml,bayes", &out, &models, &[]);
    assert_exit(&run, 2);
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(
        err.contains("\"bayes\"")
            && err.contains("allowed: maml, fomaml, reptile, pooled, pooled-tuned, scratch"),
        "{err}"
    );
    let run = eval(&out, &models, &["--sites", "4"]);
    assert_exit(&run, 2);
    assert!(String::from_utf8_lossy(&run.stderr).contains("--sites 4 is out of range"));
    assert!(!out.exists() && !models.exists());
}
