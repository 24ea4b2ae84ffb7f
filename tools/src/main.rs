//! `mpl`: the one executable of the MPL system. It launches deployments, runs each pipeline
//! service as its own process, and inspects live runs.

mod bench;
mod doctor;
mod export;
mod introspect;
mod iris;
mod latency;
mod scene;
mod trace;
mod users;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use mpl_config::{launch_file, run_dir};
use mpl_eval::simulate;
use mpl_launcher::{replay, service};

/// Meta Preference Learning for human-supervised UAV teams.
#[derive(Parser)]
#[command(name = "mpl", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Start, supervise and stop every service of a launch file.
    Launch {
        /// The launch file.
        #[arg(default_value = "launch.toml")]
        file: PathBuf,
        /// Ticks to simulate (overrides run.ticks).
        #[arg(long)]
        ticks: Option<u64>,
        /// lockstep or realtime (overrides run.mode).
        #[arg(long)]
        mode: Option<String>,
        /// Run directory (default runs/<time>-<name>).
        #[arg(long)]
        run_dir: Option<PathBuf>,
        /// Override any key: --set section.key=value (repeatable).
        #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
        sets: Vec<String>,
        /// Start only this host's services of the launch file's [hosts] (and its tunnel to
        /// the others); start every host with the same file.
        #[arg(long)]
        host: Option<String>,
    },
    /// Publish a recording back into a fresh run (physics replaced by the recording; the
    /// services whose topics are not replayed run live and are compared with it).
    Replay {
        /// The recording (`recording.mcap` of a run directory).
        file: PathBuf,
        /// Pace: X times the recorded tick rate; 0 = as fast as the services take it
        /// (default: 0 for a lockstep recording, 1 for a real-time one).
        #[arg(long)]
        speed: Option<f64>,
        /// Topics to publish from the recording, comma separated (default: scene,state, what
        /// physics published); the services that publish them are not started, every other
        /// one runs live and is compared with the recording.
        #[arg(long, value_delimiter = ',')]
        only: Option<Vec<String>>,
        /// Run directory (default runs/<time>-<name>-replay).
        #[arg(long)]
        run_dir: Option<PathBuf>,
    },
    /// Write a recording as JSON messages with JSON Schemas (one per message type, from the
    /// schema's layout) for Foxglove and other MCAP tools: times, sequence numbers and the
    /// run's metadata as recorded.
    Export {
        /// The recording (`recording.mcap` of a run directory).
        file: PathBuf,
        /// The MCAP file to write (replaced if it exists; written whole or not at all).
        #[arg(long)]
        out: PathBuf,
    },
    /// Run one pipeline service (started by `mpl launch`).
    Service {
        /// The built-in service (a user's own node runs its own command).
        #[arg(value_parser = built_in_services())]
        name: String,
        /// The run directory.
        #[arg(long)]
        run_dir: PathBuf,
        /// The run id.
        #[arg(long)]
        run_id: String,
        /// Folder of the original launch file (default: the run directory).
        #[arg(long)]
        base_dir: Option<PathBuf>,
    },
    /// Check this machine for what runs need (shared memory, permissions, stale files,
    /// Python for the logger, the default model) and say what to fix.
    Doctor {
        /// Remove stale files left by launchers that did not exit cleanly.
        #[arg(long)]
        fix: bool,
        /// The launch file to check.
        #[arg(long, default_value = "launch.toml")]
        launch: PathBuf,
    },
    /// List the topics of a live run: publishers, subscribers, message type.
    Topics {
        /// Run id (default: the only live run).
        #[arg(long)]
        run: Option<String>,
    },
    /// Print messages of a topic of a live run as JSON lines.
    Echo {
        /// Topic name (state, command, health, ...).
        topic: String,
        /// Stop after this many messages.
        #[arg(long)]
        count: Option<u64>,
        /// Run id (default: the only live run).
        #[arg(long)]
        run: Option<String>,
    },
    /// Measure the publication rate of a topic of a live run.
    Hz {
        /// Topic name.
        topic: String,
        /// Seconds to measure (default: until Ctrl-C).
        #[arg(long)]
        seconds: Option<f64>,
        /// Run id (default: the only live run).
        #[arg(long)]
        run: Option<String>,
    },
    /// Run a launch file's lockstep episode in this one process (same libraries, no IPC) and
    /// print the final state as JSON.
    Simulate {
        /// The launch file.
        #[arg(default_value = "launch.toml")]
        file: PathBuf,
        /// Override any key: --set section.key=value (repeatable).
        #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
        sets: Vec<String>,
    },
    /// Meta-train (or train a baseline) preference model and save its weights.
    Train(mpl_train::TrainArgs),
    /// Print the learner's golden vectors (the fields of the JAX peer's `golden` event).
    Golden,
    /// The paper's experiments through the pipeline: models, offline loss table, a mission
    /// per (method, user), report.md, results.json and figures (`mpl eval offline`: the
    /// loss table alone).
    #[command(args_conflicts_with_subcommands = true)]
    Eval {
        #[command(subcommand)]
        what: Option<EvalCmd>,
        #[command(flatten)]
        args: mpl_eval::EvalArgs,
    },
    /// Earthquake sites: generate a scene file, check and draw one.
    Scene {
        #[command(subcommand)]
        what: scene::SceneCmd,
    },
    /// Simulated users: sample a user file, check a hand-written one.
    Users {
        #[command(subcommand)]
        what: users::UsersCmd,
    },
    /// Schema tools.
    Schema {
        #[command(subcommand)]
        what: SchemaCmd,
    },
    /// Print the latency table of a finished run (from its latency.json); --png plots it.
    Latency {
        /// The run directory.
        run_dir: PathBuf,
        /// Also draw the percentile distribution of every hop to this PNG file.
        #[arg(long)]
        png: Option<PathBuf>,
    },
    /// Write a run's timeline (trace.json, Chrome trace-event format) again from its spans,
    /// all of it or a window of ticks.
    Trace {
        /// The run directory.
        run_dir: PathBuf,
        /// Only the spans of ticks A to B (inclusive), e.g. 100..200.
        #[arg(long, value_name = "A..B")]
        ticks: Option<String>,
        /// Where to write it (default: RUN_DIR/trace.json, or RUN_DIR/trace-A-B.json).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// IRIS convex free region around a scene's seed (one JSON line, as the Drake peer).
    Iris(iris::IrisArgs),
    /// Benchmarks (results go to BENCHMARKS.md by hand or script).
    Bench {
        #[command(subcommand)]
        what: bench::BenchCmd,
    },
}

#[derive(Subcommand)]
enum EvalCmd {
    /// Loss after 0, 1, 2 and 5 updates on the test users, per method, support and protocol.
    Offline(mpl_train::EvalArgs),
}

#[derive(Subcommand)]
enum SchemaCmd {
    /// Print the ctypes mirror of the schema (for the Python logger).
    Python {
        /// Write to this file instead of standard output.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Print the schema hash.
    Hash,
    /// Print every type, size, alignment and field offset.
    Layout,
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .with_writer(|| LossyStderr(std::io::stderr()))
        .init();
    // Every subcommand that plans (simulate, eval, the planner service, bench) calls LAPACK on
    // tiny matrices: OpenBLAS's worker threads would only spin beside it.
    mpl_planner::openblas::one_thread_unless_set();
    let cli = Cli::parse();
    if cli.command.only_prints() {
        exit_quietly_when_stdout_closes();
    }
    let result = match cli.command {
        Cmd::Launch {
            file,
            ticks,
            mode,
            run_dir,
            sets,
            host,
        } => mpl_launcher::launch(mpl_launcher::LaunchArgs {
            file,
            ticks,
            mode,
            run_dir,
            sets,
            host,
        }),
        Cmd::Service {
            name,
            run_dir,
            run_id,
            base_dir,
        } => {
            let base_dir = base_dir.unwrap_or_else(|| run_dir.clone());
            service::run(
                &name,
                &service::ServiceArgs {
                    run_dir,
                    run_id,
                    base_dir,
                },
            )
            .map(|()| 0)
        }
        Cmd::Doctor { fix, launch } => doctor::run(fix, &launch),
        Cmd::Replay {
            file,
            speed,
            only,
            run_dir,
        } => replay::replay(replay::ReplayArgs {
            file,
            speed,
            only,
            run_dir,
        }),
        Cmd::Export { file, out } => export::run(&file, &out),
        Cmd::Topics { run } => introspect::topics(run.as_deref()),
        Cmd::Echo { topic, count, run } => introspect::echo(&topic, count, run.as_deref()),
        Cmd::Hz {
            topic,
            seconds,
            run,
        } => introspect::hz(&topic, seconds, run.as_deref()),
        Cmd::Simulate { file, sets } => simulate(&file, &sets),
        Cmd::Scene { what } => scene::run(what),
        Cmd::Users { what } => users::run(what),
        Cmd::Train(a) => mpl_train::train_cmd(&a),
        Cmd::Golden => mpl_train::golden_cmd(),
        Cmd::Eval {
            what: Some(EvalCmd::Offline(a)),
            ..
        } => mpl_train::eval_cmd(&a),
        Cmd::Eval { what: None, args } => mpl_eval::run(&args),
        Cmd::Schema { what } => schema(what),
        Cmd::Latency { run_dir, png } => latency::run(&run_dir, png.as_deref()),
        Cmd::Trace {
            run_dir,
            ticks,
            out,
        } => trace::run(&run_dir, ticks.as_deref(), out),
        Cmd::Iris(a) => iris::run(&a),
        Cmd::Bench { what } => bench::run(what),
    };
    match result {
        Ok(code) => ExitCode::from(code.clamp(0, 255) as u8),
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}

/// Standard error for log lines, whose write errors are dropped: a service whose log is on a
/// full disk must not panic in the logger (tracing-subscriber reports a failed write with
/// `eprintln!`, which panics) but fail with its own error.
struct LossyStderr(std::io::Stderr);

impl std::io::Write for LossyStderr {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        Ok(self.0.write(buf).unwrap_or(buf.len()))
    }
    fn flush(&mut self) -> std::io::Result<()> {
        let _ = self.0.flush();
        Ok(())
    }
}

impl Cmd {
    /// Whether the subcommand holds no port, child process or half-written file when it prints
    /// (simulate's first-use model, scene, user and region files are written atomically
    /// before anything is printed), so that
    /// a closed stdout (`mpl latency RUN | head`) may end it at once.
    fn only_prints(&self) -> bool {
        matches!(
            self,
            Cmd::Latency { png: None, .. }
                | Cmd::Scene { .. }
                | Cmd::Users { .. }
                | Cmd::Iris(_)
                | Cmd::Schema { .. }
                | Cmd::Simulate { .. }
                | Cmd::Golden
                | Cmd::Eval {
                    what: Some(EvalCmd::Offline(_)),
                    ..
                }
        )
    }
}

/// Restores the default SIGPIPE action (Rust ignores it, so `println!` into a closed pipe
/// panics): the process ends as `head`'s other writers do.
fn exit_quietly_when_stdout_closes() {
    // SAFETY: `signal` only changes this process's disposition of SIGPIPE; no handler runs.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

/// The built-in services of the registry, each with what it reads and publishes.
fn built_in_services() -> clap::builder::PossibleValuesParser {
    let topics = |ts: &[mpl_schema::Topic]| ts.iter().map(|t| t.name()).collect::<Vec<_>>();
    clap::builder::PossibleValuesParser::new(mpl_config::registry::BUILT_IN.iter().map(|s| {
        let reads = match s.inputs.len() == mpl_schema::Topic::ALL.len() {
            true => vec!["every topic"],
            false => topics(s.inputs),
        };
        let mut help = format!("{} (reads {}", s.about, reads.join(", "));
        if !s.outputs.is_empty() {
            help.push_str(&format!("; publishes {}", topics(s.outputs).join(", ")));
        }
        help.push(')');
        clap::builder::PossibleValue::new(s.name).help(help)
    }).chain([clap::builder::PossibleValue::new(mpl_launcher::hosts::TUNNEL).help(
        "this host's tunnel to the other hosts of the run (mpl launch --host; relays every topic)",
    )]))
}

fn simulate(file: &std::path::Path, sets: &[String]) -> anyhow::Result<i32> {
    let loaded = match launch_file::load(file, sets) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(2);
        }
    };
    if loaded.has("learner") {
        // As `mpl launch` does: a missing model is trained on first use.
        mpl_train::ensure_model(&loaded)?;
    }
    let sim = simulate::simulate(&loaded)?;
    let oracle = sim.supervisor.as_ref().map(mpl_nodes::oracle::report);
    let order = sim
        .flocking
        .as_ref()
        .map(mpl_nodes::flocking::FlockingNode::order);
    let world = &sim.world;
    println!(
        "{}",
        serde_json::json!({
            "ticks": world.tick(),
            "final_state": mpl_nodes::physics::final_state_json(world),
            "mission": mpl_nodes::physics::mission_json(world),
            "oracle": oracle,
            "flocking": order,
        })
    );
    Ok(0)
}

fn schema(what: SchemaCmd) -> anyhow::Result<i32> {
    match what {
        SchemaCmd::Python { out } => {
            let text = mpl_schema::python::mirror();
            match out {
                Some(path) => run_dir::write_atomic(&path, text.as_bytes())?,
                None => print!("{text}"),
            }
        }
        SchemaCmd::Hash => println!("{}", mpl_schema::schema_hash()),
        SchemaCmd::Layout => print!("{}", mpl_schema::layout::canonical_text()),
    }
    Ok(0)
}
