//! Benchmarks of the whole multi-process pipeline, each run through `mpl launch`:
//! `mpl bench latency` (per-hop p50 in real time beside the raw iceoryx2 round trip / 2,
//! measured in the same invocation) and `mpl bench lockstep` (ticks per second).

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use anyhow::{bail, Context};
use serde_json::Value;

/// Round trips of the paced raw baseline (one per 50 ms: 10 s).
const PACED_ROUND_TRIPS: u64 = 200;

/// What one `mpl launch` left: its summary and its latency document.
pub(super) struct Run {
    /// summary.json.
    pub summary: Value,
    /// latency.json.
    pub latency: Value,
}

/// Runs `mpl launch FILE ARGS` in a fresh run directory and reads what it wrote.
pub(super) fn launch(file: &Path, args: &[String]) -> anyhow::Result<Run> {
    let dir = std::env::temp_dir().join(format!(
        "mpl-bench-{}-{}",
        std::process::id(),
        chrono::Local::now().format("%H%M%S%3f")
    ));
    let exe = std::env::current_exe().context("locating the mpl executable")?;
    let out = Command::new(exe)
        .arg("launch")
        .arg(file)
        .arg("--run-dir")
        .arg(&dir)
        .args(args)
        .output()
        .context("starting mpl launch")?;
    if !out.status.success() {
        bail!(
            "mpl launch {} {} failed: {}",
            file.display(),
            args.join(" "),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let read = |name: &str| -> anyhow::Result<Value> {
        let p = dir.join(name);
        let text = std::fs::read_to_string(&p).with_context(|| format!("{}", p.display()))?;
        Ok(serde_json::from_str(&text)?)
    };
    let run = Run {
        summary: read("summary.json")?,
        latency: read("latency.json")?,
    };
    let _ = std::fs::remove_dir_all(&dir);
    Ok(run)
}

fn us(ns: &Value) -> f64 {
    ns.as_f64().unwrap_or(f64::NAN) / 1e3
}

/// Markdown line naming the machine of a latency document.
pub(super) fn machine_line(doc: &Value) -> String {
    format!(
        "machine: {}",
        mpl_launcher::latency::machine_text(&doc["machine"])
    )
}

/// `mpl bench latency`: the raw baselines, then a real-time run with event wakeup.
pub fn latency(file: &Path, seconds: f64, iterations: u64, sets: &[String]) -> anyhow::Result<i32> {
    use super::transport::raw_event_baseline_us as raw;
    // The baseline: back-to-back round trips, both sides hot.
    let [rtt50, rtt99, _, _] = raw(iterations, Duration::ZERO)?;
    // Like for like: one ping per control period, the echo side idle in between; its one-way
    // time is stamped as the pipeline's hops are.
    let [prtt50, prtt99, one50, one99] = raw(PACED_ROUND_TRIPS, Duration::from_millis(50))?;
    let ticks = (seconds * 20.0).round().max(1.0) as u64;
    let mut args = vec![
        "--mode".to_string(),
        "realtime".into(),
        "--ticks".into(),
        ticks.to_string(),
        "--set".into(),
        "run.wakeup=\"event\"".into(),
    ];
    for s in sets {
        args.extend(["--set".to_string(), s.clone()]);
    }
    let run = launch(file, &args)?;
    let doc = &run.latency;
    println!(
        "{}; {} ticks in real time (tick {} s), {} robots, event wakeup",
        machine_line(doc),
        run.summary["ticks"],
        doc["tick_s"],
        doc["robots"]
    );
    println!();
    println!("| kind | topic | publisher → subscriber | count | p50 µs | p99 µs | max µs | p50 / (raw RTT / 2) | p50 / paced raw one way |");
    println!("|---|---|---|---|---|---|---|---|---|");
    let half = rtt50 / 2.0;
    let base = |what: &str, n: u64, p50: f64, p99: f64| {
        println!(
            "| baseline | raw iceoryx2 64 B, event wakeup: {what} | — | {n} | {p50:.1} | {p99:.1} | — | {:.2}x | {:.2}x |",
            p50 / half,
            p50 / one50
        );
    };
    base(
        "round trip / 2, back to back",
        iterations,
        half,
        rtt99 / 2.0,
    );
    base(
        "round trip / 2, one per 50 ms",
        PACED_ROUND_TRIPS,
        prtt50 / 2.0,
        prtt99 / 2.0,
    );
    base("one way, one per 50 ms", PACED_ROUND_TRIPS, one50, one99);
    for h in doc["hops"].as_array().into_iter().flatten() {
        let p50 = us(&h["p50_ns"]);
        println!(
            "| {} | {} | {} → {} | {} | {p50:.1} | {:.1} | {:.1} | {:.2}x | {:.2}x |",
            h["kind"].as_str().unwrap_or("?"),
            h["topic"].as_str().unwrap_or("?"),
            h["publisher"].as_str().unwrap_or("?"),
            h["subscriber"].as_str().unwrap_or("?"),
            h["count"],
            us(&h["p99_ns"]),
            us(&h["max_ns"]),
            p50 / half,
            p50 / one50
        );
    }
    println!();
    let misses: Vec<String> = doc["services"]
        .as_object()
        .into_iter()
        .flatten()
        .map(|(n, v)| format!("{n} {}", v["deadline_misses"]))
        .collect();
    println!("deadline misses: {}", misses.join(", "));
    Ok(0)
}

/// The p50 of physics' end-to-end command latency (state published to command received), µs.
fn end_to_end_p50_us(doc: &Value) -> Option<f64> {
    doc["hops"].as_array()?.iter().find_map(|h| {
        (h["kind"] == "end_to_end" && h["topic"] == "command" && h["subscriber"] == "physics")
            .then(|| us(&h["p50_ns"]))
    })
}

/// The `--set` overrides that pin the stages of a tick's chain (physics → learner → flocking
/// and the oracle → physics, and any other service) to CPU 0 and the planner, which works
/// beside that chain once per period, to CPU 1: the chain's wakeups then hand the core from
/// stage to stage instead of waking an idle CPU, and no stage waits behind a plan. `None` on a
/// machine with one CPU or a file without a planner.
fn pinned_chain(file: &Path) -> anyhow::Result<Option<Vec<String>>> {
    if mpl_config::launch_file::cpu::online_cpus() < 2 {
        return Ok(None);
    }
    let loaded = mpl_config::launch_file::load(file, &[])?;
    if !loaded.has("planner") {
        return Ok(None);
    }
    let mut args = Vec::new();
    for name in loaded.file.services.keys() {
        let cpu = if name.get_ref() == "planner" { 1 } else { 0 };
        args.push("--set".to_string());
        args.push(format!("services.{}.cpu={cpu}", name.get_ref()));
    }
    Ok(Some(args))
}

/// The `--set`s of a team of `n`: teams over 100 start at 1.5 m spacing, since a 1000-robot
/// grid at the default 4 m would start outside the site and in buildings (which `mpl launch`
/// refuses); 1.5 m fits the generated site's 50 m start plaza.
fn team(n: u32) -> Vec<String> {
    let mut sets = vec![format!("scenario.robots={n}")];
    if n > 100 {
        sets.push(format!("scenario.spacing={LARGE_TEAM_SPACING}"));
    }
    sets
}

/// Start-grid spacing of teams over 100 robots in the benchmarks, m.
pub const LARGE_TEAM_SPACING: f64 = 1.5;

/// Ticks per second of `mpl simulate` on `file` (the same node cores in this process, no
/// IPC), from its first tick to its last, as `summary.json` counts the pipeline's rate from
/// physics' first state.
fn simulate_rate(file: &Path, ticks: u64, robots: u32) -> anyhow::Result<f64> {
    let mut sets = vec![format!("run.ticks={ticks}")];
    sets.extend(team(robots));
    let loaded = mpl_config::launch_file::load(file, &sets)?;
    if loaded.has("learner") {
        mpl_train::ensure_model(&loaded)?;
    }
    let mut first = None;
    let mut seen = 0u64;
    mpl_eval::simulate::simulate_traced(&loaded, &mut |_| {
        first.get_or_insert_with(std::time::Instant::now);
        seen += 1;
    })?;
    let secs = first.map_or(0.0, |t| t.elapsed().as_secs_f64());
    Ok(seen.saturating_sub(1) as f64 / secs.max(1e-9))
}

/// The arguments of a lockstep `mpl launch` of `ticks` ticks with one `--set`.
pub(super) fn lockstep_args(ticks: u64, set: String) -> Vec<String> {
    ["--mode", "lockstep", "--ticks"]
        .map(String::from)
        .into_iter()
        .chain([ticks.to_string(), "--set".into(), set])
        .collect()
}

/// The median of `values` (sorted in place).
pub(super) fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}

/// The `--set`s that switch the observers (recorder, logger) off.
pub(super) const NO_OBSERVERS: [&str; 4] = [
    "--set",
    "recorder.enabled=false",
    "--set",
    "logger.enabled=false",
];

/// `mpl bench lockstep`: ticks per second of lockstep runs without the observers (event
/// wakeup, busy polling, event wakeup with the chain pinned, see [`pinned_chain`]) and with
/// them as `file` lists them (event wakeup: the recorder and the logger, then the recorder
/// alone; lossless by back-pressure), each beside `mpl simulate` of the same file measured in
/// the same invocation (the ratio column), and the observers' rows beside the first one.
pub fn lockstep(file: &Path, ticks: u64, runs: usize, robots: &[u32]) -> anyhow::Result<i32> {
    println!(
        "| robots | wakeup | ticks | ticks/s per run | median ticks/s | × simulate | e2e p50 µs (median run) |"
    );
    println!("|---|---|---|---|---|---|---|");
    let mut machine = None;
    let pinned = pinned_chain(file)?;
    let off = || {
        NO_OBSERVERS
            .iter()
            .map(|s| s.to_string())
            .collect::<Vec<_>>()
    };
    let mut configs: Vec<(&str, &str, Vec<String>)> = vec![
        ("event", "event", off()),
        (
            "event",
            "event, with the file's observers (recorder + logger, lossless)",
            vec![],
        ),
        (
            "event",
            "event, with the recorder only (lossless)",
            vec!["--set".into(), "logger.enabled=false".into()],
        ),
        ("busy-poll", "busy-poll", off()),
    ];
    if let Some(mut pins) = pinned {
        pins.extend(off());
        configs.push((
            "event",
            "event, pinned: planner on CPU 1, the rest on 0",
            pins,
        ));
    }
    let mut observed = Vec::new();
    for &n in robots {
        let mut sims = Vec::new();
        for _ in 0..runs.max(1) {
            sims.push(simulate_rate(file, ticks, n)?);
        }
        let all: Vec<String> = sims.iter().map(|r| format!("{r:.0}")).collect();
        let sim = median(&mut sims);
        println!(
            "| {n} | mpl simulate (one process, no IPC) | {ticks} | {} | {sim:.0} | 1 | |",
            all.join(" / ")
        );
        let mut medians = Vec::new();
        for (wakeup, label, pins) in &configs {
            let mut rates = Vec::new();
            for _ in 0..runs.max(1) {
                let mut args = lockstep_args(ticks, format!("run.wakeup=\"{wakeup}\""));
                for set in team(n) {
                    args.extend(["--set".into(), set]);
                }
                args.extend(pins.iter().cloned());
                let run = launch(file, &args)?;
                let rate = run.summary["ticks_per_s"].as_f64().unwrap_or(f64::NAN);
                rates.push((rate, end_to_end_p50_us(&run.latency).unwrap_or(f64::NAN)));
                machine.get_or_insert_with(|| machine_line(&run.latency));
            }
            let all: Vec<String> = rates.iter().map(|r| format!("{:.0}", r.0)).collect();
            rates.sort_by(|a, b| a.0.total_cmp(&b.0));
            let (median, e2e) = rates[rates.len() / 2];
            medians.push(median);
            println!(
                "| {n} | {label} | {ticks} | {} | {median:.0} | {:.2} | {e2e:.1} |",
                all.join(" / "),
                median / sim
            );
        }
        observed.push((n, medians[1] / medians[0], medians[2] / medians[0]));
    }
    println!();
    for (n, both, recorder) in observed {
        println!(
            "{n} robots, event wakeup: with both observers {both:.2}x the rate without them, \
             with the recorder only {recorder:.2}x"
        );
    }
    println!("{}", machine.unwrap_or_default());
    Ok(0)
}
