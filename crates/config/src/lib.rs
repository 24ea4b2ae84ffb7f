//! The configuration layer: the launch file (parsed, validated, converted into each node
//! core's typed settings), the service registry, and the run directory's layout.

pub mod launch_file;
pub mod registry;
pub mod run_dir;
