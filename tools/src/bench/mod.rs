//! `mpl bench`: measured comparisons (not tests).

use clap::Subcommand;

mod flocking;
mod learner;
mod quadrotor;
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
    /// Rigid-body quadrotor vehicle-steps/s at 1 kHz (N = 1, 5, 100) beside the point mass.
    Quadrotor {
        /// Vehicle-steps per case and repetition.
        #[arg(long, default_value_t = 2_000_000)]
        steps: u64,
        /// Repetitions (the median is reported).
        #[arg(long, default_value_t = 3)]
        reps: usize,
    },
    /// One control update of the flocking law (200 buildings), N = 5, 100, 1000: neighbour
    /// grid against brute force.
    Flocking {
        /// Repetitions per case (the fastest is reported).
        #[arg(long, default_value_t = 200)]
        reps: usize,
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
        BenchCmd::Quadrotor { steps, reps } => quadrotor::run(steps, reps),
        BenchCmd::Flocking { reps } => flocking::run(reps),
        BenchCmd::EchoPeer { case, size, run_id } => transport::echo_peer(&case, size, &run_id),
    }
}
