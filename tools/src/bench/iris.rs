//! `mpl bench iris`: our IRIS beside Drake's (the peer script `shared/peers/iris/iris_peer.py`)
//! in the same run, on the two peer scenes and on generated sites: median wall time of the
//! IRIS call alone, iterations, faces, log-volume, and the speed ratio.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::Context;
use serde_json::Value;

use crate::iris::{load, measure, IrisArgs};

/// Environment variable naming the Python that has drake==1.58.0.
pub const PEER_PYTHON_ENV: &str = "MPL_IRIS_PEER_PYTHON";

fn peer_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/peers/iris")
}

/// Runs the peer on `scene`; its JSON line, or why not.
fn peer(python: &Path, scene: &Path, repeat: usize) -> Result<Value, String> {
    let script = peer_dir().join("iris_peer.py");
    let out = Command::new(python)
        .arg(&script)
        .arg(scene)
        .args(["--repeat", &repeat.to_string()])
        .output()
        .map_err(|e| format!("cannot start {}: {e}", python.display()))?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        return Err(format!(
            "{} {} failed ({}): {}",
            python.display(),
            script.display(),
            out.status,
            err.lines().last().unwrap_or("")
        ));
    }
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .rev()
        .find_map(|l| serde_json::from_str(l).ok())
        .ok_or_else(|| "the peer printed no JSON line".to_string())
}

/// `mpl bench iris`.
pub fn run(
    peer_python: Option<PathBuf>,
    repeat: usize,
    site_seeds: &[u64],
    no_peer: bool,
) -> anyhow::Result<i32> {
    let python = peer_python.or_else(|| std::env::var_os(PEER_PYTHON_ENV).map(PathBuf::from));
    if python.is_none() && !no_peer {
        eprintln!(
            "error: the Drake peer's Python is missing: give --peer-python or set {PEER_PYTHON_ENV} \
             (a Python with drake==1.58.0, see shared/peers/iris/README.md), or --no-peer to time \
             mpl alone"
        );
        return Ok(1);
    }
    let python = python.filter(|_| !no_peer);
    let tmp = std::env::temp_dir().join(format!("mpl-bench-iris-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).with_context(|| format!("cannot create {}", tmp.display()))?;
    let mut scenes: Vec<(String, PathBuf)> = ["scene_small_20.json", "scene_large_200.json"]
        .iter()
        .map(|n| (n.trim_end_matches(".json").to_string(), peer_dir().join(n)))
        .collect();
    for seed in site_seeds {
        let path = tmp.join(format!("site_{seed}.json"));
        mpl_physics::site::generate(*seed)
            .save(&path)
            .with_context(|| format!("writing {}", path.display()))?;
        scenes.push((format!("site seed {seed}"), path));
    }
    println!(
        "| scene | boxes | mpl s | Drake s | Drake / mpl | iterations mpl / Drake | faces mpl / Drake | log_volume mpl | log_volume Drake | same region |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let mut mismatches = 0;
    for (name, path) in &scenes {
        let args = IrisArgs {
            scene: path.clone(),
            dump_region: None,
            repeat,
            relative_threshold: None,
            absolute_threshold: None,
            iteration_limit: None,
            keep_seed: false,
        };
        let (problem, options) = load(&args)?.map_err(anyhow::Error::msg)?;
        let (region, seconds) = measure(&problem, &options, repeat)?;
        let ours = format!("| {name} | {} | {seconds:.5} |", problem.boxes.len());
        let Some(python) = &python else {
            println!(
                "{ours} - | - | {} / - | {} / - | {:.5} | - | - |",
                region.iterations,
                region.faces(),
                region.log_volume()
            );
            continue;
        };
        match peer(python, path, repeat) {
            Ok(v) => {
                let ds = v["seconds"].as_f64().unwrap_or(f64::NAN);
                let di = v["iterations"].as_u64();
                let df = v["faces"].as_u64();
                let dl = v["log_volume"].as_f64().unwrap_or(f64::NAN);
                let same = di == Some(u64::from(region.iterations))
                    && df == Some(region.faces() as u64)
                    && (dl - region.log_volume()).abs() <= 1e-4;
                mismatches += usize::from(!same);
                let show = |x: Option<u64>| x.map_or("?".to_string(), |x| x.to_string());
                println!(
                    "{ours} {ds:.5} | {:.1}x | {} / {} | {} / {} | {:.5} | {dl:.5} | {} |",
                    ds / seconds,
                    region.iterations,
                    show(di),
                    region.faces(),
                    show(df),
                    region.log_volume(),
                    if same { "yes" } else { "NO" }
                );
            }
            Err(e) => {
                eprintln!("peer on {name}: {e}");
                println!(
                    "{ours} peer failed | - | {} / - | {} / - | {:.5} | - | - |",
                    region.iterations,
                    region.faces(),
                    region.log_volume()
                );
                mismatches += 1;
            }
        }
    }
    println!();
    println!(
        "seconds: median of {repeat} calls of the IRIS function alone (mpl: `mpl_planner::iris::iris`; \
         Drake 1.58.0: `Iris()` timed by iris_peer.py --repeat {repeat}); same region: equal \
         iterations and faces, log-volumes within 1e-4."
    );
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(if mismatches == 0 { 0 } else { 1 })
}
