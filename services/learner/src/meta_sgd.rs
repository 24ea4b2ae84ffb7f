//! Meta-SGD (Li et al. 2017): MAML whose inner step has a learned step size per parameter,
//! θ' = θ − α ⊙ ∇L_s(θ), with θ and α meta-trained together.
//!
//! The meta-gradients of L_q(θ'), with g = ∇L_q(θ') and H_s the support loss's Hessian at θ:
//! ∂/∂θ = g − H_s (α ⊙ g) (one exact Hessian-vector product, as in one-step MAML) and
//! ∂/∂α = −∇L_s(θ) ⊙ g. Both are checked against finite differences below.

use crate::maml::Task;
use crate::mlp::Mlp;
use crate::real::Real;

/// Step sizes are kept within these bounds after every outer step (a negative step would
/// climb the support loss; a large one overshoots when the learner steps after every
/// instruction online).
pub const STEP_RANGE: (f64, f64) = (0.0, 4.0);

/// One inner Meta-SGD step: θ − α ⊙ ∇L_s(θ).
pub fn adapt<R: Real>(m: &Mlp, params: &[R], steps: &[R], task: &Task<R>) -> Vec<R> {
    let g = m.grad(params, &task.support);
    params
        .iter()
        .zip(steps)
        .zip(&g)
        .map(|((p, a), d)| *p - *a * *d)
        .collect()
}

/// The meta-gradients of one task: (L_q(θ'), ∂L_q/∂θ, ∂L_q/∂α).
pub fn meta_sgd_gradient<R: Real>(
    m: &Mlp,
    params: &[R],
    steps: &[R],
    task: &Task<R>,
) -> (f64, Vec<R>, Vec<R>) {
    let (_, gs, tape) = m.loss_grad_tape(params, &task.support);
    let adapted: Vec<R> = params
        .iter()
        .zip(steps)
        .zip(&gs)
        .map(|((p, a), d)| *p - *a * *d)
        .collect();
    let (loss, g) = m.loss_grad(&adapted, &task.query);
    let scaled: Vec<R> = g.iter().zip(steps).map(|(v, a)| *v * *a).collect();
    let hv = m.hvp_on_tape(params, &task.support, &tape, &scaled);
    let d_theta = g.iter().zip(&hv).map(|(v, h)| *v - *h).collect();
    let d_steps = gs
        .iter()
        .zip(&g)
        .map(|(s, v)| R::default() - *s * *v)
        .collect();
    (loss, d_theta, d_steps)
}

/// Clamps the step sizes into [`STEP_RANGE`].
pub fn clamp_steps(steps: &mut [f64]) {
    for a in steps {
        *a = a.clamp(STEP_RANGE.0, STEP_RANGE.1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mlp::{test_data, Batch};

    /// Both meta-gradients against central differences of L_q(θ − α ⊙ ∇L_s(θ)).
    #[test]
    fn meta_sgd_gradients_match_finite_differences() {
        let m = Mlp::new(&[5, 6, 3]);
        let p: Vec<f64> = m
            .glorot(5)
            .iter()
            .enumerate()
            .map(|(i, w)| w + 0.1 * (i as f64).sin())
            .collect();
        let a: Vec<f64> = (0..m.n_params())
            .map(|i| 0.3 + 0.4 * (0.7 * i as f64).cos().abs())
            .collect();
        let (xs, ys) = test_data(4, 5, 3);
        let (xq, yq) = test_data(3 + 2, 5, 3);
        let task = Task {
            support: Batch {
                x: &xs,
                y: &ys,
                n: 4,
            },
            // Other rows than the support's.
            query: Batch {
                x: &xq[2 * 5..],
                y: &yq[2 * 3..],
                n: 3,
            },
        };
        let meta_loss = |p: &[f64], a: &[f64]| m.loss(&adapt(&m, p, a, &task), &task.query);
        let (loss, gp, ga) = meta_sgd_gradient(&m, &p, &a, &task);
        assert!((loss - meta_loss(&p, &a)).abs() < 1e-15);
        let eps = 1e-6;
        let close = |fd: f64, g: f64| (fd - g).abs() < 1e-8 * (1.0 + fd.abs());
        for i in 0..m.n_params() {
            let (mut pp, mut pm) = (p.clone(), p.clone());
            pp[i] += eps;
            pm[i] -= eps;
            let fd = (meta_loss(&pp, &a) - meta_loss(&pm, &a)) / (2.0 * eps);
            assert!(close(fd, gp[i]), "θ {i}: fd {fd} vs {}", gp[i]);
            let (mut ap, mut am) = (a.clone(), a.clone());
            ap[i] += eps;
            am[i] -= eps;
            let fd = (meta_loss(&p, &ap) - meta_loss(&p, &am)) / (2.0 * eps);
            assert!(close(fd, ga[i]), "α {i}: fd {fd} vs {}", ga[i]);
        }
        // With every α equal, the θ-gradient is one-step MAML's.
        let same = vec![0.5; m.n_params()];
        let (_, gp, _) = meta_sgd_gradient(&m, &p, &same, &task);
        let (_, gm) = crate::maml::maml_gradient(&m, &p, &task, 0.5, 1);
        for (x, y) in gp.iter().zip(&gm) {
            assert!((x - y).abs() < 1e-12);
        }
    }

    #[test]
    fn step_sizes_stay_in_range() {
        let mut a = vec![-1.0, 0.5, 9.0];
        clamp_steps(&mut a);
        assert_eq!(a, [0.0, 0.5, 4.0]);
    }
}
