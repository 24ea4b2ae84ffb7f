//! A preference model per method: reused when a file's training settings match the eval's,
//! trained otherwise (`mpl train`'s library code, with its progress bar).

use std::path::{Path, PathBuf};

use mpl_learner::online::BufferPolicy;
use mpl_learner::{Algo, Mlp, Model, TaskKind, TaskSet, TrainConfig};
use mpl_oracle::User;
use serde_json::{json, Value};

use super::methods::Method;
use super::users::Plan;
use super::EvalArgs;
use mpl_train::data;

/// The model of one method and how it came about.
pub struct MethodModel {
    /// The method's name (`pooled-tuned` included).
    pub name: String,
    /// The training algorithm.
    pub algo: Algo,
    /// The meta-training tasks.
    pub tasks: TaskKind,
    /// The learner's buffer policy online.
    pub buffer: BufferPolicy,
    /// The weights file the learner loads.
    pub path: PathBuf,
    /// The weights.
    pub model: Model,
    /// The test-time (and online) step α.
    pub alpha: f64,
    /// True when an existing file was reused.
    pub reused: bool,
    /// Seconds spent training it (None when reused).
    pub train_s: Option<f64>,
}

/// Every method's model and the task set it was trained and is evaluated on.
pub struct Trained {
    /// Per method, in the plan's order.
    pub methods: Vec<MethodModel>,
    /// The task set: sampled training and validation users, the eval's users as test users.
    pub set: TaskSet,
    /// The training settings (for results.json).
    pub settings: Value,
}

impl Trained {
    /// Where each model lies, whether it was reused, how long training took (run.json).
    pub fn files(&self) -> Value {
        Value::Array(
            self.methods
                .iter()
                .map(|m| json!({"method": m.name, "file": m.path, "reused": m.reused, "train_s": m.train_s}))
                .collect(),
        )
    }
}

/// The training step α of every method (the meta-training value, spec/mpl.md section 5).
const ALPHA: f64 = 0.5;

/// The metadata a model file trained with `cfg` on `source` has.
fn expected_meta(cfg: &TrainConfig, source: &str) -> [(&'static str, String); 5] {
    [
        ("algorithm", cfg.algo.name().to_string()),
        ("alpha", cfg.alpha.to_string()),
        ("steps", cfg.steps.to_string()),
        ("seed", cfg.seed.to_string()),
        ("data", source.to_string()),
    ]
}

/// The first setting in which `model` differs from the expected ones.
fn mismatch(model: &Model, expected: &[(&'static str, String)]) -> Option<String> {
    expected.iter().find_map(|(k, v)| {
        let have = model.meta.get(*k).map(String::as_str).unwrap_or("(none)");
        (have != v).then(|| format!("{k} is {have:?}, the eval needs {v:?}"))
    })
}

/// Loads or trains the model of every method of the plan.
pub fn prepare(a: &EvalArgs, plan: &Plan, users: &[User], out: &Path) -> anyhow::Result<Trained> {
    let set = data::sample(
        a.train_seed,
        plan.family,
        a.train_users,
        200,
        30,
        &data::States::Synth,
    );
    let source = set.source.clone();
    let mut online_set: Option<TaskSet> = None;
    let mlp = Mlp::paper();
    let mut methods: Vec<MethodModel> = Vec::new();
    for name in &plan.methods {
        let method =
            Method::parse(name).ok_or_else(|| anyhow::anyhow!("unknown method {name:?}"))?;
        let (algo, base) = (method.algo, method.file_stem());
        let cfg = TrainConfig {
            algo,
            steps: a.train_steps,
            alpha: ALPHA,
            seed: a.train_seed,
            tasks: method.tasks,
            ..TrainConfig::default()
        };
        // Online-protocol tasks: the same users with their sequential support sets added.
        let train_set = match method.tasks {
            TaskKind::Iid => &set,
            TaskKind::Online => online_set.get_or_insert_with(|| {
                let mut s = set.clone();
                data::add_online_support(&mut s, a.train_seed, plan.family, &data::States::Synth);
                s
            }),
        };
        let expected = expected_meta(&cfg, &train_set.source);
        // Variants (-tuned, -sit) share their base method's weights when both are evaluated.
        if let Some(same) = methods
            .iter()
            .find(|m| m.algo == algo && m.tasks == method.tasks)
        {
            let (path, model, reused) = (same.path.clone(), same.model.clone(), true);
            methods.push(finish(name, method, path, model, reused, None));
            continue;
        }
        // Absolute: the eval's launch files lie elsewhere and resolve relative paths there.
        let shared = std::path::absolute(a.models.join(format!("{base}.safetensors")))?;
        let (path, reuse) = match Model::load(&shared, &mlp) {
            Ok(m) => match mismatch(&m, &expected) {
                None => (shared, Some(m)),
                Some(why) => {
                    let own = out.join("models").join(format!("{base}.safetensors"));
                    eprintln!(
                        "[mpl eval] {} not reused ({why}); training {name} into {}",
                        shared.display(),
                        own.display()
                    );
                    (own, None)
                }
            },
            Err(mpl_learner::WeightsError::Io { .. }) => (shared, None),
            Err(e) => {
                return Err(anyhow::Error::from(e).context(format!(
                    "{} is not a usable model (remove it to retrain)",
                    shared.display()
                )))
            }
        };
        let (model, reused, secs) = match reuse {
            Some(m) => (m, true, None),
            None => {
                eprintln!(
                    "[mpl eval] training {} on {} users for {} steps -> {}",
                    algo.name(),
                    a.train_users,
                    a.train_steps,
                    path.display()
                );
                let (m, s) = mpl_train::train_model(train_set, &cfg, &path)?;
                (m, false, Some(s))
            }
        };
        methods.push(finish(name, method, path, model, reused, secs));
    }
    let set = data::with_test_users(set, users, a.seed, plan.family, &data::States::Synth);
    // Tuning needs only the validation users, which the test users do not change.
    for m in methods
        .iter_mut()
        .filter(|m| Method::parse(&m.name).is_some_and(|x| x.tuned))
    {
        m.alpha = mpl_train::tune_alpha(&m.model, &set);
    }
    // Only what decides the weights: results.json must not depend on where they lie or
    // whether this run trained them (run.json has that).
    let settings = json!({
        "users": a.train_users, "steps": a.train_steps, "seed": a.train_seed, "alpha": ALPHA,
        "data": source, "defaults": "mpl train's: meta-batch 10, 10 support + 10 query, Adam 1e-3, reptile k = 5, inner steps 1",
        "online_alpha": methods.iter().map(|m| (m.name.clone(), json!(m.alpha))).collect::<serde_json::Map<_, _>>(),
    });
    Ok(Trained {
        methods,
        set,
        settings,
    })
}

fn finish(
    name: &str,
    method: Method,
    path: PathBuf,
    model: Model,
    reused: bool,
    train_s: Option<f64>,
) -> MethodModel {
    MethodModel {
        name: name.to_string(),
        algo: method.algo,
        tasks: method.tasks,
        buffer: method.buffer,
        path,
        model,
        alpha: ALPHA,
        reused,
        train_s,
    }
}
