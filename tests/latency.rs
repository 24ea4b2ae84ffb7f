//! Latency profiling end to end: a short real-time run writes a latency table with every hop
//! of its launch file, the summary carries it, `mpl latency` prints it, and core pinning is
//! applied and reported. No timed assertions: presence and order of the figures only.

mod common;

use common::*;
use serde_json::Value;

/// The hops the default launch file without a learner has in real-time mode (physics reads
/// `truth` only in lockstep).
const REALTIME_HOPS: [(&str, &str, &str, &str); 6] = [
    ("hop", "state", "physics", "flocking"),
    ("hop", "state", "physics", "oracle"),
    ("hop", "command", "flocking", "physics"),
    ("hop", "episode", "launcher", "physics"),
    ("hop", "episode", "launcher", "oracle"),
    ("end_to_end", "command", "flocking", "physics"),
];

fn find<'a>(hops: &'a [Value], key: (&str, &str, &str, &str)) -> Option<&'a Value> {
    hops.iter().find(|h| {
        (
            h["kind"].as_str(),
            h["topic"].as_str(),
            h["publisher"].as_str(),
            h["subscriber"].as_str(),
        ) == (Some(key.0), Some(key.1), Some(key.2), Some(key.3))
    })
}

fn check_sane(h: &Value) {
    let n = |k: &str| {
        h[k].as_u64()
            .unwrap_or_else(|| panic!("{k} missing in {h}"))
    };
    assert!(n("count") > 0, "{h}");
    assert!(n("p50_ns") <= n("p90_ns"), "{h}");
    assert!(n("p90_ns") <= n("p99_ns"), "{h}");
    assert!(n("p99_ns") <= n("p999_ns"), "{h}");
    assert!(n("p999_ns") <= n("max_ns"), "{h}");
}

#[test]
fn a_short_realtime_run_has_a_latency_table_with_every_hop() {
    let file = default_launch();
    let dir = temp_dir("latency-rt");
    let run = dir.join("run");
    let out = launch(
        &file,
        &run,
        &[
            "--mode",
            "realtime",
            "--ticks",
            "40",
            "--set",
            "services.flocking.cpu=0",
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let doc = json(&run.join("latency.json"));
    assert_eq!(doc["mode"], "realtime");
    assert_eq!(doc["wakeup"], "event");
    assert!(doc["machine"]["cpus_online"].as_u64().unwrap() >= 1);
    assert!(
        doc["machine"]["cpu_model"].is_string(),
        "{}",
        doc["machine"]
    );
    let driver = std::fs::read_to_string("/sys/devices/system/cpu/cpuidle/current_driver").ok();
    assert_eq!(
        doc["machine"]["cpuidle"]["driver"].as_str(),
        driver.as_deref().map(str::trim),
        "{}",
        doc["machine"]
    );
    let hops = doc["hops"].as_array().unwrap().clone();
    for key in REALTIME_HOPS {
        let h = find(&hops, key).unwrap_or_else(|| panic!("hop {key:?} missing: {hops:?}"));
        check_sane(h);
        assert!(h["counts"].as_array().is_some_and(|c| !c.is_empty()));
    }
    // Received plus lost (sequence gaps) cannot exceed what physics published: 40 ticks and
    // the final state (real time resends none).
    let state = find(&hops, REALTIME_HOPS[0]).unwrap();
    let seen = state["count"].as_u64().unwrap() + state["lost"].as_u64().unwrap();
    assert!(seen <= 41, "{state}");
    // Pinning: requested, applied in the service, reported.
    let svc = &doc["services"];
    assert_eq!(svc["flocking"]["cpu"], 0, "{svc}");
    assert_eq!(
        svc["flocking"]["cpu_affinity"],
        serde_json::json!([0]),
        "{svc}"
    );
    assert!(svc["physics"]["cpu"].is_null(), "{svc}");
    for name in ["physics", "flocking", "oracle"] {
        assert!(svc[name]["deadline_misses"].is_u64(), "{name}: {svc}");
    }
    // The summary carries the same table without the buckets.
    let summary = json(&run.join("summary.json"));
    let block = &summary["latency"];
    let shops = block["hops"].as_array().unwrap();
    assert_eq!(shops.len(), hops.len());
    for key in REALTIME_HOPS {
        let h = find(shops, key).unwrap();
        check_sane(h);
        assert!(h.get("counts").is_none());
    }
    // `mpl latency` prints one line per hop and a plot.
    let png = dir.join("latency.png");
    let out = mpl()
        .arg("latency")
        .arg(&run)
        .arg("--png")
        .arg(&png)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("flocking: pinned to CPU 0"), "{text}");
    let rows: Vec<&str> = text
        .lines()
        .filter(|l| l.starts_with("hop ") || l.starts_with("end_to_end "))
        .collect();
    // One line per hop and end-to-end row; transport and queue wait are columns of the hops.
    let shown = hops
        .iter()
        .filter(|h| h["kind"] == "hop" || h["kind"] == "end_to_end")
        .count();
    assert_eq!(rows.len(), shown, "{text}");
    let split = hops.iter().filter(|h| h["kind"] == "queue").count();
    assert_eq!(
        split,
        hops.iter().filter(|h| h["kind"] == "hop").count(),
        "every hop has its queue wait"
    );
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
}

#[test]
fn a_lockstep_run_records_truth_and_end_to_end_hops() {
    let file = default_launch();
    let dir = temp_dir("latency-ls");
    let run = dir.join("run");
    let out = launch(&file, &run, &["--ticks", "50"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let doc = json(&run.join("latency.json"));
    let hops = doc["hops"].as_array().unwrap().clone();
    for key in [
        ("hop", "truth", "oracle", "physics"),
        ("end_to_end", "truth", "oracle", "physics"),
        ("end_to_end", "command", "flocking", "physics"),
    ] {
        let h = find(&hops, key).unwrap_or_else(|| panic!("hop {key:?} missing: {hops:?}"));
        check_sane(h);
        // Lockstep: physics waits for both every tick.
        assert!(h["count"].as_u64().unwrap() >= 50, "{h}");
    }
    assert_eq!(doc["services"]["physics"]["deadline_misses"], 0);

    // `mpl latency RUN | head -1`: a reader that has gone ends the printer as it ends any
    // Unix filter (SIGPIPE), without a panic.
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let out = mpl()
        .arg("latency")
        .arg(&run)
        .stdout(writer)
        .stderr(std::process::Stdio::piped())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    use std::os::unix::process::ExitStatusExt;
    assert_eq!(out.status.signal(), Some(libc::SIGPIPE), "{stderr}");
}

#[test]
fn a_cpu_that_does_not_exist_is_refused_with_the_allowed_values() {
    let file = default_launch();
    let dir = temp_dir("latency-cpu");
    let out = launch(
        &file,
        &dir.join("run"),
        &["--set", "services.oracle.cpu=100000"],
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("services.oracle.cpu"), "{stderr}");
    assert!(stderr.contains("allowed 0..="), "{stderr}");
    assert!(!dir.join("run").exists());
}

#[test]
fn latency_of_a_directory_without_a_run_is_an_error_not_a_panic() {
    let dir = temp_dir("latency-none");
    let out = mpl().arg("latency").arg(&dir).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("latency.json"), "{stderr}");
}
