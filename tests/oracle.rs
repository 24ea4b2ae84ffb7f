//! The simulated supervisor through the pipeline and the `mpl users` commands.

mod common;

use common::*;

const USERS: &str = r#"
[[user]]
id = "volunteer-07"
type = "reserved"
a = -0.72
c = 0.35
b = [0.01, -0.02, 0.0, 0.03]

[[user]]
id = "volunteer-08"
type = "medium"
a = 0.0
c = 0.0
b = [0.0, 0.0, 0.0, 0.0]
"#;

fn launch_with_users(dir: &std::path::Path, oracle: &str) -> std::path::PathBuf {
    std::fs::write(dir.join("volunteers.toml"), USERS).unwrap();
    let base = std::fs::read_to_string(default_launch()).unwrap();
    let start = base.find("[oracle]").unwrap();
    let end = base.find("[services.physics]").unwrap();
    let text = format!("{}[oracle]\n{oracle}\n\n{}", &base[..start], &base[end..]);
    write_launch(dir, "launch.toml", &text)
}

#[test]
fn the_oracle_judges_every_period_and_matches_the_in_process_run() {
    let dir = temp_dir("oracle-run");
    let file = launch_with_users(&dir, "users = \"volunteers.toml\"\nuser = \"volunteer-08\"");
    let run_dir = dir.join("run");
    let out = launch(&file, &run_dir, &["--ticks", "1000"]);
    assert_exit(&out, 0);
    let report = json(&run_dir.join("services").join("oracle.json"));
    assert_eq!(report["user"]["id"], "volunteer-08");
    assert_eq!(report["user"]["type"], "medium");
    // 1000 ticks and the final state: 1001 states, one period per 20.
    assert_eq!(report["ticks"], 1001);
    assert_eq!(report["periods"], 50);
    let log = report["intervention_log"].as_array().unwrap();
    let total: u64 = log.iter().map(|i| i["duration"].as_u64().unwrap()).sum();
    assert_eq!(total, report["instruction_steps"].as_u64().unwrap());
    assert_eq!(log.len() as u64, report["interventions"].as_u64().unwrap());

    let sim = simulate(&file, &["--set", "run.ticks=1000"]);
    assert_eq!(
        sim["oracle"]["intervention_log"],
        report["intervention_log"]
    );
    assert_eq!(
        sim["oracle"]["qualified_periods"],
        report["qualified_periods"]
    );
    let summary = json(&run_dir.join("summary.json"));
    assert_eq!(
        summary["services"]["oracle"]["report"]["interventions"],
        report["interventions"]
    );
    assert_eq!(summary["interventions"]["count"], report["interventions"]);
    assert_eq!(summary["interventions"]["user"], "volunteer-08");
    assert_eq!(summary["interventions"]["log"], report["intervention_log"]);
}

#[test]
fn an_aggressive_user_keeps_correcting_a_fixed_reserved_preference() {
    // Without a learner nobody adapts: the fixed preference is far from an aggressive user's,
    // so the supervisor intervenes in (nearly) every period.
    let dir = temp_dir("oracle-aggr");
    let mut text = std::fs::read_to_string(default_launch()).unwrap();
    text = text.replace(
        "fixed = [3.5, 10.0, 5.0, 1.5]",
        "fixed = [4.5, 3.0, 3.5, 2.5]",
    );
    let file = write_launch(&dir, "launch.toml", &text);
    let out = launch(&file, &dir.join("run"), &["--ticks", "600"]);
    assert_exit(&out, 0);
    let report = json(&dir.join("run").join("services").join("oracle.json"));
    assert_eq!(
        report["user"]["type"], "aggressive",
        "test user 0 of seed 0"
    );
    let steps = report["instruction_steps"].as_u64().unwrap();
    assert!(steps >= 25, "{steps} of 30 periods had instructions");
    let log = report["intervention_log"].as_array().unwrap();
    // Aggressive: more speed (+1) and closer spacing (-1 on inner distance) were asked for.
    let first = &log[0]["instructions"];
    assert!(
        first[2].as_u64().unwrap() > 0,
        "speed instructions: {first}"
    );
}

#[test]
fn a_bad_or_missing_user_is_refused_before_anything_starts() {
    let dir = temp_dir("oracle-bad");
    let file = launch_with_users(&dir, "users = \"volunteers.toml\"\nuser = \"volunteer-99\"");
    let err = refused(&file, &dir);
    assert!(
        err.contains("oracle.user")
            && err.contains("no user \"volunteer-99\"")
            && err.contains("volunteer-07"),
        "{err}"
    );

    // launch_with_users writes the good file; then the user file breaks.
    let file = launch_with_users(&dir, "users = \"volunteers.toml\"\nuser = \"volunteer-07\"");
    std::fs::write(
        dir.join("volunteers.toml"),
        USERS.replace("a = 0.0", "a = 7.0"),
    )
    .unwrap();
    let err = refused(&file, &dir);
    assert!(
        err.contains("volunteers.toml:12:")
            && err.contains("\"volunteer-08\" (entry 2)")
            && err.contains("a = 7 is out of range"),
        "{err}"
    );

    let file = launch_with_users(&dir, "user = \"volunteer-07\"\nsample = { seed = 1 }");
    assert!(refused(&file, &dir).contains("not both"));
}

/// Launches `file` expecting exit code 2 and no run directory; returns the message.
fn refused(file: &std::path::Path, dir: &std::path::Path) -> String {
    let out = mpl()
        .arg("launch")
        .arg(file)
        .arg("--run-dir")
        .arg(dir.join("run"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        !dir.join("run").exists(),
        "a refused launch must not leave a run directory"
    );
    err
}

#[test]
fn users_sample_and_check() {
    let dir = temp_dir("users-cli");
    let file = dir.join("users.toml");
    let out = mpl()
        .args(["users", "sample", "--seed", "4", "--count", "30", "--out"])
        .arg(&file)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let check = mpl().args(["users", "check"]).arg(&file).output().unwrap();
    assert_eq!(check.status.code(), Some(0));
    let text = String::from_utf8_lossy(&check.stdout);
    assert!(text.contains("30 users"), "{text}");
    for t in ["aggressive", "medium", "reserved"] {
        assert!(
            text.lines()
                .any(|l| l.starts_with(t) && l.contains("users")),
            "{t}: {text}"
        );
    }
    // The same seed gives the same file.
    let again = dir.join("again.toml");
    mpl()
        .args(["users", "sample", "--seed", "4", "--count", "30", "--out"])
        .arg(&again)
        .output()
        .unwrap();
    assert_eq!(
        std::fs::read(&file).unwrap(),
        std::fs::read(&again).unwrap()
    );

    std::fs::write(&file, USERS.replace("volunteer-08", "volunteer-07")).unwrap();
    let bad = mpl().args(["users", "check"]).arg(&file).output().unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("duplicate"));
    let bad = mpl()
        .args(["users", "sample", "--count", "3", "--split", "dev", "--out"])
        .arg(&file)
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("allowed: train, val, test"));

    std::fs::write(&file, USERS.replacen("\"reserved\"", "\"reckless\"", 1)).unwrap();
    let bad = mpl().args(["users", "check"]).arg(&file).output().unwrap();
    assert_eq!(bad.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&bad.stderr);
    assert!(
        stderr.contains("users.toml:")
            && stderr.contains("field `type`: unknown variant `reckless`")
            && stderr.contains("`aggressive`, `medium`, `reserved`"),
        "{stderr}"
    );
    let bad = mpl()
        .args(["users", "check", "/dev/zero"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&bad.stderr);
    assert!(
        stderr.contains("/dev/zero") && stderr.contains("allowed at most"),
        "{stderr}"
    );
}

#[test]
fn users_check_of_many_users_into_a_closed_pipe_ends_quietly() {
    let dir = temp_dir("users-pipe");
    let file = dir.join("users.toml");
    let out = mpl()
        .args(["users", "sample", "--count", "20000", "--out"])
        .arg(&file)
        .output()
        .unwrap();
    assert_exit(&out, 0);
    let check = mpl().args(["users", "check"]).arg(&file).output().unwrap();
    assert_exit(&check, 0);
    assert!(String::from_utf8_lossy(&check.stdout).contains("20000 users"));
    assert_ends_quietly_on_a_closed_pipe(mpl().args(["users", "check"]).arg(&file));
}

#[test]
fn one_running_pipeline_serves_users_one_after_another() {
    let dir = temp_dir("oracle-episodes");
    let file = launch_with_users(&dir, "users = \"volunteers.toml\"\nuser = \"volunteer-08\"");
    let run_dir = dir.join("run");
    let mut bg = Background::start(
        &file,
        &run_dir,
        &[
            "--mode",
            "realtime",
            "--ticks",
            "100000",
            "--set",
            "run.speed=4.0",
        ],
    );
    assert!(
        bg.wait_for_line("episode started", std::time::Duration::from_secs(30)),
        "{:?}",
        bg.seen
    );
    let run_id = bg
        .seen
        .iter()
        .find_map(|l| l.strip_prefix("[mpl] run "))
        .and_then(|l| l.split_whitespace().next())
        .unwrap()
        .to_string();
    std::thread::sleep(std::time::Duration::from_millis(1500));
    {
        let spec = mpl_runtime::RunSpec::new(&run_id, mpl_runtime::Wakeup::Event).unwrap();
        let rt = mpl_runtime::Runtime::observer(&spec, "test-episodes").unwrap();
        let mut episodes = rt
            .publisher::<mpl_schema::Episode>(mpl_schema::Topic::Episode)
            .unwrap();
        episodes
            .publish(0, 0, |e| {
                e.kind = mpl_schema::EpisodeKind::Start as u32;
                e.method = 0;
                e.user_index = 0;
                e.seed = 1;
                mpl_schema::write_id(&mut e.user_id, "volunteer-07");
            })
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(1500));
    }
    bg.signal(libc::SIGINT);
    assert_eq!(
        bg.wait_exit(std::time::Duration::from_secs(10)).0,
        Some(130)
    );
    let report = json(&run_dir.join("services").join("oracle.json"));
    let episodes = report["episodes"].as_array().unwrap();
    assert_eq!(episodes.len(), 2, "{report}");
    assert_eq!(episodes[0]["user"]["id"], "volunteer-08");
    assert_eq!(episodes[1]["user"]["id"], "volunteer-07");
    assert_eq!(
        report["user"]["id"], "volunteer-07",
        "the current episode is the second user's"
    );
    assert!(
        episodes[0]["periods"].as_u64().unwrap() >= 3,
        "{}",
        episodes[0]
    );
    assert!(
        episodes[1]["periods"].as_u64().unwrap() >= 3,
        "{}",
        episodes[1]
    );
}
