//! Meta-training (MAML, FOMAML, Reptile) and the baselines (pooled training, no training).
//!
//! Tasks of a meta-batch are processed in parallel with rayon; their gradients are summed in
//! task order, so a seed gives the same weights whatever the thread count. One-step MAML (the
//! default) takes the tasks in fixed groups of [`MAML_GROUP`] whose passes at θ are stacked
//! ([`Mlp::maml_sum_one_step`]); the groups run in parallel and are summed in order.

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::adam::Adam;
use crate::dataset::{Support, TaskSet};
use crate::eval::{Evaluator, Protocol};
use crate::maml::{fomaml_gradient, maml_gradient, reptile_gradient, Task};
use crate::meta_sgd::{clamp_steps, meta_sgd_gradient};
use crate::mlp::{Batch, Mlp};
use crate::online_protocol::{instruction_labels, TaskKind};
use crate::real::Real;

/// A training algorithm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Algo {
    /// Exact second-order MAML.
    Maml,
    /// First-order MAML.
    Fomaml,
    /// Reptile with k inner steps.
    Reptile,
    /// Meta-SGD: one-step MAML with a learned step size per parameter.
    MetaSgd,
    /// The paper's baseline: one network trained on all users' samples, no meta-learning.
    Pooled,
    /// No training: adaptation starts from the Glorot initialisation.
    Scratch,
}

impl Algo {
    /// Every algorithm.
    pub const ALL: [Algo; 6] = [
        Algo::Maml,
        Algo::Fomaml,
        Algo::Reptile,
        Algo::MetaSgd,
        Algo::Pooled,
        Algo::Scratch,
    ];

    /// Name as on the command line and in weight files.
    pub fn name(self) -> &'static str {
        match self {
            Algo::Maml => "maml",
            Algo::Fomaml => "fomaml",
            Algo::Reptile => "reptile",
            Algo::MetaSgd => "metasgd",
            Algo::Pooled => "pooled",
            Algo::Scratch => "scratch",
        }
    }

    /// The algorithm with this name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|a| a.name() == name)
    }
}

/// The floating-point type gradients are computed in (Adam and the saved weights stay f64).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Precision {
    /// Double precision (the golden vectors, the published loss tables).
    #[default]
    F64,
    /// Single precision (faster; the master weights stay f64).
    F32,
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
    /// Precision of the gradient computations.
    pub precision: Precision,
    /// How the meta-training tasks are drawn (the support set and its labels).
    pub tasks: TaskKind,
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
            precision: Precision::F64,
            tasks: TaskKind::Iid,
        }
    }
}

/// Tasks whose one-step MAML passes are stacked into one group ([`Mlp::maml_sum_one_step`]);
/// a meta-batch of 10 makes two groups, one per core of a 2-core machine.
pub const MAML_GROUP: usize = 5;

/// Weight of the query loss before adaptation in the meta-loss of online-protocol tasks
/// ([`TaskKind::Online`]): L_q(θ') + w L_q(θ).
pub const PRIOR_WEIGHT: f64 = 1.0;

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

/// The training split's arrays in the precision gradients are computed in.
struct Arrays<R> {
    xs: Vec<R>,
    ys: Vec<R>,
    xq: Vec<R>,
    yq: Vec<R>,
    /// Online-protocol support inputs and h* ([`TaskKind::Online`]; may be empty).
    xs1: Vec<R>,
    hs1: Vec<R>,
    k: usize,
    q: usize,
    users: usize,
    d_in: usize,
    d_out: usize,
}

impl<R: Real> Arrays<R> {
    fn of(data: &TaskSet) -> Self {
        let conv = |v: &[f64]| v.iter().map(|x| R::from_f64(*x)).collect::<Vec<R>>();
        let s = &data.train;
        Self {
            xs: conv(&s.xs),
            ys: conv(&s.ys),
            xq: conv(&s.xq),
            yq: conv(&s.yq),
            xs1: conv(&s.xs1),
            hs1: conv(&s.hs1),
            k: s.k,
            q: s.q,
            users: s.users,
            d_in: data.d_in,
            d_out: data.d_out,
        }
    }

    /// User `u`'s support and query sets.
    fn task(&self, u: usize) -> Task<'_, R> {
        let (di, dout) = (self.d_in, self.d_out);
        Task {
            support: Batch {
                x: &self.xs[u * self.k * di..(u + 1) * self.k * di],
                y: &self.ys[u * self.k * dout..(u + 1) * self.k * dout],
                n: self.k,
            },
            query: Batch {
                x: &self.xq[u * self.q * di..(u + 1) * self.q * di],
                y: &self.yq[u * self.q * dout..(u + 1) * self.q * dout],
                n: self.q,
            },
        }
    }

    /// User `u`'s online-protocol support labels at `params`: the instruction rule applied to
    /// the model's own prediction.
    fn online_labels(&self, m: &Mlp, params: &[R], u: usize) -> Vec<R> {
        let (di, dout) = (self.d_in, self.d_out);
        let x = &self.xs1[u * self.k * di..(u + 1) * self.k * di];
        let h = &self.hs1[u * self.k * dout..(u + 1) * self.k * dout];
        instruction_labels(&m.forward(params, x, self.k), x, h, di)
    }

    /// User `u`'s task with the support set of `kind` (`labels`: the online labels).
    fn task_of<'a>(&'a self, u: usize, kind: TaskKind, labels: &'a [R]) -> Task<'a, R> {
        let mut t = self.task(u);
        if kind == TaskKind::Online {
            let di = self.d_in;
            t.support = Batch {
                x: &self.xs1[u * self.k * di..(u + 1) * self.k * di],
                y: labels,
                n: self.k,
            };
        }
        t
    }

    /// Sample `j` (support first, then query) of user `u`: (x, y).
    fn sample(&self, u: usize, j: usize) -> (&[R], &[R]) {
        let (di, dout) = (self.d_in, self.d_out);
        if j < self.k {
            let r = u * self.k + j;
            (
                &self.xs[r * di..(r + 1) * di],
                &self.ys[r * dout..(r + 1) * dout],
            )
        } else {
            let r = u * self.q + (j - self.k);
            (
                &self.xq[r * di..(r + 1) * di],
                &self.yq[r * dout..(r + 1) * dout],
            )
        }
    }
}

/// Trains `m` on `data.train` and returns the parameters; `progress` is called after every
/// step.
pub fn train(
    m: &Mlp,
    data: &TaskSet,
    cfg: &TrainConfig,
    progress: impl FnMut(&Progress),
) -> Vec<f64> {
    train_with_steps(m, data, cfg, progress).0
}

/// As [`train`], also returning the learned per-parameter step sizes (Meta-SGD only). Panics
/// when `cfg.tasks` is [`TaskKind::Online`] and the training split has no online support
/// sets (`Split::xs1`).
pub fn train_with_steps(
    m: &Mlp,
    data: &TaskSet,
    cfg: &TrainConfig,
    progress: impl FnMut(&Progress),
) -> (Vec<f64>, Option<Vec<f64>>) {
    if cfg.algo == Algo::Scratch || data.train.users == 0 {
        return (m.glorot(cfg.seed), None);
    }
    assert!(
        cfg.tasks == TaskKind::Iid || data.train.has_single(),
        "online-protocol tasks need the training split's sequential support sets"
    );
    match cfg.precision {
        Precision::F64 => train_in(m, data, &Arrays::<f64>::of(data), cfg, progress),
        Precision::F32 => train_in(m, data, &Arrays::<f32>::of(data), cfg, progress),
    }
}

fn train_in<R: Real>(
    m: &Mlp,
    data: &TaskSet,
    arrays: &Arrays<R>,
    cfg: &TrainConfig,
    mut progress: impl FnMut(&Progress),
) -> (Vec<f64>, Option<Vec<f64>>) {
    let n_params = m.n_params();
    let mut params = m.glorot(cfg.seed);
    let meta_sgd = cfg.algo == Algo::MetaSgd;
    // Meta-SGD: θ and α in one vector for Adam, α after θ.
    if meta_sgd {
        params.extend(std::iter::repeat_n(cfg.alpha, n_params));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x5eed_7a5c);
    let mut adam = Adam::new(cfg.outer_lr, params.len());
    let mut order: Vec<usize> = (0..arrays.users).collect();
    let mut cursor = order.len();
    let (d_in, d_out) = (data.d_in, data.d_out);
    for step in 1..=cfg.steps {
        let all_r: Vec<R> = params.iter().map(|p| R::from_f64(*p)).collect();
        let (p_r, steps_r) = all_r.split_at(n_params);
        let (loss, grad) = if cfg.algo == Algo::Pooled {
            let (l, g) = pooled_step(m, p_r, arrays, cfg.pooled_batch, &mut rng);
            (l, g.into_iter().map(R::to_f64).collect())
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
            let labels: Vec<Vec<R>> = match cfg.tasks {
                TaskKind::Iid => vec![Vec::new(); batch.len()],
                TaskKind::Online => batch
                    .iter()
                    .map(|u| arrays.online_labels(m, p_r, *u))
                    .collect(),
            };
            let task = |i: usize| arrays.task_of(batch[i], cfg.tasks, &labels[i]);
            let idx: Vec<usize> = (0..batch.len()).collect();
            let per_task: Vec<(f64, Vec<R>)> = if cfg.algo == Algo::Maml && cfg.inner_steps == 1 {
                // Fixed groups, whatever the thread count: the same sums for a seed.
                idx.par_chunks(MAML_GROUP)
                    .map(|group| {
                        let tasks: Vec<Task<R>> = group.iter().map(|i| task(*i)).collect();
                        m.maml_sum_one_step(p_r, &tasks, cfg.alpha)
                    })
                    .collect()
            } else {
                idx.par_iter()
                    .map(|i| {
                        let t = task(*i);
                        match cfg.algo {
                            Algo::Maml => maml_gradient(m, p_r, &t, cfg.alpha, cfg.inner_steps),
                            Algo::Fomaml => fomaml_gradient(m, p_r, &t, cfg.alpha, cfg.inner_steps),
                            Algo::MetaSgd => {
                                let (l, mut gp, ga) = meta_sgd_gradient(m, p_r, steps_r, &t);
                                gp.extend(ga);
                                (l, gp)
                            }
                            _ => reptile_gradient(m, p_r, &t, cfg.alpha, cfg.reptile_k),
                        }
                    })
                    .collect()
            };
            // The mean over the meta-batch's tasks (an entry of a MAML group sums 5 of them).
            let scale = 1.0 / batch.len() as f64;
            let mut grad = vec![0.0; params.len()];
            let mut loss = 0.0;
            for (l, g) in &per_task {
                loss += l * scale;
                for (a, b) in grad.iter_mut().zip(g) {
                    *a += b.to_f64() * scale;
                }
            }
            // Online-protocol tasks: the model flies its prior until the first instruction,
            // so the query loss before adaptation counts too (weight PRIOR_WEIGHT).
            if cfg.tasks == TaskKind::Online {
                let prior: Vec<(f64, Vec<R>)> = idx
                    .par_iter()
                    .map(|i| m.loss_grad(p_r, &task(*i).query))
                    .collect();
                for (l, g) in &prior {
                    loss += PRIOR_WEIGHT * l * scale;
                    for (a, b) in grad.iter_mut().zip(g) {
                        *a += PRIOR_WEIGHT * b.to_f64() * scale;
                    }
                }
            }
            (loss, grad)
        };
        adam.step(&mut params, &grad);
        if meta_sgd {
            clamp_steps(&mut params[n_params..]);
        }
        let val_l2 = (cfg.eval_every > 0
            && (step.is_multiple_of(cfg.eval_every) || step == cfg.steps)
            && data.val.users > 0)
            .then(|| {
                Evaluator {
                    mlp: m,
                    params: &params[..n_params],
                    split: &data.val,
                    d_in,
                    d_out,
                    alpha: cfg.alpha,
                    step_sizes: meta_sgd.then(|| &params[n_params..]),
                }
                .mean_loss_after(Support::Iid, Protocol::Labels, 2)
            });
        progress(&Progress { step, loss, val_l2 });
    }
    let steps = meta_sgd.then(|| params.split_off(n_params));
    (params, steps)
}

/// One pooled step: a batch of samples drawn uniformly from every training user's support and
/// query samples.
fn pooled_step<R: Real>(
    m: &Mlp,
    params: &[R],
    arrays: &Arrays<R>,
    n: usize,
    rng: &mut ChaCha8Rng,
) -> (f64, Vec<R>) {
    let per_user = arrays.k + arrays.q;
    let mut x = Vec::with_capacity(n * arrays.d_in);
    let mut y = Vec::with_capacity(n * arrays.d_out);
    for _ in 0..n {
        let u = rng.random_range(0..arrays.users);
        let j = rng.random_range(0..per_user);
        let (xs, ys) = arrays.sample(u, j);
        x.extend_from_slice(xs);
        y.extend_from_slice(ys);
    }
    m.loss_grad(params, &Batch { x: &x, y: &y, n })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::Split;

    /// `users` tasks of `k` support and `q` query samples, 5 inputs and 3 outputs.
    fn small_set(users: usize, k: usize, q: usize) -> TaskSet {
        let wave = |n: usize, f: f64| -> Vec<f64> {
            (0..n).map(|i| 0.5 + 0.4 * (f * i as f64).sin()).collect()
        };
        TaskSet {
            d_in: 5,
            d_out: 3,
            train: Split {
                users,
                k,
                q,
                xs: wave(users * k * 5, 0.37),
                ys: wave(users * k * 3, 0.91),
                xq: wave(users * q * 5, 0.53),
                yq: wave(users * q * 3, 0.29),
                ..Split::default()
            },
            ..TaskSet::default()
        }
    }

    /// One MAML step reports the mean of its tasks' query losses, and moves θ by Adam's first
    /// step along the mean meta-gradient: the stacked groups sum, the step averages.
    #[test]
    fn a_maml_step_averages_over_the_tasks_of_its_meta_batch() {
        let data = small_set(7, 10, 6);
        let m = Mlp::new(&[5, 8, 3]);
        let cfg = TrainConfig {
            steps: 1,
            eval_every: 0,
            meta_batch: 7,
            ..TrainConfig::default()
        };
        let mut reported = f64::NAN;
        let after = train(&m, &data, &cfg, |p| reported = p.loss);
        let theta = m.glorot(cfg.seed);
        let arrays = Arrays::<f64>::of(&data);
        let (mut loss, mut grad) = (0.0, vec![0.0; m.n_params()]);
        for u in 0..7 {
            let (l, g) = maml_gradient(&m, &theta, &arrays.task(u), cfg.alpha, 1);
            loss += l / 7.0;
            grad.iter_mut().zip(&g).for_each(|(a, b)| *a += b / 7.0);
        }
        assert!((reported - loss).abs() < 1e-12, "{reported} vs {loss}");
        let mut want = theta.clone();
        Adam::new(cfg.outer_lr, m.n_params()).step(&mut want, &grad);
        for (i, (a, b)) in after.iter().zip(&want).enumerate() {
            assert!((a - b).abs() < 1e-9, "parameter {i}: {a} vs {b}");
        }
    }

    /// One online-protocol MAML step: the support labels are the instruction rule applied to
    /// the model's own prediction on the sequential support, and the prior's query loss is
    /// added (20 inputs, so that feature 16, near an obstacle, exists).
    #[test]
    fn an_online_protocol_step_labels_from_the_models_own_prediction() {
        let mut data = small_set(5, 6, 4);
        let d_in = 20;
        let wave = |n: usize, f: f64| -> Vec<f64> {
            (0..n).map(|i| 0.5 + 0.45 * (f * i as f64).sin()).collect()
        };
        data.d_in = d_in;
        data.train.xs = wave(5 * 6 * d_in, 0.37);
        data.train.xq = wave(5 * 4 * d_in, 0.53);
        data.train.xs1 = wave(5 * 6 * d_in, 0.71);
        data.train.hs1 = wave(5 * 6 * 3, 0.13);
        data.train.ys1 = data.train.hs1.clone();
        let m = Mlp::new(&[d_in, 8, 3]);
        let cfg = TrainConfig {
            steps: 1,
            eval_every: 0,
            meta_batch: 5,
            tasks: TaskKind::Online,
            ..TrainConfig::default()
        };
        let mut reported = f64::NAN;
        let after = train(&m, &data, &cfg, |p| reported = p.loss);
        let theta = m.glorot(cfg.seed);
        let t = &data.train;
        let (mut loss, mut grad) = (0.0, vec![0.0; m.n_params()]);
        let mut moved = 0;
        for u in 0..5 {
            let x = &t.xs1[u * 6 * d_in..(u + 1) * 6 * d_in];
            let h = &t.hs1[u * 6 * 3..(u + 1) * 6 * 3];
            let pred = m.forward(&theta, x, 6);
            let labels = instruction_labels(&pred, x, h, d_in);
            moved += labels.iter().zip(&pred).filter(|(l, p)| l != p).count();
            let query = Batch {
                x: &t.xq[u * 4 * d_in..(u + 1) * 4 * d_in],
                y: &t.yq[u * 4 * 3..(u + 1) * 4 * 3],
                n: 4,
            };
            let task = Task {
                support: Batch {
                    x,
                    y: &labels,
                    n: 6,
                },
                query,
            };
            let (l, g) = maml_gradient(&m, &theta, &task, cfg.alpha, 1);
            let (l0, g0) = m.loss_grad(&theta, &query);
            loss += (l + PRIOR_WEIGHT * l0) / 5.0;
            for ((a, b), c) in grad.iter_mut().zip(&g).zip(&g0) {
                *a += (b + PRIOR_WEIGHT * c) / 5.0;
            }
        }
        assert!(moved > 0, "some labels must differ from the prediction");
        assert!((reported - loss).abs() < 1e-12, "{reported} vs {loss}");
        let mut want = theta.clone();
        Adam::new(cfg.outer_lr, m.n_params()).step(&mut want, &grad);
        for (i, (a, b)) in after.iter().zip(&want).enumerate() {
            assert!((a - b).abs() < 1e-9, "parameter {i}: {a} vs {b}");
        }
    }

    /// A seed gives the same weights on 1 and on 3 threads, for stacked MAML and the others.
    #[test]
    fn the_weights_do_not_depend_on_the_thread_count() {
        let data = small_set(23, 10, 6);
        let m = Mlp::new(&[5, 8, 3]);
        for algo in [Algo::Maml, Algo::Fomaml, Algo::Reptile] {
            let cfg = TrainConfig {
                algo,
                steps: 12,
                eval_every: 0,
                meta_batch: 7,
                ..TrainConfig::default()
            };
            let on = |threads: usize| {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .expect("a thread pool")
                    .install(|| train(&m, &data, &cfg, |_| {}))
            };
            let one = on(1);
            assert_ne!(one, m.glorot(cfg.seed), "{algo:?} trained nothing");
            assert_eq!(one, on(3), "{algo:?}");
        }
    }
}
