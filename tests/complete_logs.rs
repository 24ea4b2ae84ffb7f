//! The default launch leaves complete logs (issue #20): in lockstep its observers lose
//! nothing, the MCAP holds every message of every topic (checked with the third-party `mcap`
//! reader, from the header bytes it knows nothing about but their layout), and `mpl replay`
//! with its defaults reproduces the run.

mod common;

use std::path::Path;

use common::*;

/// Ticks of the recorded run, as the issue asks.
const TICKS: u64 = 2000;

/// Per topic and source: messages, the first sequence number and the gaps; per topic the
/// ticks seen. The payload is padded to the channel's `size` (the recorder drops trailing
/// zero bytes); the header is `tick, seq, publish_ns, origin_ns: u64; source, reserved: u32`.
const MCAP_SEQUENCES: &str = r#"
import json, struct, sys
from mcap.reader import make_reader
seqs, ticks = {}, {}
with open(sys.argv[1], "rb") as f:
    r = make_reader(f)
    for schema, channel, message in r.iter_messages(log_time_order=False):
        size = int(channel.metadata["size"])
        assert len(message.data) <= size, (channel.topic, len(message.data), size)
        data = message.data + bytes(size - len(message.data))
        tick, seq, _pub, _origin, source, _ = struct.unpack_from("<QQQQII", data)
        seqs.setdefault(f"{channel.topic}/{source}", []).append(seq)
        ticks.setdefault(channel.topic, set()).add(tick)
    stats = r.get_summary().statistics.channel_message_counts
out = {}
for key, v in seqs.items():
    v.sort()
    out[key] = {"n": len(v), "first": v[0], "gaps": sum(b - a - 1 for a, b in zip(v, v[1:]) if b > a + 1)}
print(json.dumps({
    "sources": out,
    "ticks": {t: sorted(s) for t, s in ticks.items()},
    "messages": sum(len(v) for v in seqs.values()),
    "stats": sum(stats.values()),
}))
"#;

fn sequences(mcap: &Path) -> serde_json::Value {
    py(MCAP_SEQUENCES, &[mcap.to_str().unwrap()])
}

fn stderr(out: &std::process::Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Checks that the observers of the run in `run_dir` lost nothing and said so.
fn nothing_lost(run_dir: &Path, err: &str) {
    let summary = json(&run_dir.join("summary.json"));
    for name in ["recorder", "logger"] {
        assert_eq!(
            summary["observers"][name]["messages_lost"], 0,
            "{name}: {}",
            summary["observers"]
        );
        assert!(
            err.contains(&format!("[mpl] {name}: ")) && err.contains("complete, nothing lost"),
            "{err}"
        );
    }
}

#[test]
fn a_default_lockstep_launch_records_every_message_and_its_replay_reproduces_it() {
    let dir = temp_dir("complete-logs");
    let model = small_model(&dir);
    let run_dir = dir.join("run");
    let model_set = format!("learner.model={:?}", model.display().to_string());
    let out = launch(
        &repo_launch(),
        &run_dir,
        &["--ticks", &TICKS.to_string(), "--set", &model_set],
    );
    assert_exit(&out, 0);
    let err = stderr(&out);
    nothing_lost(&run_dir, &err);
    let summary = json(&run_dir.join("summary.json"));
    assert_eq!(summary["mode"], "lockstep");
    assert_eq!(summary["ticks"], TICKS);

    // Every message of every topic: per publisher, sequence numbers from 0 without a gap.
    let seen = sequences(&run_dir.join("recording.mcap"));
    assert_eq!(
        seen["messages"], seen["stats"],
        "the summary section counts them all"
    );
    let sources = seen["sources"].as_object().unwrap();
    for topic in [
        "scene",
        "state",
        "plan",
        "preference",
        "command",
        "instruction",
        "truth",
        "episode",
        "health",
        "observed",
    ] {
        assert!(
            sources.keys().any(|k| k.starts_with(&format!("{topic}/"))),
            "no {topic} in the recording: {sources:?}"
        );
    }
    for (key, s) in sources {
        assert_eq!(s["first"], 0, "{key}: {s}");
        assert_eq!(s["gaps"], 0, "{key}: {s}");
    }
    let ticks = |t: &str| -> Vec<u64> {
        seen["ticks"][t]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap())
            .collect()
    };
    assert_eq!(ticks("state"), (0..=TICKS).collect::<Vec<_>>());
    for t in ["preference", "command", "truth"] {
        let got = ticks(t);
        assert!(
            (0..TICKS).all(|k| got.binary_search(&k).is_ok()),
            "{t}: not every tick of 0..{TICKS} recorded"
        );
    }
    let recorder = json(&run_dir.join("services").join("recorder.json"));
    for (topic, r) in recorder["topics"].as_object().unwrap() {
        assert_eq!(r["lost"], 0, "{topic}: {r}");
        assert_eq!(r["written"], r["received"], "{topic}: {r}");
    }

    // The replay, with its defaults: physics' topics replayed, every other service live.
    let replay_dir = dir.join("replay");
    let out = mpl()
        .arg("replay")
        .arg(run_dir.join("recording.mcap"))
        .arg("--run-dir")
        .arg(&replay_dir)
        .output()
        .unwrap();
    assert_exit(&out, 0);
    let err = stderr(&out);
    assert!(
        err.contains("scene, state; as fast as the services take it"),
        "{err}"
    );
    assert!(
        err.contains("replay reproduced the recording: every live message equal"),
        "{err}"
    );
    nothing_lost(&replay_dir, &err);
    let again = json(&replay_dir.join("summary.json"));
    assert_eq!(again["ticks"], summary["ticks"]);
    assert_eq!(again["interventions"], summary["interventions"]);
    assert!(summary["interventions"]["count"].as_u64().unwrap() > 0);
    let physics = |d: &Path| json(&d.join("services").join("physics.json"));
    assert_eq!(
        physics(&replay_dir)["final_state"],
        physics(&run_dir)["final_state"]
    );
    let replay = &again["services"]["physics"]["report"]["replay"];
    assert_eq!(replay["complete"], true, "{replay}");
    for (topic, c) in replay["live"].as_object().unwrap() {
        assert_eq!(c["differ"], 0, "{topic}: {c}");
        assert_eq!(c["missing"], 0, "{topic}: {c}");
        assert_eq!(c["unrecorded"], 0, "{topic}: {c}");
    }
    for topic in ["command", "truth", "preference", "plan", "instruction"] {
        assert!(
            replay["live"][topic]["equal"].as_u64().unwrap() > 0,
            "{topic} was not live: {replay}"
        );
    }
    // The replay's own recording is complete as well: the replayer waited for its observers.
    let replayed = sequences(&replay_dir.join("recording.mcap"));
    assert_eq!(
        replayed["ticks"]["state"].as_array().unwrap().len() as u64,
        TICKS + 1
    );
    for (key, s) in replayed["sources"].as_object().unwrap() {
        assert_eq!(s["gaps"], 0, "replay's {key}: {s}");
    }
}

#[test]
fn eval_record_keeps_one_complete_recording_per_mission() {
    let dir = temp_dir("eval-record");
    let out = mpl()
        .args([
            "eval",
            "--test-users",
            "2",
            "--ticks",
            "150",
            "--methods",
            "pooled",
            "--train-steps",
            "300",
            "--train-users",
            "300",
            "--no-figures",
            "--record",
        ])
        .arg("--launch")
        .arg(repo_launch())
        .arg("--models")
        .arg(dir.join("models"))
        .arg("--out")
        .arg(dir.join("eval"))
        .output()
        .unwrap();
    assert_exit(&out, 0);
    let run_dir = dir.join("eval").join("runs").join("pooled-site0");
    let recorder = json(&run_dir.join("services").join("recorder.json"));
    assert_eq!(recorder["messages_lost"], 0, "{recorder}");
    let oracle = json(&run_dir.join("services").join("oracle.json"));
    let users: Vec<String> = oracle["episodes"]
        .as_array()
        .expect("the oracle's episodes")
        .iter()
        .map(|e| e["user"]["id"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(users.len(), 2, "{oracle}");
    let mut seq_next = 0;
    for (i, user) in users.iter().enumerate() {
        let file = run_dir.join(format!("mission-{i:03}-{user}.mcap"));
        let seen = sequences(&file);
        // Each mission's file: its own states from tick 0, the state publisher's sequence
        // going on from the mission before without a gap.
        let ticks = seen["ticks"]["state"].as_array().unwrap();
        assert_eq!(ticks.first().unwrap(), 0, "{}", file.display());
        let state = seen["sources"]
            .as_object()
            .unwrap()
            .iter()
            .find(|(k, _)| k.starts_with("state/"))
            .map(|(_, v)| v.clone())
            .unwrap();
        assert_eq!(state["gaps"], 0, "{}: {state}", file.display());
        assert_eq!(state["first"], seq_next, "{}: {state}", file.display());
        assert_eq!(state["n"].as_u64().unwrap(), ticks.len() as u64);
        seq_next += ticks.len() as u64;
        assert!(seen["ticks"]["scene"].is_array(), "each file has the scene");
        // The logger's file of the mission, named alike.
        let rrd = run_dir.join(format!("mission-{i:03}-{user}.rrd"));
        assert!(rrd.is_file(), "{}", rrd.display());
    }
    let logger = json(&run_dir.join("services").join("logger.json"));
    assert_eq!(logger["messages_lost"], 0, "{logger}");
    assert_eq!(logger["missions"], 2, "{logger}");
}
