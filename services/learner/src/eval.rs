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

/// What an evaluation runs on: a model, its parameters, the users of a split, the step α.
#[derive(Debug, Clone, Copy)]
pub struct Evaluator<'a> {
    /// The architecture.
    pub mlp: &'a Mlp,
    /// The (meta-)trained parameters every user starts from.
    pub params: &'a [f64],
    /// The users.
    pub split: &'a Split,
    /// Input width.
    pub d_in: usize,
    /// Output width.
    pub d_out: usize,
    /// Test-time SGD step α.
    pub alpha: f64,
    /// Per-parameter step sizes (Meta-SGD), used instead of `alpha` when given.
    pub step_sizes: Option<&'a [f64]>,
}

impl Evaluator<'_> {
    /// Query losses of user `u` (against h*) after each count in `after` (ascending) of SGD
    /// steps on the user's support set.
    pub fn losses_after(
        &self,
        u: usize,
        support: Support,
        protocol: Protocol,
        after: &[usize],
    ) -> Vec<f64> {
        let (m, split) = (self.mlp, self.split);
        let (xs, ys, hs) = split.support(u, support, self.d_in, self.d_out);
        let (xq, _, hq) = split.query(u, self.d_in, self.d_out);
        let query = Batch {
            x: xq,
            y: hq,
            n: split.q,
        };
        let mut p = self.params.to_vec();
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
                match self.step_sizes {
                    Some(steps) => {
                        for ((a, b), s) in p.iter_mut().zip(&g).zip(steps) {
                            *a -= s * b;
                        }
                    }
                    None => {
                        for (a, b) in p.iter_mut().zip(&g) {
                            *a -= self.alpha * b;
                        }
                    }
                }
                done += 1;
            }
            out.push(m.loss(&p, &query));
        }
        out
    }

    /// Mean over the users of the query loss after `steps` updates.
    pub fn mean_loss_after(&self, support: Support, protocol: Protocol, steps: usize) -> f64 {
        let total: f64 = (0..self.split.users)
            .map(|u| self.losses_after(u, support, protocol, &[steps])[0])
            .sum();
        total / self.split.users.max(1) as f64
    }

    /// Mean and standard deviation over users of the losses after 0, 1, 2 and 5 updates.
    pub fn table(&self, support: Support, protocol: Protocol) -> ([f64; 4], [f64; 4]) {
        let per_user: Vec<Vec<f64>> = (0..self.split.users)
            .map(|u| self.losses_after(u, support, protocol, &[0, 1, 2, 5]))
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
}
