//! The logger sidecar's Python environment: created on first use from the pinned
//! `services/logger/requirements.txt` into the cache directory, one per set of pins.

use std::path::PathBuf;
use std::process::Command;

use anyhow::{bail, Context};

/// The sidecar's files, built into `mpl` so that the executable runs it from anywhere.
pub const FILES: [(&str, &str); 11] = [
    (
        "logger.py",
        include_str!("../../../services/logger/logger.py"),
    ),
    (
        "transport.py",
        include_str!("../../../services/logger/transport.py"),
    ),
    (
        "content.py",
        include_str!("../../../services/logger/content.py"),
    ),
    (
        "columns.py",
        include_str!("../../../services/logger/columns.py"),
    ),
    (
        "geometry.py",
        include_str!("../../../services/logger/geometry.py"),
    ),
    (
        "recording.py",
        include_str!("../../../services/logger/recording.py"),
    ),
    (
        "blueprint.py",
        include_str!("../../../services/logger/blueprint.py"),
    ),
    (
        "timeline.py",
        include_str!("../../../services/logger/timeline.py"),
    ),
    (
        "spans.py",
        include_str!("../../../services/logger/spans.py"),
    ),
    (
        "mpl_schema.py",
        include_str!("../../../services/logger/mpl_schema.py"),
    ),
    (
        "requirements.txt",
        include_str!("../../../services/logger/requirements.txt"),
    ),
];

/// The pinned requirements.
fn requirements() -> &'static str {
    FILES[FILES.len() - 1].1
}

/// Writes the sidecar's Python files (the logger, the runtime's Python side `transport.py`,
/// the schema mirror) beside its environment; returns their folder, which a user's Python
/// node has on its `PYTHONPATH`.
pub fn install_app() -> anyhow::Result<PathBuf> {
    let app = venv_dir().join("mpl-logger");
    std::fs::create_dir_all(&app).with_context(|| format!("creating {}", app.display()))?;
    for (name, text) in FILES {
        let path = app.join(name);
        if std::fs::read_to_string(&path).ok().as_deref() != Some(text) {
            mpl_config::run_dir::write_atomic(&path, text.as_bytes())?;
        }
    }
    Ok(app)
}

/// The runtime's settings of every topic as JSON (a Python port opens each service with
/// exactly these, or iceoryx2 refuses it).
pub fn topic_settings() -> String {
    let settings: serde_json::Map<String, serde_json::Value> = mpl_schema::Topic::ALL
        .into_iter()
        .map(|t| {
            let s = mpl_runtime::settings(t);
            (
                t.name().to_string(),
                serde_json::json!({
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
    serde_json::Value::Object(settings).to_string()
}

/// `$MPL_CACHE_DIR`, else `$XDG_CACHE_HOME/mpl`, else `~/.cache/mpl`.
fn cache_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("MPL_CACHE_DIR") {
        return PathBuf::from(d);
    }
    let base = std::env::var_os("XDG_CACHE_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))
        .unwrap_or_else(std::env::temp_dir);
    base.join("mpl")
}

/// The virtual environment of the current pins (a change of pins makes a new one), or
/// `$MPL_LOGGER_VENV` (tools/test points it at the test environment, which has the pins).
pub fn venv_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("MPL_LOGGER_VENV") {
        return PathBuf::from(d);
    }
    let hash = mpl_schema::layout::fnv1a64(requirements().as_bytes()) as u32;
    cache_dir().join(format!("logger-venv-{hash:08x}"))
}

/// The environment's interpreter.
pub fn python() -> PathBuf {
    venv_dir().join("bin").join("python3")
}

fn usable() -> bool {
    Command::new(python())
        .args(["-c", "import iceoryx2, rerun"])
        .output()
        .is_ok_and(|o| o.status.success())
}

/// Creates the environment unless it is there and imports its packages; says what it does.
pub fn ensure_venv() -> anyhow::Result<()> {
    if usable() {
        return Ok(());
    }
    let dir = venv_dir();
    eprintln!(
        "[mpl] creating the logger's Python environment in {} (first use; downloads the pinned \
         iceoryx2 and rerun-sdk, about a minute)",
        dir.display()
    );
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.parent().unwrap_or(&dir))
        .with_context(|| format!("creating {}", dir.display()))?;
    let venv = Command::new("python3")
        .args(["-m", "venv"])
        .arg(&dir)
        .output()
        .context("running python3 -m venv (is python3 with the venv module installed?)")?;
    if !venv.status.success() {
        bail!(
            "python3 -m venv {} failed: {}",
            dir.display(),
            String::from_utf8_lossy(&venv.stderr).trim()
        );
    }
    let req = dir.join("requirements.txt");
    std::fs::write(&req, requirements())?;
    let pip = Command::new(python())
        .args([
            "-m",
            "pip",
            "install",
            "--disable-pip-version-check",
            "--progress-bar",
            "off",
            "-r",
        ])
        .arg(&req)
        .output()
        .context("running pip")?;
    if !pip.status.success() {
        let err = String::from_utf8_lossy(&pip.stderr);
        let tail: Vec<&str> = err.lines().rev().take(8).collect();
        let _ = std::fs::remove_dir_all(&dir);
        bail!(
            "pip could not install the logger's requirements ({}):\n{}\nfix the network or the \
             pins in services/logger/requirements.txt, or run without the logger \
             (--set logger.enabled=false) and without nodes whose command runs {{python}}",
            crate::exit::describe(&pip.status),
            tail.into_iter().rev().collect::<Vec<_>>().join("\n")
        );
    }
    if !usable() {
        bail!(
            "the logger's environment {} does not import iceoryx2 and rerun",
            dir.display()
        );
    }
    eprintln!("[mpl] the logger's Python environment is ready");
    Ok(())
}

/// With `logger.serve`, both ports of the live view can be bound on 127.0.0.1 (checked again
/// by the sidecar before it reports ready); the error names the key.
pub fn live_ports_free(l: &mpl_config::launch_file::LoggerSection) -> Result<(), String> {
    if !l.serve {
        return Ok(());
    }
    let address = mpl_config::launch_file::LIVE_ADDRESS;
    for (key, port) in [
        ("logger.grpc_port", l.grpc_port),
        ("logger.web_port", l.web_port),
    ] {
        if let Err(e) = std::net::TcpListener::bind((address, port)) {
            return Err(format!(
                "{key} = {port}: {address}:{port} cannot be bound ({e}); another viewer or run \
                 serves there: choose another port (--set {key}=N)"
            ));
        }
    }
    Ok(())
}
