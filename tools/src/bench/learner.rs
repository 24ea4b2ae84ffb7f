//! The learner against the JAX peer, in one run: one online adaptation step (1 SGD step on
//! 10 samples + a forward pass on one state) and meta-training throughput.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::Context;
use mpl_learner::dataset::Support;
use mpl_learner::train::{train, Precision};
use mpl_learner::{Algo, Batch, Mlp, TrainConfig};
use serde_json::{json, Value};

fn percentiles(mut us: Vec<f64>) -> (f64, f64, f64) {
    us.sort_by(f64::total_cmp);
    let at = |q: f64| us[((us.len() - 1) as f64 * q) as usize];
    (at(0.5), at(0.1), at(0.9))
}

/// Runs the peer with `args`; returns its JSON lines (empty when it cannot run).
fn peer(python: &Path, args: &[&str]) -> Vec<Value> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/peers/meta/mpl_jax.py");
    match Command::new(python).arg(&script).args(args).output() {
        Ok(o) if o.status.success() => String::from_utf8_lossy(&o.stdout)
            .lines()
            .filter_map(|l| serde_json::from_str(l).ok())
            .collect(),
        Ok(o) => {
            eprintln!(
                "peer failed: {}",
                String::from_utf8_lossy(&o.stderr)
                    .lines()
                    .last()
                    .unwrap_or("")
            );
            Vec::new()
        }
        Err(e) => {
            eprintln!("peer not run ({}): {e}", python.display());
            Vec::new()
        }
    }
}

/// `mpl bench learner`.
pub fn run(data: &Path, reps: usize, steps: usize, python: Option<PathBuf>) -> anyhow::Result<i32> {
    let set = mpl_train::data::load_npz(data).context("loading the benchmark data")?;
    let m = Mlp::paper();
    let p = m.glorot(0);
    let (d_in, d_out) = (set.d_in, set.d_out);
    let (xs, ys, _) = set.test.support(0, Support::Iid, d_in, d_out);
    let (xq, _, _) = set.test.query(0, d_in, d_out);
    let one = &xq[..d_in];
    // One online adaptation step: gradient on the 10-sample buffer, SGD, predict one state.
    let mut sink = 0.0;
    let mut times = Vec::with_capacity(reps);
    for i in 0..reps + 200 {
        let t0 = Instant::now();
        let g = m.grad(
            &p,
            &Batch {
                x: xs,
                y: ys,
                n: set.test.k,
            },
        );
        let adapted: Vec<f64> = p.iter().zip(&g).map(|(a, b)| a - 0.5 * b).collect();
        sink += m.forward(&adapted, one, 1)[0];
        if i >= 200 {
            times.push(t0.elapsed().as_secs_f64() * 1e6);
        }
    }
    let (med, p10, p90) = percentiles(times);
    println!(
        "{}",
        json!({"event": "latency", "what": "online_adapt_step", "impl": "rust-f64", "median_us": med, "p10_us": p10, "p90_us": p90, "reps": reps, "checksum": sink})
    );
    // The same step in f32.
    let f32s = |v: &[f64]| v.iter().map(|x| *x as f32).collect::<Vec<f32>>();
    let (p32, xs32, ys32, one32) = (f32s(&p), f32s(xs), f32s(ys), f32s(one));
    let mut sink32 = 0.0f32;
    let mut times = Vec::with_capacity(reps);
    for i in 0..reps + 200 {
        let t0 = Instant::now();
        let g = m.grad(
            &p32,
            &Batch {
                x: &xs32,
                y: &ys32,
                n: set.test.k,
            },
        );
        let adapted: Vec<f32> = p32.iter().zip(&g).map(|(a, b)| a - 0.5 * b).collect();
        sink32 += m.forward(&adapted, &one32, 1)[0];
        if i >= 200 {
            times.push(t0.elapsed().as_secs_f64() * 1e6);
        }
    }
    let (med32, p10_32, p90_32) = percentiles(times);
    println!(
        "{}",
        json!({"event": "latency", "what": "online_adapt_step", "impl": "rust-f32", "median_us": med32, "p10_us": p10_32, "p90_us": p90_32, "reps": reps, "checksum": sink32})
    );
    let mut ours = Vec::new();
    // MAML with f32 gradients (Adam and the weights in f64).
    let cfg = TrainConfig {
        algo: Algo::Maml,
        steps,
        eval_every: 0,
        precision: Precision::F32,
        ..TrainConfig::default()
    };
    let t0 = Instant::now();
    // The progress callback runs after every outer step: the gaps between calls are the
    // single steps, whose median is the peer's "median of single jitted steps" measure.
    let mut last = Instant::now();
    let mut step_us = Vec::with_capacity(steps);
    let _ = train(&m, &set, &cfg, |_| {
        let now = Instant::now();
        step_us.push((now - last).as_secs_f64() * 1e6);
        last = now;
    });
    let maml32 = steps as f64 / t0.elapsed().as_secs_f64();
    let (step_med, _, _) = percentiles(step_us.split_off(step_us.len().min(10)));
    let maml32_single = 1e6 / step_med;
    println!(
        "{}",
        json!({"event": "throughput", "what": "sustained", "impl": "rust-f32", "method": "maml", "steps": steps, "steps_per_s": maml32, "threads": rayon::current_num_threads()})
    );
    println!(
        "{}",
        json!({"event": "throughput", "what": "median_single_step", "impl": "rust-f32", "method": "maml", "steps": steps, "steps_per_s": maml32_single, "median_us": step_med, "threads": rayon::current_num_threads()})
    );
    for algo in [Algo::Maml, Algo::Fomaml, Algo::Reptile, Algo::Pooled] {
        let cfg = TrainConfig {
            algo,
            steps,
            eval_every: 0,
            ..TrainConfig::default()
        };
        let t0 = Instant::now();
        let _ = train(&m, &set, &cfg, |_| {});
        let sps = steps as f64 / t0.elapsed().as_secs_f64();
        println!(
            "{}",
            json!({"event": "throughput", "what": "sustained", "impl": "rust-f64", "method": algo.name(), "steps": steps, "steps_per_s": sps, "threads": rayon::current_num_threads()})
        );
        ours.push((algo.name(), sps));
    }
    let Some(py) = python else {
        println!("(no --peer-python: the JAX peer was not run)");
        return Ok(0);
    };
    let data_s = data.display().to_string();
    let lat = peer(
        &py,
        &["latency", "--data", &data_s, "--reps", &reps.to_string()],
    );
    let thr = peer(
        &py,
        &[
            "throughput",
            "--data",
            &data_s,
            "--methods",
            "maml,fomaml,reptile,pooled",
        ],
    );
    // The peer's own training loop (one jitted step per outer step, as its `train-eval`
    // trains, validating every 1,000 steps): the "sustained" figure; its `train_s`
    // leaves out the validations.
    let steps_s = steps.to_string();
    let trained = peer(
        &py,
        &[
            "train-eval",
            "--data",
            &data_s,
            "--methods",
            "maml",
            "--steps",
            &steps_s,
        ],
    );
    for v in lat
        .iter()
        .chain(&thr)
        .filter(|v| v["event"] == "latency" || v["event"] == "throughput")
    {
        println!("{v}");
    }
    let jax_train = trained
        .iter()
        .find(|v| v["event"] == "train" && v["method"] == "maml")
        .and_then(|v| v["steps_per_s"].as_f64());
    if let Some(j) = jax_train {
        println!(
            "{}",
            json!({"event": "throughput", "what": "training_loop", "impl": "jax", "method": "maml", "steps": steps, "steps_per_s": j})
        );
    }
    let jax_lat = lat
        .iter()
        .find(|v| {
            v["event"] == "latency" && v["what"] == "online_adapt_step" && v["impl"] == "jax-jit"
        })
        .and_then(|v| v["median_us"].as_f64());
    println!("\n| measure | Rust (f64) | JAX peer | ratio Rust/JAX |\n|---|---|---|---|");
    if let Some(j) = jax_lat {
        println!(
            "| online adaptation step, median µs, f64 | {med:.1} | {j:.1} | {:.2} |",
            med / j
        );
        println!(
            "| online adaptation step, median µs, f32 | {med32:.1} | {j:.1} | {:.2} |",
            med32 / j
        );
    }
    if let Some(t) = jax_train {
        println!("| maml outer steps/s, f32 gradients, sustained (both: the training loop, {steps} steps) | {maml32:.0} | {t:.0} | {:.2} |", maml32 / t);
    }
    if let Some(j) = thr
        .iter()
        .find(|v| {
            v["event"] == "throughput"
                && v["what"] == "meta_step_dispatched"
                && v["method"] == "maml"
        })
        .and_then(|v| v["steps_per_s"].as_f64())
    {
        println!("| maml outer steps/s, f32 gradients (Rust sustained, JAX median single jitted step) | {maml32:.0} | {j:.0} | {:.2} |", maml32 / j);
        println!("| maml outer steps/s, f32 gradients (both: median single step) | {maml32_single:.0} | {j:.0} | {:.2} |", maml32_single / j);
    }
    for (name, sps) in ours {
        let j = thr
            .iter()
            .find(|v| {
                v["event"] == "throughput"
                    && v["what"] == "meta_step_dispatched"
                    && v["method"] == name
            })
            .and_then(|v| v["steps_per_s"].as_f64());
        if let Some(j) = j {
            println!("| {name} outer steps/s (Rust sustained, JAX median single jitted step) | {sps:.0} | {j:.0} | {:.2} |", sps / j);
        }
    }
    Ok(0)
}
