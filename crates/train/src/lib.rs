//! `mpl train`, `mpl golden` and `mpl eval offline`: the learner's offline commands. This is
//! where the oracle's user model and the learner meet (the learner knows no users).

pub mod data;
pub mod flights;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context};
use clap::Args;
use mpl_learner::dataset::Support;
use mpl_learner::eval::{Evaluator, Protocol};
use mpl_learner::train::{train_with_steps, Progress};
use mpl_learner::{Algo, Mlp, Model, TaskKind, TaskSet, TrainConfig};
use mpl_oracle::Family;
use serde_json::json;

/// Where the data for training and evaluation come from.
#[derive(Args, Debug, Clone)]
pub struct DataArgs {
    /// A peer `.npz` (written by peers/meta/mpl_data.py).
    #[arg(long, conflicts_with = "users")]
    pub data: Option<PathBuf>,
    /// Sample this many training users from the oracle's user model instead.
    #[arg(long)]
    pub users: Option<usize>,
    /// States for sampled users: `synth` (the mpl-synth-1 sampler) or `flights` (a bank
    /// recorded from simulated flights over generated sites).
    #[arg(long, default_value = "synth")]
    pub states: String,
    /// Flights to record for `--states flights` (60 s each, a state every 0.25 s).
    #[arg(long, default_value_t = 40)]
    pub flights: usize,
    /// Task family of sampled users: v1 or v0.
    #[arg(long, default_value = "v1")]
    pub family: String,
    /// Seed of the sampled data.
    #[arg(long, default_value_t = 0)]
    pub data_seed: u64,
    /// Evaluate on the users of this user file (spec/mpl.md section 3) instead of sampled test
    /// users; their states are sampled.
    #[arg(long)]
    pub user_file: Option<PathBuf>,
}

/// Options of `mpl train`.
#[derive(Args, Debug, Clone)]
pub struct TrainArgs {
    /// maml, fomaml, reptile, metasgd, pooled or scratch.
    #[arg(long, default_value = "maml")]
    pub algo: String,
    /// Outer steps.
    #[arg(long, default_value_t = 20_000)]
    pub steps: usize,
    /// Inner and test-time step α.
    #[arg(long, default_value_t = 0.5)]
    pub alpha: f64,
    /// Seed of the initialisation and task order.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The weights file to write.
    #[arg(long, default_value = "models/maml.safetensors")]
    pub out: PathBuf,
    /// Precision of the gradient computations: f64 or f32 (weights are saved in f64).
    #[arg(long, default_value = "f64")]
    pub precision: String,
    /// Meta-training tasks: iid (the paper's) or online (sequential support from one or two
    /// situations, labelled by the instruction rule from the model's own prediction).
    #[arg(long, default_value = "iid")]
    pub tasks: String,
    /// The data.
    #[command(flatten)]
    pub data: DataArgs,
}

/// Loads or samples the task set.
pub fn task_set(d: &DataArgs) -> anyhow::Result<TaskSet> {
    let family = match d.family.as_str() {
        "v1" => Family::V1,
        "v0" => Family::V0,
        other => bail!("--family {other:?} is not allowed; allowed: v0, v1"),
    };
    // A lab's user file is checked first: a typo must not wait for the data to be built.
    let users = d
        .user_file
        .as_ref()
        .map(|f| mpl_oracle::load_users(f))
        .transpose()?;
    let states = states(d)?;
    let set = match &d.data {
        Some(path) => data::load_npz(path)?,
        None => sampled(d, family, &states),
    };
    Ok(match users {
        Some(users) => data::with_test_users(set, &users, d.data_seed, family, &states),
        None => set,
    })
}

/// The states a sampled task set is built over.
fn states(d: &DataArgs) -> anyhow::Result<data::States> {
    match d.states.as_str() {
        "synth" => Ok(data::States::Synth),
        "flights" => {
            if d.flights == 0 {
                bail!("--flights 0: record at least one flight");
            }
            let bank = flights::record(d.flights, d.data_seed)?;
            if bank.is_empty() {
                bail!("the flights recorded no state");
            }
            eprintln!(
                "[mpl] recorded {} states from {} flights (open {}, near obstacles {}, near targets {})",
                bank.len(),
                bank.flights,
                bank.by_situation[0].len(),
                bank.by_situation[1].len(),
                bank.by_situation[2].len()
            );
            Ok(data::States::Flights(bank))
        }
        other => bail!("--states {other:?} is not allowed; allowed: synth, flights"),
    }
}

fn sampled(d: &DataArgs, family: Family, states: &data::States) -> TaskSet {
    data::sample(
        d.data_seed,
        family,
        d.users.unwrap_or(20_000),
        200,
        30,
        states,
    )
}

fn algo(name: &str) -> anyhow::Result<Algo> {
    Algo::from_name(name).with_context(|| {
        format!(
            "unknown algorithm {name:?}; allowed: maml, fomaml, reptile, metasgd, pooled, scratch"
        )
    })
}

/// The meta-training task kind of `--tasks`.
pub fn task_kind(name: &str) -> anyhow::Result<TaskKind> {
    match name {
        "iid" => Ok(TaskKind::Iid),
        "online" => Ok(TaskKind::Online),
        other => bail!("--tasks {other:?} is not allowed; allowed: iid, online"),
    }
}

/// Trains one model with a progress bar and saves it; returns the model and the training time.
pub fn train_model(set: &TaskSet, cfg: &TrainConfig, out: &Path) -> anyhow::Result<(Model, f64)> {
    let mlp = Mlp::paper();
    let bar = indicatif::ProgressBar::new(cfg.steps as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "[train {prefix}] {bar:30} {pos}/{len} steps  {msg}  ({per_sec}, {eta} left)",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar.set_prefix(cfg.algo.name());
    let mut last_val = f64::NAN;
    let t0 = Instant::now();
    let (params, step_sizes) = train_with_steps(&mlp, set, cfg, |p: &Progress| {
        if let Some(v) = p.val_l2 {
            last_val = v;
        }
        if p.step.is_multiple_of(50) || p.step == cfg.steps {
            bar.set_position(p.step as u64);
            bar.set_message(format!(
                "loss {:.4}  val L2 after 2 steps {:.4}",
                p.loss, last_val
            ));
        }
    });
    bar.finish_and_clear();
    let secs = t0.elapsed().as_secs_f64();
    let meta = HashMap::from([
        ("algorithm".to_string(), cfg.algo.name().to_string()),
        ("alpha".to_string(), cfg.alpha.to_string()),
        ("inner_steps".to_string(), cfg.inner_steps.to_string()),
        ("reptile_k".to_string(), cfg.reptile_k.to_string()),
        ("outer_lr".to_string(), cfg.outer_lr.to_string()),
        ("meta_batch".to_string(), cfg.meta_batch.to_string()),
        ("steps".to_string(), cfg.steps.to_string()),
        ("seed".to_string(), cfg.seed.to_string()),
        ("tasks".to_string(), cfg.tasks.name().to_string()),
        ("data".to_string(), set.source.clone()),
    ]);
    let model = Model {
        mlp,
        params,
        meta,
        step_sizes,
    };
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    model.save(out)?;
    Ok((model, secs))
}

/// `mpl train`.
pub fn train_cmd(a: &TrainArgs) -> anyhow::Result<i32> {
    let cfg = TrainConfig {
        precision: match a.precision.as_str() {
            "f64" => mpl_learner::train::Precision::F64,
            "f32" => mpl_learner::train::Precision::F32,
            other => bail!("--precision {other:?} is not allowed; allowed: f64, f32"),
        },
        algo: algo(&a.algo)?,
        steps: a.steps,
        alpha: a.alpha,
        seed: a.seed,
        tasks: task_kind(&a.tasks)?,
        ..TrainConfig::default()
    };
    let mut set = task_set(&a.data)?;
    if cfg.tasks == TaskKind::Online {
        if a.data.data.is_some() {
            bail!("--tasks online samples its support sets: use it with sampled users, not --data");
        }
        if a.data.states != "synth" || a.data.user_file.is_some() {
            bail!("--tasks online is built over --states synth with sampled training users");
        }
        let family = if a.data.family == "v0" {
            Family::V0
        } else {
            Family::V1
        };
        data::add_online_support(&mut set, a.data.data_seed, family, &data::States::Synth);
    }
    let (model, secs) = train_model(&set, &cfg, &a.out)?;
    let (d_in, d_out) = (set.d_in, set.d_out);
    let (test, _) = Evaluator {
        mlp: &model.mlp,
        params: &model.params,
        split: &set.test,
        d_in,
        d_out,
        alpha: cfg.alpha,
        step_sizes: model.step_sizes.as_deref(),
    }
    .table(Support::Iid, Protocol::Labels);
    let (val, _) = Evaluator {
        mlp: &model.mlp,
        params: &model.params,
        split: &set.val,
        d_in,
        d_out,
        alpha: cfg.alpha,
        step_sizes: model.step_sizes.as_deref(),
    }
    .table(Support::Iid, Protocol::Labels);
    println!(
        "{}",
        json!({
            "event": "train", "method": cfg.algo.name(), "steps": cfg.steps, "train_s": secs,
            "steps_per_s": cfg.steps as f64 / secs.max(1e-9), "threads": rayon_threads(),
            "val_l2": val[2], "test_loss_after_steps": {"0": test[0], "1": test[1], "2": test[2], "5": test[3]},
            "out": a.out, "data": set.source,
        })
    );
    Ok(0)
}

fn rayon_threads() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
}

/// `mpl golden`: the peer's golden fields, from the same formula parameters and data.
pub fn golden_cmd() -> anyhow::Result<i32> {
    let g = mpl_learner::golden::golden();
    println!(
        "{}",
        json!({
            "event": "golden", "sizes": [20, 64, 64, 4], "alpha": 0.5,
            "support_loss": g.support_loss, "query_loss_before": g.query_loss_before,
            "query_loss_after_1_step": g.query_loss_after_1_step,
            "inner_grad_norm": g.inner_grad_norm, "inner_grad_first8": g.inner_grad_first8,
            "meta_grad_2nd_norm": g.meta_grad_2nd_norm, "meta_grad_2nd_first8": g.meta_grad_2nd_first8,
            "meta_grad_2nd_last4": g.meta_grad_2nd_last4,
            "meta_grad_1st_norm": g.meta_grad_1st_norm, "meta_grad_1st_first8": g.meta_grad_1st_first8,
            "cos_2nd_vs_1st": g.cos_2nd_vs_1st,
            "hvp_ones_over_10_norm": g.hvp_ones_over_10_norm, "hvp_first8": g.hvp_first8, "hvp_last4": g.hvp_last4,
            "reptile_k5_grad_norm": g.reptile_k5_grad_norm, "reptile_k5_grad_last4": g.reptile_k5_grad_last4,
            "pred_support_row0": g.pred_support_row0, "instructions_with_ys_as_H": g.instructions_with_ys_as_h,
        })
    );
    Ok(0)
}

/// Options of `mpl eval offline`.
#[derive(Args, Debug, Clone)]
pub struct EvalArgs {
    /// Methods, comma separated.
    #[arg(
        long,
        default_value = "maml,fomaml,reptile,pooled,pooled-tuned,scratch"
    )]
    pub methods: String,
    /// Folder of `<method>.safetensors`; missing models are trained and saved there.
    #[arg(long, default_value = "models")]
    pub models: PathBuf,
    /// Outer steps when a model must be trained.
    #[arg(long, default_value_t = 20_000)]
    pub steps: usize,
    /// Test-time step α.
    #[arg(long, default_value_t = 0.5)]
    pub alpha: f64,
    /// The data.
    #[command(flatten)]
    pub data: DataArgs,
}

/// `mpl eval offline`: loss after 0, 1, 2 and 5 updates on the test users, as the peer's
/// `eval` events, then a markdown table.
pub fn eval_cmd(a: &EvalArgs) -> anyhow::Result<i32> {
    let set = match task_set(&a.data) {
        Ok(s) => s,
        Err(e) if e.is::<mpl_oracle::UserFileError>() => {
            eprintln!("error: {e}");
            return Ok(2);
        }
        Err(e) => return Err(e),
    };
    let mlp = Mlp::paper();
    let mut rows = Vec::new();
    for name in a
        .methods
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
    {
        // `pooled-tuned`: the pooled model with α chosen on the validation users.
        let (file_name, tuned) = match name.strip_suffix("-tuned") {
            Some(base) => (base, true),
            None => (name, false),
        };
        let algo = algo(file_name)?;
        let path = a.models.join(format!("{file_name}.safetensors"));
        let model = match Model::load(&path, &mlp) {
            Ok(m) => m,
            Err(mpl_learner::WeightsError::Io { .. }) => {
                eprintln!(
                    "[mpl] no {}: training {name} for {} steps",
                    path.display(),
                    a.steps
                );
                train_model(
                    &set,
                    &TrainConfig {
                        algo,
                        steps: a.steps,
                        alpha: a.alpha,
                        ..TrainConfig::default()
                    },
                    // (the iid tasks: `mpl eval offline` trains only the paper's kind)
                    &path,
                )?
                .0
            }
            Err(e) => return Err(e.into()),
        };
        let alpha = if tuned {
            tune_alpha(&model, &set)
        } else {
            a.alpha
        };
        for support in [Support::Iid, Support::Single] {
            if support == Support::Single && !set.test.has_single() {
                continue;
            }
            for protocol in [Protocol::Labels, Protocol::Instr] {
                let (mean, sd) = Evaluator {
                    mlp: &model.mlp,
                    params: &model.params,
                    split: &set.test,
                    d_in: set.d_in,
                    d_out: set.d_out,
                    alpha,
                    step_sizes: model.step_sizes.as_deref(),
                }
                .table(support, protocol);
                let support_name = if support == Support::Iid {
                    "iid"
                } else {
                    "single"
                };
                println!(
                    "{}",
                    json!({"event": "eval", "method": name, "alpha": alpha, "support": support_name, "protocol": protocol.name(),
                           "loss_after_steps": {"0": mean[0], "1": mean[1], "2": mean[2], "5": mean[3]},
                           "sd_over_users": {"0": sd[0], "1": sd[1], "2": sd[2], "5": sd[3]}})
                );
                rows.push((name.to_string(), support_name, protocol.name(), mean));
            }
        }
    }
    println!("\n| method | support | protocol | 0 | 1 | 2 | 5 |\n|---|---|---|---|---|---|---|");
    for (m, s, p, l) in rows {
        println!(
            "| {m} | {s} | {p} | {:.4} | {:.4} | {:.4} | {:.4} |",
            l[0], l[1], l[2], l[3]
        );
    }
    Ok(0)
}

/// The test-time step α ∈ {0.1, 0.25, ..., 16} with the lowest validation loss after 2 updates
/// (support iid, labels), as the peer tunes its pooled baseline.
pub fn tune_alpha(model: &Model, set: &TaskSet) -> f64 {
    const GRID: [f64; 8] = [0.1, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0];
    let loss = |alpha: f64| {
        Evaluator {
            mlp: &model.mlp,
            params: &model.params,
            split: &set.val,
            d_in: set.d_in,
            d_out: set.d_out,
            alpha,
            step_sizes: None,
        }
        .mean_loss_after(Support::Iid, Protocol::Labels, 2)
    };
    let mut best = (f64::INFINITY, GRID[0]);
    for alpha in GRID {
        let l = loss(alpha);
        eprintln!("[mpl] alpha {alpha}: validation loss after 2 steps {l:.5}");
        if l < best.0 {
            best = (l, alpha);
        }
    }
    best.1
}

/// Trains the launch file's model when its file is missing (first use), with the progress bar.
pub fn ensure_model(loaded: &mpl_config::launch_file::Loaded) -> anyhow::Result<()> {
    let l = &loaded.file.learner;
    let path = l.model_path(&loaded.base_dir);
    if path.exists() {
        return Model::load(&path, &Mlp::paper())
            .map(|_| ())
            .map_err(anyhow::Error::from);
    }
    let algo = algo(l.algo.get_ref())?;
    let users = *l.train_users.get_ref() as usize;
    let steps = *l.train_steps.get_ref() as usize;
    eprintln!(
        "[mpl] no model at {}: training {} on {users} sampled users for {steps} steps (first use)",
        path.display(),
        algo.name()
    );
    let set = data::sample(
        l.train_seed,
        loaded.file.oracle.family,
        users,
        200,
        30,
        &data::States::Synth,
    );
    let alpha = l.alpha.as_ref().map(|a| *a.get_ref()).unwrap_or(0.5);
    let cfg = TrainConfig {
        algo,
        steps,
        alpha,
        seed: l.train_seed,
        ..TrainConfig::default()
    };
    let (_, secs) = train_model(&set, &cfg, &path)?;
    eprintln!(
        "[mpl] trained {} in {secs:.1} s -> {}",
        algo.name(),
        path.display()
    );
    Ok(())
}
