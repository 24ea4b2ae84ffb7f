//! `mpl iris`: one IRIS run on a scene file, printed as the Drake peer prints it
//! (`{"seconds", "iterations", "log_volume", "faces"}`), optionally dumping the region.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use mpl_planner::iris::{iris, Options, Problem, Region};
use serde_json::{json, Value};

/// Arguments of `mpl iris`.
#[derive(clap::Args, Debug, Clone)]
pub struct IrisArgs {
    /// The scene file (the IRIS peer's JSON; site files load too).
    pub scene: PathBuf,
    /// Write the polytope (A, b), the ellipsoid (C, d and Drake's ellipsoid_A = C^-1,
    /// ellipsoid_center) and the seed to this JSON file (atomically).
    #[arg(long, value_name = "FILE")]
    pub dump_region: Option<PathBuf>,
    /// Time this many IRIS calls and report the median.
    #[arg(long, default_value_t = 1)]
    pub repeat: usize,
    /// Override options.relative_termination_threshold.
    #[arg(long)]
    pub relative_threshold: Option<f64>,
    /// Override options.termination_threshold (absolute volume growth).
    #[arg(long)]
    pub absolute_threshold: Option<f64>,
    /// Override options.iteration_limit.
    #[arg(long)]
    pub iteration_limit: Option<u32>,
    /// Keep the seed inside the region (Drake's require_sample_point_is_contained).
    #[arg(long)]
    pub keep_seed: bool,
}

/// Most IRIS calls `--repeat` times.
pub const MAX_REPEAT: usize = 1000;
/// Most iterations `--iteration-limit` allows (the peer scenes need fewer than 10).
pub const MAX_ITERATIONS: u32 = 10_000;

/// The command-line values out of their ranges, as the message to print.
fn check_args(args: &IrisArgs) -> Result<(), String> {
    for (flag, v) in [
        ("--relative-threshold", args.relative_threshold),
        ("--absolute-threshold", args.absolute_threshold),
    ] {
        if let Some(x) = v.filter(|x| !(x.is_finite() && *x >= 0.0)) {
            return Err(format!(
                "{flag} {x} is not allowed; allowed: a finite number >= 0 (0: stop only when the \
                 ellipsoid stops growing)"
            ));
        }
    }
    if let Some(n) = args
        .iteration_limit
        .filter(|n| !(1..=MAX_ITERATIONS).contains(n))
    {
        return Err(format!(
            "--iteration-limit {n} is out of range; allowed 1..={MAX_ITERATIONS}"
        ));
    }
    if !(1..=MAX_REPEAT).contains(&args.repeat) {
        return Err(format!(
            "--repeat {} is out of range; allowed 1..={MAX_REPEAT}",
            args.repeat
        ));
    }
    Ok(())
}

/// A scene file and its options with the command-line overrides applied.
pub fn load(args: &IrisArgs) -> anyhow::Result<Result<(Problem, Options), String>> {
    if let Err(message) = check_args(args) {
        return Ok(Err(message));
    }
    let text = mpl_files::read_text_limited(&args.scene, mpl_files::SCENE_FILE_LIMIT)
        .with_context(|| format!("cannot read {}", args.scene.display()))?;
    let (problem, mut options) =
        match Problem::from_scene_json(&text, &args.scene.display().to_string()) {
            Ok(x) => x,
            Err(e) => return Ok(Err(e.to_string())),
        };
    if let Some(x) = args.relative_threshold {
        options.relative_termination_threshold = x;
    }
    if let Some(x) = args.absolute_threshold {
        options.termination_threshold = x;
    }
    if let Some(n) = args.iteration_limit {
        options.iteration_limit = n;
    }
    options.keep_seed |= args.keep_seed;
    Ok(Ok((problem, options)))
}

/// Runs IRIS `repeat` times (at least once); returns the region and the median wall time of
/// the `iris` call alone, s.
pub fn measure(
    problem: &Problem,
    options: &Options,
    repeat: usize,
) -> anyhow::Result<(Region, f64)> {
    let mut times = Vec::with_capacity(repeat.max(1));
    let mut region = None;
    for _ in 0..repeat.max(1) {
        let t0 = Instant::now();
        let r = iris(problem, options)?;
        times.push(t0.elapsed().as_secs_f64());
        region = Some(r);
    }
    times.sort_by(f64::total_cmp);
    let n = times.len();
    let median = if n % 2 == 1 {
        times[n / 2]
    } else {
        (times[n / 2 - 1] + times[n / 2]) / 2.0
    };
    let region = region.context("no IRIS run")?;
    Ok((region, median))
}

/// The JSON line of a run.
pub fn line(region: &Region, seconds: f64) -> Value {
    json!({
        "seconds": seconds,
        "iterations": region.iterations,
        "log_volume": region.log_volume(),
        "faces": region.faces(),
    })
}

fn rows(m: &nalgebra::DMatrix<f64>) -> Vec<Vec<f64>> {
    m.row_iter().map(|r| r.iter().copied().collect()).collect()
}

/// Writes the region as JSON to `path` atomically: a private temporary file beside it, then a
/// rename; on any error the temporary file is removed.
fn dump(path: &Path, region: &Region, seed: &[f64]) -> anyhow::Result<()> {
    let e = &region.ellipsoid;
    let drake_a = e
        .drake_a()
        .context("the ellipsoid's C is singular (no ellipsoid_A)")?;
    let value = json!({
        "A": rows(&region.a),
        "b": region.b.iter().collect::<Vec<_>>(),
        "C": rows(&e.c),
        "d": e.d.iter().collect::<Vec<_>>(),
        "ellipsoid_A": rows(&drake_a),
        "ellipsoid_center": e.d.iter().collect::<Vec<_>>(),
        "seed": seed,
        "iterations": region.iterations,
        "log_volume": region.log_volume(),
    });
    mpl_config::run_dir::write_json(path, &value)
}

/// `mpl iris`: exit code 0, or 2 for a scene file that cannot be used.
pub fn run(args: &IrisArgs) -> anyhow::Result<i32> {
    let (problem, options) = match load(args) {
        Ok(Ok(x)) => x,
        Ok(Err(message)) => {
            eprintln!("error: {message}");
            return Ok(2);
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            return Ok(2);
        }
    };
    let (region, seconds) = measure(&problem, &options, args.repeat)?;
    if let Some(path) = &args.dump_region {
        dump(path, &region, &problem.seed)?;
    }
    println!("{}", line(&region, seconds));
    Ok(0)
}
