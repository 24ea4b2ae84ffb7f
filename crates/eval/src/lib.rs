//! `mpl eval`: the paper's experiments through the real pipeline. A model per method
//! (trained or reused), the offline loss after k updates, then one search mission per
//! (method, test user) through the multi-process pipeline in lockstep (one launch per method
//! and site, users served one after another), statistics, `report.md`, `results.json` and
//! PNG figures (spec/mpl.md section 6). Also the in-process pipeline `mpl simulate` runs
//! ([`simulate`]), which the in-process missions of `mpl eval --inproc` fly.

mod figures;
mod findings;
pub mod font;
mod methods;
mod missions;
mod models;
mod offline;
mod report;
pub mod simulate;
pub mod stats;
mod users;

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::Args;

/// Options of `mpl eval`.
#[derive(Args, Debug, Clone)]
pub struct EvalArgs {
    /// Test users from this user file (spec/mpl.md section 3) instead of sampled ones.
    #[arg(long, conflicts_with = "test_users")]
    pub users: Option<PathBuf>,
    /// Sampled test users (the oracle's test split), as evenly over the three types as the
    /// count allows.
    #[arg(long, default_value_t = 30)]
    pub test_users: usize,
    /// Pass over the first K sampled users of each type (a user set disjoint from any run of
    /// at most K users per type, e.g. `--test-users 300 --skip-users 100`).
    #[arg(long, default_value_t = 0, conflicts_with = "users")]
    pub skip_users: usize,
    /// Methods, comma separated: maml, fomaml, reptile, pooled, pooled-tuned, scratch, and
    /// issue 24's maml-online, metasgd, metasgd-online and the `-sit` variants (per-situation
    /// buffer) of maml, reptile, maml-online, metasgd, metasgd-online.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "maml,reptile,metasgd-online,pooled"
    )]
    pub methods: Vec<String>,
    /// Generated sites the missions are spread over (user i flies site i mod K).
    #[arg(long, default_value_t = 1)]
    pub sites: usize,
    /// Seed of the test users, the sites (seed + k) and the world.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output folder (default runs/eval-<time>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Run every mission in this one process (the same libraries, no IPC).
    #[arg(long)]
    pub inproc: bool,
    /// The most ticks a mission flies (0.05 s each); it ends earlier once every target of
    /// the site has been visited.
    #[arg(long, default_value_t = 4000)]
    pub ticks: u64,
    /// The launch file the eval's launch files are based on (its scenario, physics, oracle
    /// settings; the services are the eval's own).
    #[arg(long, default_value = "launch.toml")]
    pub launch: PathBuf,
    /// Folder of `<algo>.safetensors`: reused when their training settings match, trained
    /// there when missing.
    #[arg(long, default_value = "models")]
    pub models: PathBuf,
    /// Outer steps of a model that must be trained.
    #[arg(long, default_value_t = 20_000)]
    pub train_steps: usize,
    /// Sampled training users of a model that must be trained.
    #[arg(long, default_value_t = 20_000)]
    pub train_users: usize,
    /// Seed of the training data and of the training.
    #[arg(long, default_value_t = 0)]
    pub train_seed: u64,
    /// Skip the figures (report and results only).
    #[arg(long)]
    pub no_figures: bool,
    /// Record every mission of the pipeline: the recorder and the logger run beside the
    /// services and keep one `mission-<index>-<user>.mcap` and `.rrd` per mission in the
    /// launch's run directory (not with --inproc).
    #[arg(long, conflicts_with = "inproc")]
    pub record: bool,
}

pub use methods::METHODS;

/// Runs `mpl eval`; returns the exit code (2: bad input, refused before anything ran).
pub fn run(a: &EvalArgs) -> anyhow::Result<i32> {
    let started = Instant::now();
    let plan = match users::Plan::check(a) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e:#}");
            return Ok(2);
        }
    };
    let out = a.out.clone().unwrap_or_else(|| {
        let stamp = chrono::Local::now().format("%Y%m%d-%H%M%S");
        PathBuf::from("runs").join(format!("eval-{stamp}"))
    });
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let out = std::fs::canonicalize(&out)?;
    let users = plan.write_users(&out)?;
    eprintln!(
        "[mpl eval] {} users ({}), methods {}, {} site(s), missions of at most {} ticks -> {}",
        users.len(),
        users::by_type(&users),
        plan.methods.join(","),
        a.sites,
        a.ticks,
        out.display()
    );
    let trained = models::prepare(a, &plan, &users, &out)?;
    let t_models = started.elapsed().as_secs_f64();
    let offline = offline::table(&trained, &users, plan.family);
    let t_online = Instant::now();
    let runs = missions::run_all(a, &plan, &trained, &users, &out)?;
    let online_s = t_online.elapsed().as_secs_f64();
    let results = report::results(a, &plan, &trained, &offline, &runs, &users);
    let figures = if a.no_figures {
        Vec::new()
    } else {
        figures::draw(&plan, &trained, &offline, &results, &users, &out, a)?
    };
    // results.json holds what was measured only (the in-process and the multi-process run
    // must write the same file); the times go beside it.
    let timing = serde_json::json!({
        "mode": if a.inproc { "inproc" } else { "multi-process" },
        "models": trained.files(),
        "missions": runs.len(), "models_s": t_models, "online_s": online_s,
        "total_s": started.elapsed().as_secs_f64(),
        "machine": mpl_launcher::latency::machine(),
    });
    mpl_config::run_dir::write_json(&out.join("results.json"), &results)?;
    mpl_config::run_dir::write_json(&out.join("run.json"), &timing)?;
    let md = report::markdown(&results, &timing, &figures);
    mpl_config::run_dir::write_atomic(&out.join("report.md"), md.as_bytes())?;
    eprintln!(
        "[mpl eval] {} missions in {:.1} s (models {:.1} s); report {}",
        runs.len(),
        started.elapsed().as_secs_f64(),
        t_models,
        out.join("report.md").display()
    );
    Ok(0)
}
