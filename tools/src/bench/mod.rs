//! `mpl bench`: measured comparisons (not tests).

use clap::Subcommand;

mod transport;

/// Benchmarks.
#[derive(Subcommand)]
pub enum BenchCmd {
    /// Round trip between two processes: runtime (event, busy poll), raw iceoryx2, Unix socket.
    Transport {
        /// Round trips per case.
        #[arg(long, default_value_t = 20000)]
        iterations: u64,
    },
    /// The echo side of the transport benchmark (started by `mpl bench transport`).
    #[command(hide = true)]
    EchoPeer {
        /// Case name.
        case: String,
        /// Payload bytes.
        size: usize,
        /// Run id.
        run_id: String,
    },
}

/// Runs a benchmark command.
pub fn run(cmd: BenchCmd) -> anyhow::Result<i32> {
    match cmd {
        BenchCmd::Transport { iterations } => transport::run(iterations),
        BenchCmd::EchoPeer { case, size, run_id } => transport::echo_peer(&case, size, &run_id),
    }
}
