//! `mpl bench`: measured comparisons (not tests).

use clap::Subcommand;

mod learner;
mod physics;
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
    /// The learner beside the JAX peer: online adaptation step latency, meta-training throughput.
    Learner {
        /// A peer `.npz` (peers/meta/mpl_data.py --family v1).
        #[arg(long)]
        data: std::path::PathBuf,
        /// Repetitions of the adaptation step.
        #[arg(long, default_value_t = 10000)]
        reps: usize,
        /// Outer steps per training method.
        #[arg(long, default_value_t = 2000)]
        steps: usize,
        /// A Python with the peer's JAX (omit to skip the peer).
        #[arg(long)]
        peer_python: Option<std::path::PathBuf>,
    },
    /// Point-mass physics + sensing on a generated site, agent-steps per CPU second for N = 5,
    /// 100, 1000 on one thread, grids against O(N²) brute-force sensing.
    Physics {
        /// Multiplies the ticks of every case.
        #[arg(long, default_value_t = 1.0)]
        scale: f64,
        /// Seed of the generated site.
        #[arg(long, default_value_t = 0)]
        site_seed: u64,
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
        BenchCmd::Learner {
            data,
            reps,
            steps,
            peer_python,
        } => learner::run(&data, reps, steps, peer_python),
        BenchCmd::Physics { scale, site_seed } => physics::run(scale, site_seed),
        BenchCmd::EchoPeer { case, size, run_id } => transport::echo_peer(&case, size, &run_id),
    }
}
