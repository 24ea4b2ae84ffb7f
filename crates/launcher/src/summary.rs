//! `summary.json` of a run.

use std::path::Path;

use mpl_runtime::RunSpec;
use mpl_schema::Topic;
use serde_json::{json, Value};

use super::child::Supervised;
use super::exit::describe;
use super::Outcome;
use mpl_config::launch_file::Loaded;

fn read_report(run_dir: &Path, name: &str) -> Value {
    std::fs::read_to_string(mpl_config::run_dir::service_report(run_dir, name))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(Value::Null)
}

/// True when the physics report says every tick was simulated.
pub fn physics_finished(run_dir: &Path) -> bool {
    read_report(run_dir, "physics")["finished"]
        .as_bool()
        .unwrap_or(false)
}

/// What an observer (recorder, logger) kept of the run, from its report.
#[derive(Debug, Clone, PartialEq)]
pub struct Kept {
    /// The service's name.
    pub name: &'static str,
    /// Its file (the first one of the run), if it reported one.
    pub file: Option<String>,
    /// Messages it lost (gaps in the sequence numbers it received); `None`: it left no
    /// report (it died before writing one), so what it lost is unknown.
    pub lost: Option<u64>,
}

/// The observers' losses, for `summary.json` and the end-of-run line.
fn kept(run_dir: &Path, loaded: &Loaded, services: &[Supervised]) -> Vec<Kept> {
    ["recorder", "logger"]
        .into_iter()
        .filter(|n| loaded.has(n))
        // Another host's observer counts where its report is (the owner has it).
        .filter(|n| {
            services.iter().any(|s| {
                s.name == *n
                    && (s.remote.is_none()
                        || mpl_config::run_dir::service_report(run_dir, n).exists())
            })
        })
        .map(|name| {
            let r = read_report(run_dir, name);
            Kept {
                name,
                file: r["file"].as_str().map(str::to_string),
                lost: r["messages_lost"].as_u64(),
            }
        })
        .collect()
}

/// What a host's summary adds (`mpl launch --host`).
pub struct Extra {
    /// The file: `summary.json` (the run's owner, or one host) or `host.json`.
    pub file: &'static str,
    /// The `hosts` block, on several hosts.
    pub hosts: Option<Value>,
}

/// Writes `summary.json` (or `extra.file`); returns what the observers kept.
#[allow(clippy::too_many_arguments)]
pub fn write(
    run_dir: &Path,
    loaded: &Loaded,
    spec: &RunSpec,
    services: &[Supervised],
    outcome: &Outcome,
    wall_s: f64,
    removed: usize,
    extra: Extra,
) -> anyhow::Result<Vec<Kept>> {
    let physics = read_report(run_dir, "physics");
    let ticks = physics["ticks"].as_u64().unwrap_or(0);
    let physics_wall = physics["wall_s"].as_f64().unwrap_or(0.0);
    // The pipeline's rate: from physics' first state to its end (a replay stand-in, which
    // has no such stamp, counts from its ready).
    let flying = physics["flying_s"].as_f64().unwrap_or(physics_wall);
    let mut per_service = serde_json::Map::new();
    for s in services {
        let mut report = read_report(run_dir, &s.name);
        if let Some(obj) = report.as_object_mut() {
            obj.remove("final_state");
        }
        per_service.insert(
            s.name.clone(),
            json!({
                "restart_policy": s.section.restart.name(),
                "restarts": s.restarts,
                "last_exit": s.last_exit.as_ref().map(describe),
                "incidents": s.incidents,
                "host": s.remote,
                "report": report,
            }),
        );
    }
    let (reason, success) = match outcome {
        Outcome::Completed => ("completed".to_string(), true),
        Outcome::Interrupted(_) => ("interrupted".to_string(), false),
        Outcome::Failed(why) => (why.clone(), false),
        Outcome::Stuck(stall) => (stall.why.clone(), false),
    };
    let summary = json!({
        "run_id": spec.run_id,
        "name": loaded.file.name.get_ref(),
        "mode": loaded.file.run.mode.name(),
        "wakeup": spec.wakeup.name(),
        "robots": loaded.file.scenario.robots.get_ref(),
        "seed": loaded.file.seed,
        "ticks": ticks,
        "ticks_requested": loaded.file.run.ticks.get_ref(),
        "wall_s": wall_s,
        "physics_wall_s": physics_wall,
        "physics_flying_s": flying,
        "ticks_per_s": if flying > 0.0 { ticks as f64 / flying } else { 0.0 },
        "success": success,
        "exit_reason": reason,
        "exit_code": outcome.exit_code(),
        "iceoryx2_prefix": spec.prefix(),
        "iceoryx2_root": spec.root_dir(),
        "iceoryx2_files_removed": removed,
        "schema_hash": mpl_schema::schema_hash(),
        "services": per_service,
    });
    let mut summary = summary;
    if let Outcome::Interrupted(sig) = outcome {
        // Which signal ended the run (null: a stop requested otherwise).
        summary["signal"] = json!(sig.map(mpl_runtime::shutdown::signal_name));
    }
    if let Outcome::Stuck(stall) = outcome {
        summary["stuck"] = json!(stall);
    }
    if !physics["mission"].is_null() {
        summary["mission"] = physics["mission"].clone();
    }
    // The interventions of the supervisor who instructed: a person at the console, or the
    // oracle; a shadow oracle's (what it would have instructed) beside a person's.
    let interventions = |r: &Value| {
        json!({
            "user": r["user"]["id"],
            "count": r["interventions"],
            "duration_mean": r["intervention_duration_mean"],
            "duration_sd": r["intervention_duration_sd"],
            "instruction_steps": r["instruction_steps"],
            "periods": r["periods"],
            "qualified_periods": r["qualified_periods"],
            "log": r["intervention_log"],
        })
    };
    let oracle = read_report(run_dir, "oracle");
    let console = read_report(run_dir, "console");
    match loaded.publisher_of(Topic::Instruction) {
        Some("console") if !console.is_null() => {
            summary["interventions"] = interventions(&console);
            summary["interventions"]["supervisor"] = json!("person");
            if !oracle.is_null() {
                summary["shadow_oracle"] = interventions(&oracle);
            }
        }
        _ if !oracle.is_null() => {
            summary["interventions"] = interventions(&oracle);
        }
        _ => {}
    }
    let flocking = read_report(run_dir, "flocking");
    if !flocking["order"].is_null() {
        // The order parameters of spec/flocking.md section 6 (the flocking service's report).
        summary["flocking"] = flocking["order"].clone();
    }
    let kept = kept(run_dir, loaded, services);
    // `messages_lost` null: the observer left no report, so what it lost is unknown.
    summary["observers"] = kept
        .iter()
        .map(|k| {
            (
                k.name.to_string(),
                json!({"file": k.file, "messages_lost": k.lost}),
            )
        })
        .collect::<serde_json::Map<_, _>>()
        .into();
    if let Some(h) = extra.hosts {
        summary["hosts"] = h;
    }
    mpl_config::run_dir::write_json(&run_dir.join(extra.file), &summary)?;
    Ok(kept)
}
