//! `mpl service logger`: becomes the Python sidecar (exec, so that its health notices carry
//! the pid the launcher started) with the run's iceoryx2 configuration and topic settings.

use std::os::unix::process::CommandExt;
use std::path::Path;

use anyhow::Context;
use mpl_runtime::RunSpec;
use mpl_schema::Topic;
use serde_json::json;

use crate::launch_file::Loaded;
use crate::launcher::sidecar;

/// Writes the sidecar's files next to its environment and execs it; returns only on failure.
pub fn run(loaded: &Loaded, spec: &RunSpec, run_dir: &Path) -> anyhow::Result<()> {
    let python = sidecar::python();
    anyhow::ensure!(
        python.exists(),
        "the logger's Python environment {} is missing (mpl launch creates it)",
        sidecar::venv_dir().display()
    );
    let app = sidecar::venv_dir().join("mpl-logger");
    std::fs::create_dir_all(&app)?;
    for (name, text) in sidecar::FILES {
        let path = app.join(name);
        if std::fs::read_to_string(&path).ok().as_deref() != Some(text) {
            crate::run_dir::write_atomic(&path, text.as_bytes())?;
        }
    }
    let settings: serde_json::Map<String, serde_json::Value> = Topic::ALL
        .into_iter()
        .map(|t| {
            let s = mpl_runtime::settings(t);
            (
                t.name().to_string(),
                json!({
                    "max_publishers": s.max_publishers,
                    "max_subscribers": s.max_subscribers,
                    "max_nodes": s.max_nodes,
                    "max_buffer": s.max_buffer,
                    "history": s.history,
                    "safe_overflow": s.safe_overflow,
                }),
            )
        })
        .collect();
    let err = std::process::Command::new(&python)
        .arg(app.join("logger.py"))
        .arg("--run-dir")
        .arg(run_dir)
        .arg("--run-id")
        .arg(&spec.run_id)
        .arg("--prefix")
        .arg(spec.prefix())
        .arg("--root")
        .arg(spec.root_dir())
        .arg("--settings")
        .arg(serde_json::Value::Object(settings).to_string())
        .arg("--schema-hash")
        .arg(mpl_schema::schema_hash())
        .arg("--tick-s")
        .arg(loaded.file.run.tick_s.get_ref().to_string())
        .env("PYTHONUNBUFFERED", "1")
        .exec();
    Err(err).with_context(|| format!("starting {}", python.display()))
}
