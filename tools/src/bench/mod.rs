//! `mpl bench`: measured comparisons (not tests).

use clap::Subcommand;

mod all;
mod browser;
mod console;
mod flocking;
mod hosts;
mod iris;
mod learner;
mod physics;
mod pipeline;
mod quadrotor;
mod trace;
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
    /// Per-hop latency of a real-time run (event wakeup) beside the raw iceoryx2 round trip / 2.
    Latency {
        /// The launch file.
        #[arg(default_value = "launch.toml")]
        file: std::path::PathBuf,
        /// Seconds of real time (at 20 Hz).
        #[arg(long, default_value_t = 60.0)]
        seconds: f64,
        /// Round trips of the raw baseline.
        #[arg(long, default_value_t = 20000)]
        iterations: u64,
        /// Extra launch overrides (section.key=value, repeatable).
        #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
        sets: Vec<String>,
    },
    /// A person's answer at the console, in headless Chromium: from the Enter key to the
    /// instruction published, to the learner's Ĥ updated, to that Ĥ shown on the page.
    Console {
        /// Answers (one per instruction period).
        #[arg(long, default_value_t = 30)]
        periods: u64,
    },
    /// Lockstep pipeline rate (ticks/s) with event wakeup and busy polling.
    Lockstep {
        /// The launch file.
        #[arg(default_value = "launch.toml")]
        file: std::path::PathBuf,
        /// Ticks per run.
        #[arg(long, default_value_t = 2000)]
        ticks: u64,
        /// Runs per configuration (the median is reported).
        #[arg(long, default_value_t = 3)]
        runs: usize,
        /// Team sizes (repeatable).
        #[arg(long = "robots", default_value = "5")]
        robots: Vec<u32>,
    },
    /// IRIS beside Drake's (shared/peers/iris) on the peer scenes and generated sites.
    /// Lockstep ticks/s with tracing (run.trace) on and off, alternating runs in one invocation.
    Trace {
        /// The launch file.
        #[arg(default_value = "launch.toml")]
        file: std::path::PathBuf,
        /// Ticks per run.
        #[arg(long, default_value_t = 2000)]
        ticks: u64,
        /// Runs of each setting per row (medians of 5 wander by ±5 % on a 2-vCPU guest).
        #[arg(long, default_value_t = 10)]
        pairs: usize,
    },
    Iris {
        /// A Python with drake==1.58.0 (default: $MPL_IRIS_PEER_PYTHON).
        #[arg(long)]
        peer_python: Option<std::path::PathBuf>,
        /// IRIS calls per scene and program (the median is reported).
        #[arg(long, default_value_t = 10)]
        repeat: usize,
        /// Seeds of the generated sites (comma separated).
        #[arg(long, value_delimiter = ',', default_value = "1,2,3")]
        site_seeds: Vec<u64>,
        /// Time mpl alone (no Drake).
        #[arg(long)]
        no_peer: bool,
    },
    /// Run every benchmark and rewrite the generated blocks of BENCHMARKS.md.
    All {
        /// The file to rewrite.
        #[arg(long, default_value = "BENCHMARKS.md")]
        file: std::path::PathBuf,
        /// Only these benchmarks (repeatable).
        #[arg(long)]
        only: Vec<String>,
        /// List the benchmarks and their commands without running them.
        #[arg(long)]
        dry_run: bool,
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
    /// Two hosts of this machine (network namespaces, as root) beside one host: lockstep
    /// ticks/s, the cross-host state hop beside zenoh's own round trip / 2.
    Hosts {
        /// The launch file.
        #[arg(default_value = "launch.toml")]
        file: std::path::PathBuf,
        /// Ticks per run.
        #[arg(long, default_value_t = 1000)]
        ticks: u64,
        /// Run pairs (one host, two hosts).
        #[arg(long, default_value_t = 3)]
        runs: usize,
    },
    /// One end of the zenoh baseline of `mpl bench hosts` (started by it).
    #[command(hide = true)]
    ZenohPeer {
        /// ping or pong.
        #[arg(long)]
        role: String,
        /// Endpoint to listen on.
        #[arg(long)]
        listen: String,
        /// Endpoint to connect to.
        #[arg(long)]
        connect: String,
        /// Payload bytes.
        #[arg(long)]
        size: usize,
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
        BenchCmd::Iris {
            peer_python,
            repeat,
            site_seeds,
            no_peer,
        } => iris::run(peer_python, repeat, &site_seeds, no_peer),
        BenchCmd::Quadrotor { steps, reps } => quadrotor::run(steps, reps),
        BenchCmd::Flocking { reps } => flocking::run(reps),
        BenchCmd::Console { periods } => console::run(periods),
        BenchCmd::Latency {
            file,
            seconds,
            iterations,
            sets,
        } => pipeline::latency(&file, seconds, iterations, &sets),
        BenchCmd::Lockstep {
            file,
            ticks,
            runs,
            robots,
        } => pipeline::lockstep(&file, ticks, runs, &robots),
        BenchCmd::Trace { file, ticks, pairs } => trace::run(&file, ticks, pairs),
        BenchCmd::All {
            file,
            only,
            dry_run,
        } => all::run(&file, &only, dry_run),
        BenchCmd::Physics { scale, site_seed } => physics::run(scale, site_seed),
        BenchCmd::EchoPeer { case, size, run_id } => transport::echo_peer(&case, size, &run_id),
        BenchCmd::Hosts { file, ticks, runs } => hosts::run(&file, ticks, runs),
        BenchCmd::ZenohPeer {
            role,
            listen,
            connect,
            size,
        } => hosts::zenoh_peer(&role, &listen, &connect, size),
    }
}
