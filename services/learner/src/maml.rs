//! Meta-gradients of one task (a user): exact second-order MAML, first-order MAML and Reptile.

use crate::mlp::{Batch, Mlp, Tape};
use crate::real::Real;

/// One user's task: a support set to adapt on and a query set to evaluate the adaptation.
#[derive(Debug, Clone, Copy)]
pub struct Task<'a, R = f64> {
    /// Support set (10 labelled states).
    pub support: Batch<'a, R>,
    /// Query set.
    pub query: Batch<'a, R>,
}

/// `steps` SGD steps of size `alpha` on `batch` from `params`; returns every iterate
/// θ_0 = params, θ_1, ..., θ_steps.
pub fn adapt<R: Real>(
    m: &Mlp,
    params: &[R],
    batch: &Batch<R>,
    alpha: f64,
    steps: usize,
) -> Vec<Vec<R>> {
    adapt_taped(m, params, batch, alpha, steps).0
}

/// As [`adapt`], also keeping the tape of the gradient taken at each θ_j (j < steps).
fn adapt_taped<R: Real>(
    m: &Mlp,
    params: &[R],
    batch: &Batch<R>,
    alpha: f64,
    steps: usize,
) -> (Vec<Vec<R>>, Vec<Tape<R>>) {
    let alpha = R::from_f64(alpha);
    let mut iterates = vec![params.to_vec()];
    let mut tapes = Vec::with_capacity(steps);
    for _ in 0..steps {
        let cur = iterates.last().expect("at least θ_0");
        let (_, g, tape) = m.loss_grad_tape(cur, batch);
        iterates.push(cur.iter().zip(&g).map(|(p, d)| *p - alpha * *d).collect());
        tapes.push(tape);
    }
    (iterates, tapes)
}

/// Exact MAML: the gradient of L_q(θ') with θ' the result of `steps` SGD steps on the support
/// set, i.e. Π_j (I − α H_s(θ_j)) ∇L_q(θ') with exact Hessian-vector products (each on the
/// tape of the support gradient at θ_j, so no pass is run twice). Returns (L_q(θ'),
/// meta-gradient).
pub fn maml_gradient<R: Real>(
    m: &Mlp,
    params: &[R],
    task: &Task<R>,
    alpha: f64,
    steps: usize,
) -> (f64, Vec<R>) {
    let (iterates, tapes) = adapt_taped(m, params, &task.support, alpha, steps);
    let (loss, mut v) = m.loss_grad(iterates.last().expect("θ'"), &task.query);
    let a = R::from_f64(alpha);
    for (theta_j, tape) in iterates[..steps].iter().zip(&tapes).rev() {
        let hv = m.hvp_on_tape(theta_j, &task.support, tape, &v);
        for (vi, h) in v.iter_mut().zip(&hv) {
            *vi -= a * *h;
        }
    }
    (loss, v)
}

/// First-order MAML: ∇L_q evaluated at the adapted θ' (the Hessian term dropped).
pub fn fomaml_gradient<R: Real>(
    m: &Mlp,
    params: &[R],
    task: &Task<R>,
    alpha: f64,
    steps: usize,
) -> (f64, Vec<R>) {
    let iterates = adapt(m, params, &task.support, alpha, steps);
    m.loss_grad(iterates.last().expect("θ'"), &task.query)
}

/// Reptile: θ − φ after `k` SGD steps of size `lr` that alternate the support and query
/// sets as minibatches. Returns (L_q(θ') after one support step of size `lr`, θ − φ).
pub fn reptile_gradient<R: Real>(
    m: &Mlp,
    params: &[R],
    task: &Task<R>,
    lr: f64,
    k: usize,
) -> (f64, Vec<R>) {
    let step = R::from_f64(lr);
    let mut phi = params.to_vec();
    for j in 0..k {
        let batch = if j % 2 == 0 {
            &task.support
        } else {
            &task.query
        };
        let g = m.grad(&phi, batch);
        for (p, d) in phi.iter_mut().zip(&g) {
            *p -= step * *d;
        }
    }
    let after = adapt(m, params, &task.support, lr, 1);
    let loss = m.loss(&after[1], &task.query);
    (
        loss,
        params.iter().zip(&phi).map(|(t, p)| *t - *p).collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn task_data() -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
        let xs = (0..4 * 5).map(|i| (0.3 + 0.7 * i as f64).sin()).collect();
        let ys = (0..4 * 3)
            .map(|i| 0.5 + 0.4 * (0.9 * i as f64).sin())
            .collect();
        let xq = (0..3 * 5).map(|i| (0.2 + 0.5 * i as f64).cos()).collect();
        let yq = (0..3 * 3)
            .map(|i| 0.5 + 0.4 * (0.4 * i as f64).cos())
            .collect();
        (xs, ys, xq, yq)
    }

    /// 4 support and 3 query samples of 5 inputs and 3 outputs.
    fn task_of(d: &(Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>)) -> Task<'_> {
        Task {
            support: Batch {
                x: &d.0,
                y: &d.1,
                n: 4,
            },
            query: Batch {
                x: &d.2,
                y: &d.3,
                n: 3,
            },
        }
    }

    /// The meta-gradient against central differences of L_q(θ − α ∇L_s(θ)), for one and
    /// for two inner steps.
    #[test]
    fn maml_gradient_matches_finite_differences_of_the_meta_loss() {
        let m = Mlp::new(&[5, 6, 3]);
        let p: Vec<f64> = m
            .glorot(3)
            .iter()
            .enumerate()
            .map(|(i, w)| w + 0.1 * (i as f64).sin())
            .collect();
        let data = task_data();
        let task = task_of(&data);
        for steps in [1, 2] {
            let meta_loss = |q: &[f64]| {
                m.loss(
                    adapt(&m, q, &task.support, 0.5, steps).last().unwrap(),
                    &task.query,
                )
            };
            let (_, g) = maml_gradient(&m, &p, &task, 0.5, steps);
            let (_, g1) = fomaml_gradient(&m, &p, &task, 0.5, steps);
            let eps = 1e-6;
            let mut differs = false;
            for i in 0..m.n_params() {
                let (mut pp, mut pm) = (p.clone(), p.clone());
                pp[i] += eps;
                pm[i] -= eps;
                let fd = (meta_loss(&pp) - meta_loss(&pm)) / (2.0 * eps);
                assert!(
                    (fd - g[i]).abs() < 1e-8 * (1.0 + fd.abs()),
                    "steps {steps} param {i}: fd {fd} vs {}",
                    g[i]
                );
                differs |= (g1[i] - g[i]).abs() > 1e-6;
            }
            assert!(differs, "second order must differ from first order");
        }
    }

    #[test]
    fn reptile_is_theta_minus_phi() {
        let m = Mlp::new(&[5, 6, 3]);
        let p = m.glorot(4);
        let data = task_data();
        let task = task_of(&data);
        let (_, g) = reptile_gradient(&m, &p, &task, 0.5, 1);
        // k = 1: one step on the support set, θ − φ = α ∇L_s(θ).
        let gs = m.grad(&p, &task.support);
        for (a, b) in g.iter().zip(&gs) {
            assert!((a - 0.5 * b).abs() < 1e-15);
        }
    }
}
