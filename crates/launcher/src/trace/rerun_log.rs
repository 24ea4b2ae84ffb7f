//! The spans in the rerun log: at the end of a traced run with a logger, each service's
//! compute, publish, wait and sleep per tick ([`super::stages::per_tick`]) go to the logger's
//! Python (`services/logger/timeline.py`), which adds them to `recording.rrd` as
//! `/latency/stages/<service>/<kind>` (µs, `tick` timeline).

use std::path::Path;

use anyhow::{bail, Context};
use serde_json::Value;

use mpl_config::launch_file::Loaded;

/// Adds the timeline to the run's rerun log; Ok(None) when there is nothing to add to (no
/// logger, no trace, a series: its missions have a file each and their ticks start again).
pub fn add(run_dir: &Path, loaded: &Loaded) -> anyhow::Result<Option<String>> {
    let run = &loaded.file.run;
    if !*run.trace.get_ref() || *run.series.get_ref() || !loaded.has("logger") {
        return Ok(None);
    }
    let report_path = mpl_config::run_dir::service_report(run_dir, "logger");
    let Ok(text) = std::fs::read_to_string(&report_path) else {
        return Ok(None);
    };
    let report: Value = serde_json::from_str(&text)
        .with_context(|| format!("{} is not JSON", report_path.display()))?;
    let (Some(file), Some(id)) = (
        report["recordings"][0]["file"].as_str(),
        report["recordings"][0]["recording_id"].as_str(),
    ) else {
        return Ok(None);
    };
    let stages = format!("{file}.stages.json");
    mpl_config::run_dir::write_atomic(
        Path::new(&stages),
        stage_rows(run_dir)?.to_string().as_bytes(),
    )?;
    let app = match std::env::var_os("MPL_LOGGER_APP") {
        Some(dir) => std::path::PathBuf::from(dir),
        None => crate::sidecar::install_app()?,
    };
    let out = std::process::Command::new(crate::sidecar::python())
        .arg(app.join("timeline.py"))
        .arg("--stages")
        .arg(&stages)
        .arg("--rrd")
        .arg(file)
        .arg("--recording-id")
        .arg(id)
        .arg("--rerun")
        .arg(crate::sidecar::venv_dir().join("bin").join("rerun"))
        .output()
        .context("starting the logger's Python for the latency timeline");
    // Its part files, should it have been killed before it removed them (no half-written
    // file is left in the run directory).
    for tail in [".stages.json", ".latency.part", ".merged.tmp"] {
        let _ = std::fs::remove_file(format!("{file}{tail}"));
    }
    let out = out?;
    if !out.status.success() {
        bail!(
            "{}",
            String::from_utf8_lossy(&out.stderr)
                .trim()
                .lines()
                .last()
                .unwrap_or("failed")
        );
    }
    Ok(Some(file.to_string()))
}

/// Per service, its ticks and per kind its time in each, µs:
/// `{"physics": {"tick": [...], "compute": [...], "publish": [...], ...}, ...}`.
fn stage_rows(run_dir: &Path) -> anyhow::Result<Value> {
    let mut doc = serde_json::Map::new();
    for track in super::load(run_dir)? {
        let entry = doc
            .entry(track.service.clone())
            .or_insert_with(|| serde_json::json!({"tick": []}));
        for t in super::stages::per_tick(&track.spans) {
            entry["tick"]
                .as_array_mut()
                .expect("a list")
                .push(t.tick.into());
            for (kind, ns) in super::stages::KINDS.iter().zip(t.ns) {
                let column = entry
                    .as_object_mut()
                    .expect("an object")
                    .entry(kind.name())
                    .or_insert_with(|| Value::Array(Vec::new()));
                column
                    .as_array_mut()
                    .expect("a list")
                    .push((ns as f64 / 1e3).into());
            }
        }
    }
    Ok(Value::Object(doc))
}
