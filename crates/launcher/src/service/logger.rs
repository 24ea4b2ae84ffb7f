//! `mpl service logger`: becomes the Python sidecar (exec, so that its health notices carry
//! the pid the launcher started) with the run's iceoryx2 configuration and topic settings.

use std::os::unix::process::CommandExt;
use std::path::Path;

use anyhow::Context;
use mpl_runtime::RunSpec;

use crate::sidecar;
use mpl_config::launch_file::Loaded;

/// Writes the sidecar's files next to its environment and execs it; returns only on failure.
pub fn run(loaded: &Loaded, spec: &RunSpec, run_dir: &Path) -> anyhow::Result<()> {
    let python = sidecar::python();
    anyhow::ensure!(
        python.exists(),
        "the logger's Python environment {} is missing (mpl launch creates it)",
        sidecar::venv_dir().display()
    );
    // A developer's source folder (`MPL_LOGGER_APP`), else the files built into `mpl`.
    let app = match std::env::var_os("MPL_LOGGER_APP") {
        Some(dir) => std::path::PathBuf::from(dir),
        None => sidecar::install_app()?,
    };
    let series = *loaded.file.run.series.get_ref();
    let l = &loaded.file.logger;
    let serve = l.serve.then(|| {
        [
            "--serve".to_string(),
            "--grpc-port".into(),
            l.grpc_port.to_string(),
            "--web-port".into(),
            l.web_port.to_string(),
        ]
    });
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
        .arg(sidecar::topic_settings())
        .arg("--schema-hash")
        .arg(mpl_schema::schema_hash())
        .arg("--tick-s")
        .arg(loaded.file.run.tick_s.get_ref().to_string())
        .args(series.then_some("--series"))
        .args(
            loaded
                .file
                .run
                .trace
                .get_ref()
                .then(|| ["--trace-dir".into(), mpl_runtime::trace::file::dir(run_dir)])
                .into_iter()
                .flatten(),
        )
        .args(serve.into_iter().flatten())
        .env("PYTHONUNBUFFERED", "1")
        .exec();
    Err(err).with_context(|| format!("starting {}", python.display()))
}
