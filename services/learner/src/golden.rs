//! The golden vectors of the JAX peer (`python mpl_jax.py golden`), computed here in f64 from
//! the same formula parameters and data, so the two implementations can be compared number
//! for number.

use crate::maml::{fomaml_gradient, maml_gradient, reptile_gradient, Task};
use crate::mlp::{Batch, Mlp};

/// Parameters by formula: running offset o over all entries, layer-major, W row-major then b:
/// W = 0.3 sin(1 + 0.37 o)/√fan_in, b = 0.1 cos(2 + 0.11 o).
pub fn formula_params(m: &Mlp) -> Vec<f64> {
    let mut p = Vec::with_capacity(m.n_params());
    for w in m.sizes().windows(2) {
        let (din, dout) = (w[0], w[1]);
        for _ in 0..din * dout {
            let o = p.len() as f64;
            p.push(0.3 * (1.0 + 0.37 * o).sin() / (din as f64).sqrt());
        }
        for _ in 0..dout {
            let o = p.len() as f64;
            p.push(0.1 * (2.0 + 0.11 * o).cos());
        }
    }
    p
}

/// The formula data set: (xs, ys, xq, yq), 10 samples each.
pub fn formula_data(d_in: usize, d_out: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
    let grid = |cols: usize, f: &dyn Fn(f64, f64) -> f64| -> Vec<f64> {
        (0..10 * cols)
            .map(|i| f((i / cols) as f64, (i % cols) as f64))
            .collect()
    };
    (
        grid(d_in, &|n, d| 0.5 + 0.5 * (0.3 + 0.7 * n + 1.3 * d).sin()),
        grid(d_out, &|n, o| 0.5 + 0.4 * (0.9 * n + 2.1 * o).sin()),
        grid(d_in, &|n, d| 0.5 + 0.5 * (0.2 + 0.5 * n + 0.9 * d).cos()),
        grid(d_out, &|n, o| 0.5 + 0.4 * (0.4 * n + 1.7 * o).cos()),
    )
}

/// The fields of the peer's `golden` event.
#[derive(Debug, Clone, PartialEq)]
pub struct Golden {
    /// L_s(θ).
    pub support_loss: f64,
    /// L_q(θ).
    pub query_loss_before: f64,
    /// L_q(θ − α ∇L_s(θ)).
    pub query_loss_after_1_step: f64,
    /// |∇L_s(θ)|.
    pub inner_grad_norm: f64,
    /// ∇L_s(θ)[..8].
    pub inner_grad_first8: Vec<f64>,
    /// |second-order MAML meta-gradient|.
    pub meta_grad_2nd_norm: f64,
    /// Its first 8 entries.
    pub meta_grad_2nd_first8: Vec<f64>,
    /// Its last 4 entries.
    pub meta_grad_2nd_last4: Vec<f64>,
    /// |first-order MAML meta-gradient|.
    pub meta_grad_1st_norm: f64,
    /// Its first 8 entries.
    pub meta_grad_1st_first8: Vec<f64>,
    /// cos between the two meta-gradients.
    pub cos_2nd_vs_1st: f64,
    /// |H_s(θ) v| with v = 0.1 everywhere.
    pub hvp_ones_over_10_norm: f64,
    /// H_s(θ) v [..8].
    pub hvp_first8: Vec<f64>,
    /// H_s(θ) v, last 4.
    pub hvp_last4: Vec<f64>,
    /// |θ − φ| of Reptile, k = 5.
    pub reptile_k5_grad_norm: f64,
    /// θ − φ, last 4.
    pub reptile_k5_grad_last4: Vec<f64>,
    /// M(θ)(xs[0]).
    pub pred_support_row0: Vec<f64>,
    /// Ins = sign(ys − Ĥ) where |ys − Ĥ| > 0.05, else 0, per support sample and output.
    pub instructions_with_ys_as_h: Vec<Vec<i32>>,
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// Computes every golden field for the paper's network with α = 0.5.
pub fn golden() -> Golden {
    let m = Mlp::paper();
    let p = formula_params(&m);
    let (xs, ys, xq, yq) = formula_data(m.d_in(), m.d_out());
    let support = Batch {
        x: &xs,
        y: &ys,
        n: 10,
    };
    let query = Batch {
        x: &xq,
        y: &yq,
        n: 10,
    };
    let task = Task { support, query };
    let alpha = 0.5;
    let g_in = m.grad(&p, &support);
    let (after, g2) = maml_gradient(&m, &p, &task, alpha, 1);
    let (_, g1) = fomaml_gradient(&m, &p, &task, alpha, 1);
    let hv = m.hvp(&p, &support, &vec![0.1; m.n_params()]);
    let (_, rep) = reptile_gradient(&m, &p, &task, alpha, 5);
    let pred = m.forward(&p, &xs, 10);
    let ins = pred
        .chunks(m.d_out())
        .zip(ys.chunks(m.d_out()))
        .map(|(h, y)| {
            h.iter()
                .zip(y)
                .map(|(h, y)| {
                    if (y - h).abs() > 0.05 {
                        (y - h).signum() as i32
                    } else {
                        0
                    }
                })
                .collect()
        })
        .collect();
    let tail = |v: &[f64], k: usize| v[v.len() - k..].to_vec();
    Golden {
        support_loss: m.loss(&p, &support),
        query_loss_before: m.loss(&p, &query),
        query_loss_after_1_step: after,
        inner_grad_norm: norm(&g_in),
        inner_grad_first8: g_in[..8].to_vec(),
        meta_grad_2nd_norm: norm(&g2),
        meta_grad_2nd_first8: g2[..8].to_vec(),
        meta_grad_2nd_last4: tail(&g2, 4),
        meta_grad_1st_norm: norm(&g1),
        meta_grad_1st_first8: g1[..8].to_vec(),
        cos_2nd_vs_1st: g2.iter().zip(&g1).map(|(a, b)| a * b).sum::<f64>() / norm(&g2) / norm(&g1),
        hvp_ones_over_10_norm: norm(&hv),
        hvp_first8: hv[..8].to_vec(),
        hvp_last4: tail(&hv, 4),
        reptile_k5_grad_norm: norm(&rep),
        reptile_k5_grad_last4: tail(&rep, 4),
        pred_support_row0: pred[..m.d_out()].to_vec(),
        instructions_with_ys_as_h: ins,
    }
}
