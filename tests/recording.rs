//! Recording and replay: the MCAP recorder's file read by a third-party reader (the `mcap`
//! Python package), `mpl replay` reproducing a lockstep run, the rerun logger's `.rrd`
//! verified and read back by rerun's own reader, a logger killed mid-run, and an unwritable
//! recording.
//!
//! The Python checks need `MPL_RECORDING_PYTHON`: an interpreter with `mcap` and the logger's
//! requirements (tools/test makes one); without it these tests fail and say so.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use common::*;

#[path = "recording/logger.rs"]
mod logger;

/// The tests' default launch file (no learner, no observers) with the repository's
/// recorder and, when asked, its logger (`restart = "on-failure"`, as `launch.toml` lists them).
fn launch_with(logger: bool) -> PathBuf {
    let mut text = std::fs::read_to_string(default_launch()).unwrap();
    text.push_str("\n[services.recorder]\nrestart = \"on-failure\"\nmax_restarts = 3\n");
    if logger {
        text.push_str("\n[services.logger]\nrestart = \"on-failure\"\nmax_restarts = 3\n");
    }
    write_launch(&temp_dir("rec-launch"), "launch.toml", &text)
}

fn run(file: &Path, tag: &str, args: &[&str]) -> (PathBuf, serde_json::Value) {
    let run_dir = temp_dir(tag).join("run");
    let out = launch(file, &run_dir, args);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{tag}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary = json(&run_dir.join("summary.json"));
    (run_dir, summary)
}

const MCAP_COUNTS: &str = r#"
import json, sys
from mcap.reader import make_reader
with open(sys.argv[1], "rb") as f:
    r = make_reader(f)
    counts, schemas = {}, {}
    for schema, channel, message in r.iter_messages():
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
        schemas[channel.topic] = [schema.name, schema.encoding, channel.message_encoding,
                                  channel.metadata.get("mpl.schema"), len(message.data)]
    stats = r.get_summary().statistics.channel_message_counts
print(json.dumps({"counts": counts, "schemas": schemas, "stats": sum(stats.values())}))
"#;

#[test]
fn the_mcap_of_a_short_run_is_read_by_the_mcap_package_with_every_message_counted() {
    let (run_dir, summary) = run(&launch_with(false), "mcap", &["--ticks", "300"]);
    let rec = &summary["services"]["recorder"]["report"];
    assert_eq!(rec["finalised"], true, "{rec}");
    let got = py(
        MCAP_COUNTS,
        &[run_dir.join("recording.mcap").to_str().unwrap()],
    );
    let physics = &summary["services"]["physics"]["report"];
    // Published per topic, from the publishers' own reports.
    let states = 301 + physics["states_resent"].as_u64().unwrap();
    let commands = physics["commands_received"].as_u64().unwrap();
    for (topic, published) in [("state", states), ("command", commands)] {
        let t = &rec["topics"][topic];
        let written = got["counts"][topic].as_u64().unwrap_or(0);
        assert_eq!(
            written,
            t["written"].as_u64().unwrap(),
            "{topic}: file vs report"
        );
        // The recorder never slows the pipeline: what it could not take it counts.
        assert!(
            written + t["lost"].as_u64().unwrap() >= published,
            "{topic}: {written} written + {} lost < {published} published",
            t["lost"]
        );
        assert!(written > 0, "{topic}: nothing recorded");
    }
    assert_eq!(got["counts"]["episode"], 1);
    let s = &got["schemas"]["state"];
    assert_eq!(s[0], "mpl::State");
    assert_eq!(s[1], "mpl-layout");
    assert_eq!(s[2], "mpl-repr-c-trimmed");
    assert_eq!(s[3], summary["schema_hash"]);
    let total: u64 = got["counts"]
        .as_object()
        .unwrap()
        .values()
        .map(|v| v.as_u64().unwrap())
        .sum();
    assert_eq!(got["stats"].as_u64().unwrap(), total, "summary statistics");
}

/// A run whose recording lost no message, paced (real time at 2x: a 25 ms period) so that the
/// recorder, which never slows the pipeline, keeps up even on a busy machine, and in which the
/// oracle and flocking answered every state, as they do in lockstep. (At 4x, a 12.5 ms period,
/// a 2-vCPU guest stalled a service past a period in about half of the runs, 2026-12-20.)
fn complete_recording(tag: &str) -> (PathBuf, serde_json::Value) {
    for attempt in 0..3 {
        let (run_dir, summary) = run(
            &launch_with(false),
            &format!("{tag}-{attempt}"),
            &[
                "--ticks",
                "200",
                "--mode",
                "realtime",
                "--set",
                "run.speed=2",
            ],
        );
        let rec = &summary["services"]["recorder"]["report"];
        let written = |t: &str| rec["topics"][t]["written"].as_u64().unwrap_or(0);
        // Real time: a service that falls behind takes the newest state and skips one; the
        // oracle and flocking answered every state when there is a truth and a command per
        // state (then their outputs are those of lockstep).
        let every_state_answered =
            written("truth") == written("state") && written("command") == written("state");
        // ... and took every plan into use at its valid_from (none arrived late).
        let plans_in_time = summary["services"]["flocking"]["report"]["plans_late"] == 0;
        if rec["messages_lost"] == 0 && every_state_answered && plans_in_time {
            return (run_dir, summary);
        }
    }
    panic!("three paced recordings in a row lost messages, skipped states or had late plans");
}

#[test]
fn replaying_physics_in_lockstep_reproduces_the_summary_of_the_recorded_run() {
    let (orig, summary) = complete_recording("replay-orig");
    let file = orig.join("recording.mcap");
    let rep = temp_dir("replay").join("run");
    let out = mpl()
        .arg("replay")
        .arg(&file)
        .args(["--speed", "0", "--only", "scene,state,plan", "--run-dir"])
        .arg(&rep)
        .output()
        .unwrap();
    assert_exit(&out, 0);
    let replayed = json(&rep.join("summary.json"));
    assert_ne!(replayed["run_id"], summary["run_id"], "a fresh run");
    assert_eq!(replayed["ticks"], summary["ticks"]);
    assert_eq!(replayed["success"], true);
    assert_eq!(replayed["interventions"], summary["interventions"]);
    let physics = &replayed["services"]["physics"]["report"];
    assert_eq!(physics["replay"]["complete"], true, "{physics}");
    assert_eq!(
        json(&rep.join("services").join("physics.json"))["final_state"],
        json(&orig.join("services").join("physics.json"))["final_state"],
        "the same final state, bit for bit"
    );
    // The live flocking and oracle published exactly what was recorded, tick by tick.
    for topic in ["command", "truth", "instruction"] {
        let c = &physics["replay"]["live"][topic];
        assert_eq!(c["differ"], 0, "{topic}: {c}");
        assert_eq!(c["missing"], 0, "{topic}: {c}");
        assert!(c["equal"].as_u64().unwrap() > 0, "{topic}: {c}");
    }
    // Every state, the final one included, answered by flocking.
    assert_eq!(physics["replay"]["live"]["command"]["equal"], 201);
    // The replay recorded itself: its recording holds the replayed states.
    assert!(
        replayed["services"]["recorder"]["report"]["topics"]["state"]["written"]
            .as_u64()
            .is_some_and(|n| n > 0)
    );
}

const RRD_ROWS: &str = r#"
import json, sys
from rerun.chunk import RrdReader
rows, ticks = {}, {}
for c in RrdReader(sys.argv[1]).stream():
    e = c.entity_path
    rows[e] = rows.get(e, 0) + c.num_rows
    if "tick" in c.timeline_names:
        ticks.setdefault(e, []).extend(c.to_record_batch().column("tick").to_pylist())
print(json.dumps({"rows": rows, "ticks": {e: [len(t), len(set(t))] for e, t in ticks.items()}}))
"#;

fn rerun_cli() -> PathBuf {
    python().with_file_name("rerun")
}

#[test]
fn the_rrd_of_a_short_run_verifies_and_has_one_row_per_logged_tick() {
    let (run_dir, summary) = run(
        &launch_with(true),
        "rrd",
        &[
            "--ticks",
            "200",
            "--mode",
            "realtime",
            "--set",
            "run.speed=10",
        ],
    );
    let rrd = run_dir.join("recording.rrd");
    let verify = Command::new(rerun_cli())
        .args(["rrd", "verify"])
        .arg(&rrd)
        .output()
        .unwrap();
    assert!(
        verify.status.success(),
        "rerun rrd verify: {}",
        String::from_utf8_lossy(&verify.stderr)
    );
    let got = py(RRD_ROWS, &[rrd.to_str().unwrap()]);
    let logger = &summary["services"]["logger"]["report"];
    let logged = logger["states_logged"].as_u64().unwrap();
    assert!(logged > 0);
    // Rows on the tick timeline (the points' radius and colour are one static row).
    assert_eq!(got["ticks"]["/world/robots"][0], logged, "{got}");
    assert_eq!(
        got["ticks"]["/world/robots"][0], got["ticks"]["/world/robots"][1],
        "one row per tick"
    );
    assert_eq!(
        logged
            + logger["states_repeated"].as_u64().unwrap()
            + logger["topics"]["state"]["lost"].as_u64().unwrap(),
        201 + summary["services"]["physics"]["report"]["states_resent"]
            .as_u64()
            .unwrap(),
        "every state logged, repeated (a resend) or counted as lost"
    );
    for e in [
        "/world/robots/velocity",
        "/behaviour/height/measured",
        "/behaviour/height/truth",
        "/supervisor/instructions",
        "/latency/state_to_command",
        "/world/plan/route",
        "/world/plan/region",
        "/world/plan/ellipsoid",
    ] {
        assert!(got["rows"][e].as_u64().is_some_and(|n| n > 0), "{e}: {got}");
    }
}

#[test]
fn a_killed_logger_leaves_a_readable_recording_and_the_run_goes_on() {
    // Never restarted (the shipped launch file restarts it on failure): the run goes on
    // without it.
    let text = std::fs::read_to_string(launch_with(true)).unwrap();
    let text = text.replace(
        "[services.logger]\nrestart = \"on-failure\"",
        "[services.logger]\nrestart = \"never\"",
    );
    assert!(text.contains("[services.logger]\nrestart = \"never\""));
    let file = write_launch(&temp_dir("kill-logger-launch"), "launch.toml", &text);
    let run_dir = temp_dir("kill-logger").join("run");
    let mut bg = Background::start(
        &file,
        &run_dir,
        &[
            "--ticks",
            "400",
            "--mode",
            "realtime",
            "--set",
            "run.speed=4",
        ],
    );
    assert!(
        bg.wait_for_line("episode started", Duration::from_secs(60)),
        "{:?}",
        bg.seen
    );
    std::thread::sleep(Duration::from_millis(1500));
    let pids = processes_mentioning(&format!("{}", run_dir.display()));
    let logger: Vec<u32> = pids
        .into_iter()
        .filter(|p| {
            std::fs::read(format!("/proc/{p}/cmdline"))
                .map(|c| String::from_utf8_lossy(&c).contains("logger.py"))
                .unwrap_or(false)
        })
        .collect();
    assert_eq!(logger.len(), 1, "the logger process");
    unsafe {
        libc::kill(logger[0] as i32, libc::SIGKILL);
    }
    let (code, _) = bg.wait_exit(Duration::from_secs(120));
    assert_eq!(code, Some(0), "the run completes: {:?}", bg.seen);
    assert!(
        bg.seen
            .iter()
            .any(|l| l.contains("logger died") && l.contains("goes on")),
        "the launcher reports it: {:?}",
        bg.seen
    );
    let summary = json(&run_dir.join("summary.json"));
    assert_eq!(summary["ticks"], 400);
    assert_eq!(
        summary["services"]["logger"]["last_exit"],
        "signal 9 (SIGKILL)"
    );
    let got = py(RRD_ROWS, &[run_dir.join("recording.rrd").to_str().unwrap()]);
    assert!(
        got["rows"]["/world/robots"].as_u64().is_some_and(|n| n > 0),
        "what was written before the kill reads back: {got}"
    );
}

#[test]
fn an_unwritable_recording_stops_the_run_at_its_start() {
    let run_dir = temp_dir("unwritable").join("run");
    // A directory where the recording file should go: it cannot be created (even as root).
    std::fs::create_dir_all(run_dir.join("recording.mcap")).unwrap();
    let out = launch(&launch_with(false), &run_dir, &["--ticks", "50"]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("service recorder exited before it was ready"),
        "{err}"
    );
    let log = std::fs::read_to_string(run_dir.join("logs").join("recorder.log")).unwrap();
    assert!(
        log.contains("cannot start the recording") && log.contains("recording.mcap"),
        "{log}"
    );
    let summary = json(&run_dir.join("summary.json"));
    assert_eq!(summary["ticks"], 0, "physics never started");
}

#[test]
fn logger_enabled_false_runs_without_python() {
    let run_dir = temp_dir("no-logger").join("run");
    let out = mpl()
        .arg("launch")
        .arg(launch_with(true))
        .args([
            "--ticks",
            "20",
            "--set",
            "logger.enabled=false",
            "--run-dir",
        ])
        .arg(&run_dir)
        // An environment that does not exist: never looked at when the logger is off.
        .env("MPL_LOGGER_VENV", temp_dir("no-venv").join("absent"))
        .output()
        .unwrap();
    assert_exit(&out, 0);
    let summary = json(&run_dir.join("summary.json"));
    assert!(summary["services"].get("logger").is_none(), "{summary}");
    assert!(!run_dir.join("recording.rrd").exists());
    assert!(
        run_dir.join("recording.mcap").exists(),
        "the recorder still runs"
    );
}

#[test]
fn a_failing_pip_stops_the_launch_with_its_reason() {
    let venv = temp_dir("bad-venv").join("venv");
    let out = mpl()
        .arg("launch")
        .arg(launch_with(true))
        .args(["--ticks", "20", "--run-dir"])
        .arg(temp_dir("bad-pip").join("run"))
        .env("MPL_LOGGER_VENV", &venv)
        // A package index on the loopback where nothing listens: pip cannot download.
        .env("PIP_INDEX_URL", "http://127.0.0.1:9/simple")
        .env("PIP_NO_CACHE_DIR", "1")
        .env("PIP_RETRIES", "0")
        .env("PIP_TIMEOUT", "2")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("creating the logger's Python environment"),
        "{err}"
    );
    assert!(
        err.contains("pip could not install the logger's requirements"),
        "{err}"
    );
    assert!(err.contains("logger.enabled=false"), "{err}");
    assert!(!venv.exists(), "a half-made environment is removed");
}

#[test]
fn ctrl_c_finalises_the_recording() {
    let run_dir = temp_dir("ctrl-c").join("run");
    let mut bg = Background::start(
        &launch_with(false),
        &run_dir,
        &["--ticks", "2000", "--mode", "realtime"],
    );
    assert!(
        bg.wait_for_line("episode started", Duration::from_secs(60)),
        "{:?}",
        bg.seen
    );
    std::thread::sleep(Duration::from_millis(800));
    bg.signal(libc::SIGINT);
    let (code, _) = bg.wait_exit(Duration::from_secs(30));
    assert_eq!(code, Some(130), "{:?}", bg.seen);
    let summary = json(&run_dir.join("summary.json"));
    assert_eq!(summary["services"]["recorder"]["report"]["finalised"], true);
    // The summary section (statistics) is there: the file was closed, not cut off.
    let got = py(
        MCAP_COUNTS,
        &[run_dir.join("recording.mcap").to_str().unwrap()],
    );
    assert!(
        got["counts"]["state"].as_u64().is_some_and(|n| n > 0),
        "{got}"
    );
    assert_eq!(
        got["counts"]["state"],
        summary["services"]["recorder"]["report"]["topics"]["state"]["written"]
    );
}
