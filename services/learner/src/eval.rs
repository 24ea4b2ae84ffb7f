//! The evaluation protocol: loss against the noiseless h* on a user's query states after k
//! adaptation steps on the user's support set (peers/meta/README.md, "Evaluation protocol").

use crate::dataset::{Split, Support};
use crate::mlp::{Batch, Mlp};

/// How the support labels are made.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Protocol {
    /// The noisy labels y.
    Labels,
    /// Online instructions: before each update, Ins = sign(h* − Ĥ) where |h* − Ĥ| > 0.05,
    /// and the label is clip(Ĥ + 0.1 Ins, 0, 1).
    Instr,
}

impl Protocol {
    /// Name as in the peer's `eval` events.
    pub fn name(self) -> &'static str {
        match self {
            Protocol::Labels => "labels",
            Protocol::Instr => "instr",
        }
    }
}

/// The instruction labels for support inputs `x` with true preference `h` under `params`.
pub fn instruction_labels(m: &Mlp, params: &[f64], x: &[f64], h: &[f64], n: usize) -> Vec<f64> {
    let pred = m.forward(params, x, n);
    pred.iter()
        .zip(h)
        .map(|(p, t)| {
            let d = t - p;
            let ins = if d.abs() > 0.05 { d.signum() } else { 0.0 };
            (p + 0.1 * ins).clamp(0.0, 1.0)
        })
        .collect()
}

/// Query losses of user `u` after each count in `after` (ascending) of SGD steps of size
/// `alpha` from `params`.
#[allow(clippy::too_many_arguments)]
pub fn losses_after(
    m: &Mlp,
    params: &[f64],
    split: &Split,
    u: usize,
    d_in: usize,
    d_out: usize,
    support: Support,
    protocol: Protocol,
    alpha: f64,
    after: &[usize],
) -> Vec<f64> {
    let (xs, ys, hs) = split.support(u, support, d_in, d_out);
    let (xq, _, hq) = split.query(u, d_in, d_out);
    let query = Batch {
        x: xq,
        y: hq,
        n: split.q,
    };
    let mut p = params.to_vec();
    let mut out = Vec::with_capacity(after.len());
    let mut done = 0;
    for &k in after {
        while done < k {
            let labels = match protocol {
                Protocol::Labels => ys.to_vec(),
                Protocol::Instr => instruction_labels(m, &p, xs, hs, split.k),
            };
            let g = m.grad(
                &p,
                &Batch {
                    x: xs,
                    y: &labels,
                    n: split.k,
                },
            );
            for (a, b) in p.iter_mut().zip(&g) {
                *a -= alpha * b;
            }
            done += 1;
        }
        out.push(m.loss(&p, &query));
    }
    out
}

/// Mean over the users of a split of the query loss after `steps` updates.
#[allow(clippy::too_many_arguments)]
pub fn mean_loss_after(
    m: &Mlp,
    params: &[f64],
    split: &Split,
    d_in: usize,
    d_out: usize,
    support: Support,
    protocol: Protocol,
    alpha: f64,
    steps: usize,
) -> f64 {
    let total: f64 = (0..split.users)
        .map(|u| {
            losses_after(
                m,
                params,
                split,
                u,
                d_in,
                d_out,
                support,
                protocol,
                alpha,
                &[steps],
            )[0]
        })
        .sum();
    total / split.users.max(1) as f64
}

/// Mean and standard deviation over users of the losses after 0, 1, 2 and 5 updates.
#[allow(clippy::too_many_arguments)]
pub fn loss_table(
    m: &Mlp,
    params: &[f64],
    split: &Split,
    d_in: usize,
    d_out: usize,
    support: Support,
    protocol: Protocol,
    alpha: f64,
) -> ([f64; 4], [f64; 4]) {
    let per_user: Vec<Vec<f64>> = (0..split.users)
        .map(|u| {
            losses_after(
                m,
                params,
                split,
                u,
                d_in,
                d_out,
                support,
                protocol,
                alpha,
                &[0, 1, 2, 5],
            )
        })
        .collect();
    let n = per_user.len().max(1) as f64;
    let mut mean = [0.0; 4];
    let mut sd = [0.0; 4];
    for j in 0..4 {
        mean[j] = per_user.iter().map(|l| l[j]).sum::<f64>() / n;
        sd[j] = (per_user
            .iter()
            .map(|l| (l[j] - mean[j]).powi(2))
            .sum::<f64>()
            / n)
            .sqrt();
    }
    (mean, sd)
}
