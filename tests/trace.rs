//! The tick timeline: a lockstep and a real-time run write `trace.json` in the Chrome
//! trace-event format (every event well formed, one track per service, spans for every tick
//! of physics, flows matched to recorded messages by sequence number); the sum of a tick's
//! spans on the critical path (walked here from the file alone) is within the tick; a stage
//! slowed on purpose shows in its compute row and is named by the critical-path line.

mod common;

use std::collections::{BTreeMap, BTreeSet, HashMap};

use common::*;
use serde_json::Value;

/// A slice of trace.json.
#[derive(Debug, Clone)]
struct Slice {
    name: String,
    tid: u64,
    ts: f64,
    dur: f64,
    tick: u64,
    seq: Option<u64>,
}

/// The parsed file: slices per track, flows (start, end) by id, thread names.
struct Trace {
    threads: BTreeMap<u64, String>,
    slices: Vec<Slice>,
    flows: Vec<(Value, Value)>,
}

/// Parses and checks every event of the documented format.
fn parse(path: &std::path::Path) -> Trace {
    let doc = json(path);
    assert_eq!(doc["displayTimeUnit"], "ns");
    assert!(doc["otherData"]["t0_ns"].is_u64(), "{}", doc["otherData"]);
    assert_eq!(
        doc["otherData"]["spans_left_out"], 0,
        "a short run's file is whole"
    );
    let events = doc["traceEvents"].as_array().expect("traceEvents");
    let mut threads = BTreeMap::new();
    let mut slices = Vec::new();
    let mut starts: HashMap<u64, Value> = HashMap::new();
    let mut ends: HashMap<u64, Value> = HashMap::new();
    for e in events {
        assert_eq!(e["pid"], 1, "one process for the run: {e}");
        let tid = e["tid"].as_u64().unwrap_or_else(|| panic!("no tid: {e}"));
        match e["ph"].as_str().unwrap_or_else(|| panic!("no ph: {e}")) {
            "M" => {
                if e["name"] == "thread_name" {
                    let name = e["args"]["name"].as_str().expect("thread name").to_string();
                    assert!(threads.insert(tid, name).is_none(), "two names for {tid}");
                }
            }
            "X" => {
                let ts = e["ts"].as_f64().unwrap_or_else(|| panic!("ts: {e}"));
                let dur = e["dur"].as_f64().unwrap_or_else(|| panic!("dur: {e}"));
                assert!(ts >= 0.0 && dur >= 0.0, "{e}");
                let cat = e["cat"].as_str().expect("cat");
                assert!(
                    ["wait", "compute", "publish", "notify", "sleep"].contains(&cat),
                    "{e}"
                );
                assert!(e["name"].as_str().unwrap().starts_with(cat), "{e}");
                assert!(e["args"]["pid"].as_u64().is_some_and(|p| p > 0), "{e}");
                slices.push(Slice {
                    name: e["name"].as_str().unwrap().to_string(),
                    tid,
                    ts,
                    dur,
                    tick: e["args"]["tick"].as_u64().expect("tick"),
                    seq: e["args"]["seq"].as_u64(),
                });
            }
            "s" => assert!(starts
                .insert(e["id"].as_u64().unwrap(), e.clone())
                .is_none()),
            "f" => {
                assert_eq!(e["bp"], "e", "{e}");
                assert!(ends.insert(e["id"].as_u64().unwrap(), e.clone()).is_none());
            }
            other => panic!("unexpected phase {other}: {e}"),
        }
    }
    assert_eq!(starts.len(), ends.len(), "every flow has both ends");
    let flows = starts
        .into_iter()
        .map(|(id, s)| {
            let f = ends
                .remove(&id)
                .unwrap_or_else(|| panic!("flow {id} has no end"));
            assert_eq!(s["name"], f["name"], "one topic per flow");
            (s, f)
        })
        .collect();
    for tid in slices.iter().map(|s| s.tid) {
        assert!(
            threads.contains_key(&tid),
            "slice on an unnamed track {tid}"
        );
    }
    // Trace viewers need the slices of a track to nest: here they follow one another.
    for tid in threads.keys() {
        let mut track: Vec<&Slice> = slices.iter().filter(|s| s.tid == *tid).collect();
        track.sort_by(|a, b| a.ts.total_cmp(&b.ts));
        for w in track.windows(2) {
            assert!(
                w[1].ts >= w[0].ts + w[0].dur - 0.0015,
                "overlapping slices on {}: {:?} and {:?}",
                threads[tid],
                w[0],
                w[1]
            );
        }
    }
    Trace {
        threads,
        slices,
        flows,
    }
}

impl Trace {
    fn tid(&self, service: &str) -> u64 {
        *self
            .threads
            .iter()
            .find(|(_, n)| *n == service)
            .unwrap_or_else(|| panic!("no track for {service}: {:?}", self.threads))
            .0
    }

    /// The slices of a track, by start.
    fn track(&self, tid: u64) -> Vec<&Slice> {
        let mut v: Vec<&Slice> = self.slices.iter().filter(|s| s.tid == tid).collect();
        v.sort_by(|a, b| a.ts.total_cmp(&b.ts));
        v
    }

    /// The slice of `tid` that holds time `ts`.
    fn slice_at(&self, tid: u64, ts: f64) -> Option<&Slice> {
        self.slices
            .iter()
            .filter(|s| s.tid == tid && s.ts <= ts && ts <= s.ts + s.dur)
            .min_by(|a, b| a.dur.total_cmp(&b.dur))
    }

    /// The start of the flow of the message that ended `wait` (on `tid`): the last one taken
    /// in it (a wait drops older messages it was not waiting for).
    fn flow_into(&self, tid: u64, wait: &Slice) -> Option<&Value> {
        let ts = |f: &Value| f["ts"].as_f64().unwrap();
        self.flows
            .iter()
            .filter(|(_, f)| f["tid"] == tid && wait.ts <= ts(f) && ts(f) <= wait.ts + wait.dur)
            .max_by(|a, b| ts(&a.1).total_cmp(&ts(&b.1)))
            .map(|(s, _)| s)
    }
}

/// The services whose tracks the run must have.
fn services(run: &std::path::Path) -> BTreeSet<String> {
    let summary = json(&run.join("summary.json"));
    summary["services"]
        .as_object()
        .expect("services")
        .keys()
        .filter(|s| *s != "logger")
        .cloned()
        .collect()
}

/// A run of the repository's launch file (learner with a small model, both observers), or of
/// the default test launch file without them when `model` is None.
fn run_traced(
    dir: &std::path::Path,
    tag: &str,
    model: Option<&std::path::Path>,
    args: &[&str],
    env: &[(&str, &str)],
) -> std::path::PathBuf {
    let run = dir.join(tag);
    let mut cmd = mpl();
    cmd.arg("launch");
    match model {
        Some(m) => cmd
            .arg(repo_launch())
            .arg("--set")
            .arg(format!("learner.model={:?}", m.display().to_string())),
        None => cmd.arg(default_launch()),
    };
    cmd.arg("--run-dir").arg(&run).args(args);
    for (k, v) in env {
        cmd.env(k, v);
    }
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    run
}

/// Every tick of physics has its `publish state` slice.
fn check_every_physics_tick(t: &Trace, ticks: u64) {
    check_every_physics_tick_in(t, 0..=ticks);
}

/// Every tick of `range` has physics' `publish state` slice, and all but the last a compute.
fn check_every_physics_tick_in(t: &Trace, range: std::ops::RangeInclusive<u64>) {
    let physics = t.tid("physics");
    let published: BTreeSet<u64> = t
        .track(physics)
        .iter()
        .filter(|s| s.name == "publish state")
        .map(|s| s.tick)
        .collect();
    assert_eq!(published, range.clone().collect(), "a state span per tick");
    let computed: BTreeSet<u64> = t
        .track(physics)
        .iter()
        .filter(|s| s.name == "compute")
        .map(|s| s.tick)
        .collect();
    assert!(
        (*range.start()..*range.end()).all(|k| computed.contains(&k)),
        "physics computes every tick"
    );
}

/// Every flow of `topic` starts in its publisher's `publish TOPIC` slice, whose sequence
/// number and tick are those of a message in the recording.
fn check_flows_against_recording(t: &Trace, run: &std::path::Path, topic: &str) -> usize {
    let rec = mpl_record::Recording::open(&run.join("recording.mcap")).unwrap();
    let recorded: BTreeSet<(u32, u64)> = rec
        .messages()
        .filter(|m| m.topic.name() == topic)
        .map(|m| (m.sequence, m.tick))
        .collect();
    let mut n = 0;
    for (s, f) in t.flows.iter().filter(|(s, _)| s["name"] == topic) {
        let tid = s["tid"].as_u64().unwrap();
        let p = t
            .slice_at(tid, s["ts"].as_f64().unwrap())
            .unwrap_or_else(|| panic!("flow start outside a slice: {s}"));
        assert_eq!(p.name, format!("publish {topic}"), "{s}");
        let seq = p.seq.expect("publish seq");
        assert_eq!(f["args"]["seq"].as_u64(), Some(seq), "{s} {f}");
        assert!(
            recorded.contains(&(seq as u32, p.tick)),
            "{topic} seq {seq} tick {} is not in the recording",
            p.tick
        );
        n += 1;
    }
    n
}

#[test]
fn a_lockstep_run_has_a_timeline_whose_critical_path_fits_the_tick_and_names_a_slow_stage() {
    let dir = temp_dir("trace-ls");
    let model = small_model(&dir);
    let ticks = 150;
    let run = run_traced(
        &dir,
        "run",
        Some(&model),
        &["--ticks", &ticks.to_string()],
        &[],
    );
    let t = parse(&run.join("trace.json"));
    let tracks: BTreeSet<String> = t.threads.values().cloned().collect();
    for s in services(&run) {
        assert!(tracks.contains(&s), "no track for {s}: {tracks:?}");
    }
    check_every_physics_tick(&t, ticks);
    for topic in ["state", "command", "preference", "truth"] {
        let n = check_flows_against_recording(&t, &run, topic);
        assert!(n as u64 >= ticks, "{topic}: only {n} flows");
    }
    // The critical path of each tick, walked from the file: physics' last wait, the flow into
    // it, its publisher's publish and the wait before it, ... back to physics.
    let physics = t.tid("physics");
    let track = t.track(physics);
    let heads: Vec<&Slice> = track
        .iter()
        .copied()
        .filter(|s| s.name == "publish state")
        .collect();
    let mut chains: BTreeMap<Vec<String>, u64> = BTreeMap::new();
    for w in heads.windows(2) {
        let (head, next) = (w[0], w[1]);
        let tick_us = next.ts - head.ts;
        let inside: Vec<&Slice> = track
            .iter()
            .copied()
            .filter(|s| s.ts >= head.ts && s.ts < next.ts)
            .collect();
        let Some(last) = inside
            .iter()
            .filter(|s| s.name.starts_with("wait"))
            .max_by(|a, b| (a.ts + a.dur).total_cmp(&(b.ts + b.dur)))
        else {
            panic!("tick {} has no wait", head.tick)
        };
        fn work(s: &Slice) -> bool {
            s.name == "compute" || s.name.starts_with("publish") || s.name.starts_with("notify")
        }
        let mut on_path: f64 = head.dur
            + inside
                .iter()
                .filter(|s| work(s) && s.ts >= last.ts + last.dur)
                .map(|s| s.dur)
                .sum::<f64>();
        let mut chain = vec!["physics".to_string()];
        let mut wait = (*last).clone();
        let mut tid = physics;
        while let Some(start) = t.flow_into(tid, &wait) {
            tid = start["tid"].as_u64().unwrap();
            if tid == physics {
                break;
            }
            let stage = t.track(tid);
            let publish = t.slice_at(tid, start["ts"].as_f64().unwrap()).unwrap();
            let before = stage
                .iter()
                .rfind(|s| s.name.starts_with("wait") && s.ts + s.dur <= publish.ts);
            let from = before.map_or(publish.ts, |b| b.ts + b.dur).max(head.ts);
            on_path += stage
                .iter()
                .filter(|s| work(s) && s.ts >= from && s.ts + s.dur <= publish.ts + publish.dur)
                .map(|s| s.dur)
                .sum::<f64>();
            chain.push(t.threads[&tid].clone());
            match before {
                Some(b) if b.ts + b.dur > head.ts => wait = (*b).clone(),
                _ => break,
            }
        }
        // Rounding: µs with ns digits, a few slices.
        assert!(
            on_path <= tick_us + 0.01,
            "tick {}: spans on the critical path {on_path} µs > tick {tick_us} µs ({chain:?})",
            head.tick
        );
        chain.push("physics".into());
        chain.reverse();
        *chains.entry(chain).or_default() += 1;
    }
    let (common, n) = chains.iter().max_by_key(|(_, n)| **n).unwrap();
    assert!(*n as f64 >= 0.5 * ticks as f64, "{chains:?}");
    let latency = json(&run.join("latency.json"));
    let cp = &latency["critical_path"];
    assert_eq!(cp["mode"], "lockstep");
    assert_eq!(cp["chain"], serde_json::json!(common), "{cp}");
    let line = cp["line"].as_str().unwrap();
    assert!(line.starts_with("lockstep critical path physics"), "{line}");
    // The summary carries the stages and the line too.
    let summary = json(&run.join("summary.json"));
    assert_eq!(summary["latency"]["critical_path"]["line"], cp["line"]);
    for s in [
        "physics", "flocking", "learner", "oracle", "planner", "recorder",
    ] {
        let st = &summary["latency"]["stages"][s];
        assert!(st["ticks"].as_u64().unwrap() > 0, "{s}: {st}");
        let c = &st["compute"];
        assert!(
            c["p50_ns"].as_u64() <= c["p99_ns"].as_u64()
                && c["p99_ns"].as_u64() <= c["max_ns"].as_u64(),
            "{s}: {c}"
        );
    }
    // The same spans in the rerun log: a row per tick of each stage, under /latency/stages.
    let rrd = py(RRD_STAGES, &[run.join("recording.rrd").to_str().unwrap()]);
    let physics = rrd["/latency/stages/physics/compute"]
        .as_array()
        .unwrap_or_else(|| panic!("no physics compute in the rrd: {rrd}"));
    let ticks_logged: BTreeSet<u64> = physics.iter().filter_map(Value::as_u64).collect();
    assert_eq!(
        ticks_logged,
        (0..=ticks).collect(),
        "physics: a row per tick"
    );
    // The logger takes a few states a pass: a row per pass, at the newest tick taken.
    for (s, least) in [
        ("flocking", ticks),
        ("learner", ticks),
        ("oracle", ticks),
        ("logger", 2),
    ] {
        let key = format!("/latency/stages/{s}/compute");
        assert!(
            rrd[&key]
                .as_array()
                .is_some_and(|t| t.len() as u64 >= least),
            "{key}: {}",
            rrd[&key]
        );
    }
    assert!(
        rrd["/world/robots"]
            .as_array()
            .is_some_and(|t| t.len() as u64 == ticks + 1),
        "the merge kept the logger's rows"
    );
    // A window of ticks, written again from the span files.
    let out = mpl()
        .args(["trace", run.to_str().unwrap(), "--ticks", "10..20"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let window = parse(&run.join("trace-10-20.json"));
    assert!(window.slices.iter().all(|s| (10..=20).contains(&s.tick)));
    check_every_physics_tick_in(&window, 10..=20);
    let out = mpl()
        .args(["trace", run.to_str().unwrap(), "--ticks", "20..10"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--ticks") && err.contains("after"), "{err}");
    slowed_stage(&dir, &model);
}

/// Per entity of an `.rrd` (argv 1), its rows on the `tick` timeline, read with rerun's own
/// reader (rerun rrd verify must pass first).
const RRD_STAGES: &str = r#"
import json, subprocess, sys, os
from rerun.chunk import RrdReader
cli = os.path.join(os.path.dirname(sys.executable), "rerun")
subprocess.run([cli, "rrd", "verify", sys.argv[1]], check=True, capture_output=True)
ticks = {}
for c in RrdReader(sys.argv[1]).stream():
    if "tick" in c.timeline_names:
        ticks.setdefault(c.entity_path, []).extend(c.to_record_batch().column("tick").to_pylist())
print(json.dumps(ticks))
"#;

#[test]
fn a_realtime_run_has_a_timeline_and_splits_transport_from_queue_wait() {
    let ticks = 80;
    let dir = temp_dir("trace-rt");
    let model = small_model(&dir);
    let run = run_traced(
        &dir,
        "run",
        Some(&model),
        &[
            "--mode",
            "realtime",
            "--ticks",
            &ticks.to_string(),
            "--set",
            "run.speed=4",
        ],
        &[],
    );
    let t = parse(&run.join("trace.json"));
    check_every_physics_tick(&t, ticks);
    let physics = t.tid("physics");
    let sleeps = t
        .track(physics)
        .iter()
        .filter(|s| s.name == "sleep")
        .count();
    assert!(sleeps as u64 >= ticks - 1, "physics sleeps to each period");
    assert!(check_flows_against_recording(&t, &run, "command") > 0);
    // Physics sleeps on a timer, not on `command`: the command hop is queue wait, none of it
    // transport; flocking sleeps on `state`, which wakes it.
    let latency = json(&run.join("latency.json"));
    let hops = latency["hops"].as_array().unwrap();
    let row = |kind: &str, topic: &str, sub: &str| {
        hops.iter()
            .find(|h| h["kind"] == kind && h["topic"] == topic && h["subscriber"] == sub)
            .cloned()
    };
    assert!(row("transport", "command", "physics").is_none());
    let queue = row("queue", "command", "physics").expect("queue row");
    let hop = row("hop", "command", "physics").unwrap();
    assert_eq!(queue["count"], hop["count"]);
    assert_eq!(
        queue["p50_ns"], hop["p50_ns"],
        "all of it waits for the period"
    );
    let woke = row("transport", "state", "flocking").expect("state wakes flocking");
    assert!(woke["count"].as_u64().unwrap() > ticks / 2, "{woke}");
    let q = row("queue", "state", "flocking").unwrap();
    assert!(
        woke["p50_ns"].as_u64().unwrap() + q["p50_ns"].as_u64().unwrap()
            <= row("hop", "state", "flocking").unwrap()["max_ns"]
                .as_u64()
                .unwrap()
    );
    let cp = &latency["critical_path"];
    assert_eq!(cp["mode"], "realtime");
    // The period bounds the rate unless a stage's busy time reached its budget (which a
    // loaded machine can make happen: the rule is checked, not the machine).
    let n = |k: &str| cp[k].as_u64().unwrap_or_else(|| panic!("{k}: {cp}"));
    match cp["bound_by"].as_str().unwrap() {
        "period" => assert!(n("busiest_p99_ns") < n("budget_ns"), "{cp}"),
        stage => {
            assert_eq!(cp["busiest"], stage, "{cp}");
            assert!(n("busiest_p99_ns") >= n("budget_ns"), "{cp}");
        }
    }
    assert_eq!(n("period_ns"), 12_500_000, "0.05 s at speed 4");
}

/// A stage slowed on purpose (a test-only delay before each of its publishes) shows in its
/// compute row and is named by the critical-path line.
fn slowed_stage(dir: &std::path::Path, model: &std::path::Path) {
    let run = run_traced(
        dir,
        "slow",
        Some(model),
        &["--ticks", "40"],
        &[("MPL_TEST_PUBLISH_DELAY_MS", "flocking=4")],
    );
    let latency = json(&run.join("latency.json"));
    let flocking = &latency["stages"]["flocking"]["compute"];
    assert!(
        flocking["p50_ns"].as_u64().unwrap() >= 4_000_000,
        "{flocking}"
    );
    for other in ["learner", "oracle", "physics"] {
        let c = &latency["stages"][other]["compute"];
        assert!(c["p50_ns"].as_u64().unwrap() < 4_000_000, "{other}: {c}");
    }
    let cp = &latency["critical_path"];
    assert_eq!(cp["bound_by"], "flocking", "{cp}");
    let out = mpl().arg("latency").arg(&run).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    assert!(text.contains("flocking bounds the tick rate"), "{text}");
    let row = text
        .lines()
        .find(|l| l.starts_with("flocking "))
        .expect("flocking's stage row");
    assert!(
        row.contains(" ms"),
        "the delay shows in milliseconds: {row}"
    );
}

#[test]
fn tracing_off_leaves_no_spans() {
    let dir = temp_dir("trace-off");
    let run = run_traced(
        &dir,
        "run",
        None,
        &["--ticks", "20", "--set", "run.trace=false"],
        &[],
    );
    assert!(!run.join("trace").exists());
    assert!(!run.join("trace.json").exists());
    let latency = json(&run.join("latency.json"));
    assert!(latency.get("stages").is_none(), "{latency}");
    let out = mpl().arg("latency").arg(&run).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("the run was not traced"), "{text}");
}
