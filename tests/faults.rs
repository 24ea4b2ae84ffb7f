//! Fault injection: every pipeline service in turn is killed (SIGKILL), stopped (SIGTERM) or
//! frozen (SIGSTOP, for longer than the heartbeat timeout) at a random tick of a run of the
//! default launch file, in lockstep and in real time. Under `restart = "on-failure"` the
//! service comes back and the run completes every tick. In lockstep a restarted physics or
//! oracle replays its journal, so the run ends exactly where the undisturbed one does. (Under
//! `restart = "never"` the run stops with the reason: `tests/supervision.rs`.)
//!
//! The tick of each fault comes from `MPL_FAULT_SEED` (default: the clock), printed with the
//! table of figures (`--nocapture`) so that a failure can be replayed.

mod common;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use common::*;
use mpl_runtime::{RunSpec, Runtime, Wakeup};
use mpl_schema::{SourceId, State, Topic};
use rand::{Rng, SeedableRng};

/// The pipeline's stages, each faulted in turn.
const SERVICES: [&str; 5] = ["physics", "planner", "flocking", "learner", "oracle"];

/// How a fault is injected.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Fault {
    Kill,
    Term,
    Stop,
}

impl Fault {
    const ALL: [Fault; 3] = [Fault::Kill, Fault::Term, Fault::Stop];

    fn signal(self) -> i32 {
        match self {
            Fault::Kill => libc::SIGKILL,
            Fault::Term => libc::SIGTERM,
            Fault::Stop => libc::SIGSTOP,
        }
    }

    fn name(self) -> &'static str {
        match self {
            Fault::Kill => "SIGKILL",
            Fault::Term => "SIGTERM",
            Fault::Stop => "SIGSTOP",
        }
    }

    /// What the launcher's incident must say.
    fn reason(self) -> &'static str {
        match self {
            Fault::Kill => "SIGKILL",
            Fault::Term => "before the run ended",
            Fault::Stop => "no heartbeat",
        }
    }
}

/// The seed of the fault ticks, from `MPL_FAULT_SEED` or the clock.
fn seed() -> u64 {
    std::env::var("MPL_FAULT_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| {
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .unwrap()
                .as_secs()
        })
}

/// The arguments of every run of a matrix.
fn run_args(model: &Path, mode: &str, ticks: u64) -> Vec<String> {
    let mut a: Vec<String> = ["--mode", mode, "--ticks", &ticks.to_string()]
        .iter()
        .map(|s| s.to_string())
        .collect();
    for set in [
        format!("learner.model={:?}", model.display().to_string()),
        "run.heartbeat_timeout_s=3.0".into(),
        // Real time at 5x: 100 ticks/s.
        "run.speed=5.0".into(),
    ] {
        a.push("--set".into());
        a.push(set);
    }
    a
}

/// Waits until physics of run `run_id` has published the state of tick `tick` (or later).
fn wait_for_tick(run_id: &str, tick: u64, limit: Duration) -> Option<u64> {
    let spec = RunSpec::new(run_id, Wakeup::Event).ok()?;
    let t0 = Instant::now();
    // The run's topics appear once physics is ready.
    let (_rt, mut states) = loop {
        if let Ok(rt) = Runtime::new(&spec, SourceId::Tool, "fault-injector") {
            if let Ok(sub) = rt.subscriber::<State>(Topic::State) {
                break (rt, sub);
            }
        }
        if t0.elapsed() > limit {
            return None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    while t0.elapsed() < limit {
        if let Ok(Some(s)) = states.latest() {
            if s.header.tick >= tick {
                return Some(s.header.tick);
            }
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    None
}

/// What one fault did to one run.
struct Figures {
    service: &'static str,
    fault: Fault,
    mode: &'static str,
    /// The tick of the last state before the signal went out.
    tick: u64,
    /// Seconds from the signal to the restarted process being ready.
    down_s: f64,
    /// Seconds from the failure seen by the launcher to the restarted process being ready.
    recovered_after_s: f64,
    /// Lockstep: the run ended in the undisturbed run's final state, bit for bit.
    identical: Option<bool>,
    /// Real time: ticks physics advanced on a held command (no new one from flocking).
    held_ticks: u64,
    /// Ticks of the run not simulated (the run must complete: 0).
    lost: u64,
}

/// Injects `fault` into `service` at a tick drawn from `rng`; checks that the run recovered.
fn inject(
    dir: &Path,
    args: &[String],
    service: &'static str,
    fault: Fault,
    mode: &'static str,
    at: u64,
    reference: Option<&serde_json::Value>,
) -> Result<Figures, String> {
    let run_dir = dir.join(format!("{mode}-{service}-{}", fault.name()));
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let mut bg = Background::start(&repo_launch(), &run_dir, &args);
    if !bg.wait_for_line("episode started", Duration::from_secs(60)) {
        return Err(format!("never ready: {:?}", bg.seen));
    }
    let tick = wait_for_tick(&bg.run_id(), at, Duration::from_secs(60))
        .ok_or_else(|| format!("tick {at} never came: {:?}", bg.seen))?;
    let pid = service_pid(&run_dir, service).ok_or("the service is not running")?;
    let signalled = Instant::now();
    unsafe { libc::kill(pid as i32, fault.signal()) };
    let case = format!("{service} {} at tick {tick} ({mode})", fault.name());
    if !bg.wait_for_line(
        &format!("{service} is ready again"),
        Duration::from_secs(60),
    ) {
        return Err(format!("{case}: never came back: {:?}", bg.seen));
    }
    let down_s = signalled.elapsed().as_secs_f64();
    let (code, _) = bg.wait_exit(Duration::from_secs(120));
    if code != Some(0) {
        return Err(format!("{case}: exit {code:?}: {:?}", bg.seen));
    }
    let summary = json(&run_dir.join("summary.json"));
    let s = &summary["services"][service];
    let incident = &s["incidents"][0];
    let checks = [
        (summary["success"] == true, "the run succeeded"),
        (
            summary["ticks"] == summary["ticks_requested"],
            "every tick was simulated",
        ),
        (s["restarts"] == 1, "one restart"),
        (
            incident["action"] == "restarted",
            "the incident says restarted",
        ),
        (
            incident["what"]
                .as_str()
                .is_some_and(|w| w.contains(fault.reason())),
            "the incident names the fault",
        ),
        (
            leftover_resources(&summary).is_empty(),
            "no shared memory left",
        ),
        (
            processes_mentioning(&run_dir.display().to_string()).is_empty(),
            "no process left",
        ),
        (
            !run_dir.join("services/physics-journal.bin").exists(),
            "the journals are removed",
        ),
    ];
    for (ok, what) in checks {
        if !ok {
            return Err(format!("{case}: not true that {what}: {}", s));
        }
    }
    let identical = reference
        .map(|r| json(&run_dir.join("services/physics.json"))["final_state"] == r["final_state"]);
    // Physics and the oracle replay their journals: nothing of the run may change.
    if identical == Some(false) && matches!(service, "physics" | "oracle") {
        return Err(format!(
            "{case}: the final state differs from the undisturbed run's"
        ));
    }
    let physics = json(&run_dir.join("services/physics.json"));
    Ok(Figures {
        service,
        fault,
        mode,
        tick,
        down_s,
        recovered_after_s: incident["recovered_after_s"].as_f64().unwrap_or(f64::NAN),
        identical,
        held_ticks: physics["held_command_ticks"].as_u64().unwrap_or(0),
        lost: summary["ticks_requested"]
            .as_u64()
            .unwrap_or(0)
            .saturating_sub(summary["ticks"].as_u64().unwrap_or(0)),
    })
}

/// Runs the whole matrix of `mode`, two runs at a time; prints the figures; fails listing
/// every case that did not recover.
fn matrix(mode: &'static str, ticks: u64) {
    let dir = temp_dir(&format!("faults-{mode}"));
    let model = small_model(&dir);
    let args = run_args(&model, mode, ticks);
    let reference = (mode == "lockstep").then(|| {
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        let out = launch(&repo_launch(), &dir.join("reference"), &refs);
        assert_exit(&out, 0);
        json(&dir.join("reference/services/physics.json"))
    });
    let seed = seed();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut cases = Vec::new();
    for service in SERVICES {
        for fault in Fault::ALL {
            cases.push((service, fault, rng.random_range(ticks / 8..ticks / 2)));
        }
    }
    let results = std::sync::Mutex::new(Vec::new());
    let next = std::sync::atomic::AtomicUsize::new(0);
    std::thread::scope(|scope| {
        for _ in 0..2 {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                let Some(&(service, fault, at)) = cases.get(i) else {
                    break;
                };
                let r = inject(&dir, &args, service, fault, mode, at, reference.as_ref());
                results.lock().unwrap().push(r);
            });
        }
    });
    let results = results.into_inner().unwrap();
    println!("fault matrix, {mode}, {ticks} ticks, MPL_FAULT_SEED={seed}");
    println!(
        "| service | fault | at tick | down (signal to ready again) | restart (failure seen to \
         ready) | ticks lost | same end as undisturbed | ticks flown on a held command |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    let mut failures = Vec::new();
    let mut recovered = 0;
    for r in &results {
        match r {
            Ok(f) => {
                recovered += 1;
                println!(
                    "| {} | {} | {} | {:.2} s | {:.2} s | {} | {} | {} |",
                    f.service,
                    f.fault.name(),
                    f.tick,
                    f.down_s,
                    f.recovered_after_s,
                    f.lost,
                    f.identical.map_or("–", |i| if i { "yes" } else { "no" }),
                    f.held_ticks
                );
                assert_eq!(f.mode, mode);
            }
            Err(e) => failures.push(e.clone()),
        }
    }
    println!(
        "faults injected {}, runs recovered {recovered}",
        results.len()
    );
    assert!(
        failures.is_empty(),
        "MPL_FAULT_SEED={seed}: {} of {} runs did not recover:\n{}",
        failures.len(),
        results.len(),
        failures.join("\n")
    );
}

#[test]
fn every_service_killed_stopped_or_frozen_in_lockstep_comes_back_and_the_run_completes() {
    matrix("lockstep", 1200);
}

#[test]
fn every_service_killed_stopped_or_frozen_in_real_time_comes_back_and_the_run_completes() {
    matrix("realtime", 1000);
}

/// A lockstep run of `ticks` of the repository's launch file with its recorder (the logger,
/// not needed, left out) in which `service` is SIGKILLed once physics has reached tick `at`;
/// checks that the run completes and returns its run directory and summary.
fn kill_in_recorded_run(
    tag: &str,
    service: &str,
    ticks: u64,
    at: u64,
) -> (PathBuf, serde_json::Value) {
    let dir = temp_dir(tag);
    let model = small_model(&dir);
    let text = without_service(&std::fs::read_to_string(repo_launch()).unwrap(), "logger");
    let file = write_launch(&dir, "launch.toml", &text);
    let run_dir = dir.join("run");
    let args = run_args(&model, "lockstep", ticks);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let mut bg = Background::start(&file, &run_dir, &args);
    assert!(bg.wait_for_line("episode started", Duration::from_secs(60)));
    wait_for_tick(&bg.run_id(), at, Duration::from_secs(60)).unwrap_or_else(|| panic!("tick {at}"));
    let pid = wait_for_pid(&run_dir, service);
    unsafe { libc::kill(pid as i32, libc::SIGKILL) };
    let (code, _) = bg.wait_exit(Duration::from_secs(120));
    assert_eq!(code, Some(0), "{:?}", bg.seen);
    let summary = json(&run_dir.join("summary.json"));
    (run_dir, summary)
}

/// A physics killed mid-run with the recorder on: the recording stays readable to its end and
/// marks where physics' publishers restarted.
#[test]
fn a_restart_is_marked_in_the_recording() {
    let (run_dir, summary) = kill_in_recorded_run("faults-recording", "physics", 1200, 400);
    let recorder = &summary["services"]["recorder"]["report"];
    assert!(
        recorder["topics"]["state"]["publisher_restarts"].as_u64() >= Some(1),
        "{recorder}"
    );
    let bytes = std::fs::read(run_dir.join("recording.mcap")).unwrap();
    let mut gaps = Vec::new();
    let mut last_tick = 0;
    for record in mcap::read::LinearReader::new(&bytes).unwrap() {
        if let mcap::records::Record::Metadata(m) = record.expect("every record of the file reads")
        {
            if m.name == "mpl.gap" {
                gaps.push(m.metadata);
            }
        }
    }
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.expect("every message reads");
        if m.channel.topic == "state" {
            last_tick = last_tick.max(u64::from_le_bytes(m.data[..8].try_into().unwrap()));
        }
    }
    assert!(
        gaps.iter().any(|g| g["topic"] == "state"),
        "no gap mark for state: {gaps:?}"
    );
    assert_eq!(last_tick, 1200, "the recording goes on to the end");
}

/// An observer killed mid-run in lockstep (the default launch file restarts it): the run does
/// not wait for what the dead one never acknowledged, completes, and both incarnations'
/// recordings stay, the second in `recording.1.mcap`.
#[test]
fn a_killed_recorder_comes_back_without_holding_the_lockstep_run() {
    let (run_dir, summary) = kill_in_recorded_run("faults-observer", "recorder", 3000, 300);
    assert_eq!(summary["ticks"], 3000);
    assert_eq!(
        summary["services"]["recorder"]["restarts"], 1,
        "{}",
        summary["services"]["recorder"]
    );
    for name in ["recording.mcap", "recording.1.mcap"] {
        let bytes = std::fs::read(run_dir.join(name)).unwrap();
        let states = mcap::MessageStream::new(&bytes)
            .unwrap()
            .filter(|m| m.as_ref().is_ok_and(|m| m.channel.topic == "state"))
            .count();
        assert!(states > 0, "{name}: no state");
    }
}
