//! Files of a run directory: written atomically so that no reader ever sees half a file.

use std::path::{Path, PathBuf};

use anyhow::Context;

/// Writes `bytes` to `path` through a temporary file and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let tmp = path.with_extension(format!("tmp.{}", std::process::id()));
    std::fs::write(&tmp, bytes).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path)
        .with_context(|| format!("cannot move {} to {}", tmp.display(), path.display()))
}

/// Writes `value` as pretty JSON to `path`, atomically.
pub fn write_json(path: &Path, value: &serde_json::Value) -> anyhow::Result<()> {
    let mut text = serde_json::to_string_pretty(value)?;
    text.push('\n');
    write_atomic(path, text.as_bytes())
}

/// The launch file as used by the run.
pub fn launch_file(run_dir: &Path) -> PathBuf {
    run_dir.join("launch.toml")
}

/// Where service `name` leaves its exit report.
pub fn service_report(run_dir: &Path, name: &str) -> PathBuf {
    run_dir.join("services").join(format!("{name}.json"))
}

/// Where service `name` writes its log.
pub fn service_log(run_dir: &Path, name: &str) -> PathBuf {
    run_dir.join("logs").join(format!("{name}.log"))
}

/// A file under `services/` that serves a service's restarts within one run.
pub fn restart_file(run_dir: &Path, file: &str) -> PathBuf {
    run_dir.join("services").join(file)
}

/// Where physics leaves the reports of a series' missions (`run.series`).
pub fn missions_dir(run_dir: &Path) -> PathBuf {
    run_dir.join("services").join("missions")
}

/// The report of mission `n` (0-based) of a series.
pub fn mission_report(run_dir: &Path, n: usize) -> PathBuf {
    missions_dir(run_dir).join(format!("{n:04}.json"))
}
