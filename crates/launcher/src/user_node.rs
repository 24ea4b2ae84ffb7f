//! Starting a user's own node (`[services.NAME] command = [...]`): its program, run from the
//! launch file's folder, with the run in its environment. The Python side of the runtime
//! (`transport.RunEnv`) reads these variables; a node in another language reads them itself.
//!
//! | variable | value |
//! |---|---|
//! | `MPL_NODE_NAME` | the node's name (its health notices carry it) |
//! | `MPL_RUN_ID`, `MPL_RUN_DIR` | the run |
//! | `MPL_IOX_PREFIX`, `MPL_IOX_ROOT` | the run's iceoryx2 prefix and root directory |
//! | `MPL_TOPIC_SETTINGS` | JSON: every topic's iceoryx2 settings |
//! | `MPL_SCHEMA_HASH` | the schema hash every service carries |
//! | `MPL_TICK_S`, `MPL_MODE`, `MPL_WAKEUP` | the control period, `lockstep` / `realtime`, `event` / `busy-poll` |
//! | `MPL_INPUTS`, `MPL_OUTPUTS` | its topics, comma separated |
//! | `PYTHONPATH` | the runtime's Python modules (`transport`, `mpl_schema`) first |

use std::path::Path;
use std::process::Command;

use anyhow::Context;
use mpl_runtime::RunSpec;

use super::sidecar;
use mpl_config::launch_file::Loaded;
use mpl_config::registry::UserNode;

/// The argument that stands for the project's Python interpreter.
pub const PYTHON: &str = "{python}";

/// True when some user node of `loaded` runs the project's Python environment.
pub fn needs_python(loaded: &Loaded) -> bool {
    loaded
        .user_nodes
        .values()
        .any(|n| n.command.iter().any(|a| a == PYTHON))
}

/// The command that starts node `name` of run `spec`.
pub fn command(
    node: &UserNode,
    name: &str,
    run_dir: &Path,
    spec: &RunSpec,
    loaded: &Loaded,
) -> anyhow::Result<Command> {
    let python = sidecar::python();
    let arg = |a: &String| match a.as_str() {
        PYTHON => python.clone().into_os_string(),
        _ => a.into(),
    };
    let mut args = node.command.iter().map(arg);
    let program = args.next().context("the node's command is empty")?;
    let mut cmd = Command::new(program);
    cmd.args(args).current_dir(&loaded.base_dir);
    let modules = sidecar::install_app()?;
    let mut path = std::ffi::OsString::from(modules);
    if let Some(old) = std::env::var_os("PYTHONPATH").filter(|p| !p.is_empty()) {
        path.push(":");
        path.push(old);
    }
    // The node runs from the launch file's folder: give it the run directory absolute.
    let run_dir = std::path::absolute(run_dir).unwrap_or_else(|_| run_dir.to_path_buf());
    let names =
        |ts: &[mpl_schema::Topic]| ts.iter().map(|t| t.name()).collect::<Vec<_>>().join(",");
    cmd.env("PYTHONPATH", path)
        .env("PYTHONUNBUFFERED", "1")
        .env("MPL_NODE_NAME", name)
        .env("MPL_RUN_ID", &spec.run_id)
        .env("MPL_RUN_DIR", &run_dir)
        .env("MPL_IOX_PREFIX", spec.prefix())
        .env("MPL_IOX_ROOT", spec.root_dir())
        .env("MPL_TOPIC_SETTINGS", sidecar::topic_settings())
        .env("MPL_SCHEMA_HASH", mpl_schema::schema_hash())
        .env("MPL_TICK_S", loaded.file.run.tick_s.get_ref().to_string())
        .env("MPL_MODE", loaded.file.run.mode.name())
        .env("MPL_WAKEUP", spec.wakeup.name())
        .env("MPL_INPUTS", names(&node.inputs))
        .env("MPL_OUTPUTS", names(&node.outputs));
    Ok(cmd)
}
