//! Meta-training (MAML, FOMAML, Reptile) and the baselines (pooled training, no training).
//!
//! Tasks of a meta-batch are processed in parallel with rayon; their gradients are summed in
//! task order, so a seed gives the same weights whatever the thread count.

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::adam::Adam;
use crate::dataset::{Support, TaskSet};
use crate::eval::{Evaluator, Protocol};
use crate::maml::{fomaml_gradient, maml_gradient, reptile_gradient, Task};
use crate::mlp::{Batch, Mlp};

/// A training algorithm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Algo {
    /// Exact second-order MAML.
    Maml,
    /// First-order MAML.
    Fomaml,
    /// Reptile with k inner steps.
    Reptile,
    /// The paper's baseline: one network trained on all users' samples, no meta-learning.
    Pooled,
    /// No training: adaptation starts from the Glorot initialisation.
    Scratch,
}

impl Algo {
    /// Every algorithm.
    pub const ALL: [Algo; 5] = [
        Algo::Maml,
        Algo::Fomaml,
        Algo::Reptile,
        Algo::Pooled,
        Algo::Scratch,
    ];

    /// Name as on the command line and in weight files.
    pub fn name(self) -> &'static str {
        match self {
            Algo::Maml => "maml",
            Algo::Fomaml => "fomaml",
            Algo::Reptile => "reptile",
            Algo::Pooled => "pooled",
            Algo::Scratch => "scratch",
        }
    }

    /// The algorithm with this name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|a| a.name() == name)
    }
}

/// Hyper-parameters of a training run (defaults: spec/mpl.md section 5 and the peer's).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainConfig {
    /// The algorithm.
    pub algo: Algo,
    /// Inner (and test-time) SGD step α.
    pub alpha: f64,
    /// Inner steps of MAML/FOMAML.
    pub inner_steps: usize,
    /// Inner steps k of Reptile.
    pub reptile_k: usize,
    /// Adam learning rate of the outer loop.
    pub outer_lr: f64,
    /// Users per meta-batch.
    pub meta_batch: usize,
    /// Samples per pooled batch.
    pub pooled_batch: usize,
    /// Outer steps.
    pub steps: usize,
    /// Seed of the initialisation and of the task order.
    pub seed: u64,
    /// Validation every this many steps (0: never).
    pub eval_every: usize,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            algo: Algo::Maml,
            alpha: 0.5,
            inner_steps: 1,
            reptile_k: 5,
            outer_lr: 1e-3,
            meta_batch: 10,
            pooled_batch: 100,
            steps: 20_000,
            seed: 0,
            eval_every: 1000,
        }
    }
}

/// What the training loop reports after each step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// Steps done.
    pub step: usize,
    /// Training loss of this step (meta-loss, or pooled loss).
    pub loss: f64,
    /// Validation loss after 2 adaptation steps, when evaluated at this step.
    pub val_l2: Option<f64>,
}

fn task<'a>(data: &'a TaskSet, u: usize) -> Task<'a> {
    let (d_in, d_out) = (data.d_in, data.d_out);
    let s = &data.train;
    let (xs, ys, _) = s.support(u, Support::Iid, d_in, d_out);
    let (xq, yq, _) = s.query(u, d_in, d_out);
    Task {
        support: Batch {
            x: xs,
            y: ys,
            n: s.k,
        },
        query: Batch {
            x: xq,
            y: yq,
            n: s.q,
        },
    }
}

/// Trains `m` on `data.train` and returns the parameters; `progress` is called after every
/// step.
pub fn train(
    m: &Mlp,
    data: &TaskSet,
    cfg: &TrainConfig,
    mut progress: impl FnMut(&Progress),
) -> Vec<f64> {
    let mut params = m.glorot(cfg.seed);
    if cfg.algo == Algo::Scratch || data.train.users == 0 {
        return params;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x5eed_7a5c);
    let mut adam = Adam::new(cfg.outer_lr, m.n_params());
    let mut order: Vec<usize> = (0..data.train.users).collect();
    let mut cursor = order.len();
    let (d_in, d_out) = (data.d_in, data.d_out);
    for step in 1..=cfg.steps {
        let (loss, grad) = if cfg.algo == Algo::Pooled {
            pooled_step(m, &params, data, cfg.pooled_batch, &mut rng)
        } else {
            let mut batch = Vec::with_capacity(cfg.meta_batch);
            for _ in 0..cfg.meta_batch.min(order.len()) {
                if cursor == order.len() {
                    order.shuffle(&mut rng);
                    cursor = 0;
                }
                batch.push(order[cursor]);
                cursor += 1;
            }
            let per_task: Vec<(f64, Vec<f64>)> = batch
                .par_iter()
                .map(|u| {
                    let t = task(data, *u);
                    match cfg.algo {
                        Algo::Maml => maml_gradient(m, &params, &t, cfg.alpha, cfg.inner_steps),
                        Algo::Fomaml => fomaml_gradient(m, &params, &t, cfg.alpha, cfg.inner_steps),
                        _ => reptile_gradient(m, &params, &t, cfg.alpha, cfg.reptile_k),
                    }
                })
                .collect();
            let scale = 1.0 / per_task.len() as f64;
            let mut grad = vec![0.0; m.n_params()];
            let mut loss = 0.0;
            for (l, g) in &per_task {
                loss += l * scale;
                for (a, b) in grad.iter_mut().zip(g) {
                    *a += b * scale;
                }
            }
            (loss, grad)
        };
        adam.step(&mut params, &grad);
        let val_l2 = (cfg.eval_every > 0
            && (step.is_multiple_of(cfg.eval_every) || step == cfg.steps)
            && data.val.users > 0)
            .then(|| {
                Evaluator {
                    mlp: m,
                    params: &params,
                    split: &data.val,
                    d_in,
                    d_out,
                    alpha: cfg.alpha,
                }
                .mean_loss_after(Support::Iid, Protocol::Labels, 2)
            });
        progress(&Progress { step, loss, val_l2 });
    }
    params
}

/// One pooled step: a batch of samples drawn uniformly from every training user's support and
/// query samples.
fn pooled_step(
    m: &Mlp,
    params: &[f64],
    data: &TaskSet,
    n: usize,
    rng: &mut ChaCha8Rng,
) -> (f64, Vec<f64>) {
    let s = &data.train;
    let (d_in, d_out) = (data.d_in, data.d_out);
    let per_user = s.k + s.q;
    let mut x = Vec::with_capacity(n * d_in);
    let mut y = Vec::with_capacity(n * d_out);
    for _ in 0..n {
        let u = rng.random_range(0..s.users);
        let j = rng.random_range(0..per_user);
        let (xs, ys) = if j < s.k {
            let (a, b, _) = s.support(u, Support::Iid, d_in, d_out);
            (&a[j * d_in..(j + 1) * d_in], &b[j * d_out..(j + 1) * d_out])
        } else {
            let (a, b, _) = s.query(u, d_in, d_out);
            let j = j - s.k;
            (&a[j * d_in..(j + 1) * d_in], &b[j * d_out..(j + 1) * d_out])
        };
        x.extend_from_slice(xs);
        y.extend_from_slice(ys);
    }
    m.loss_grad(params, &Batch { x: &x, y: &y, n })
}
