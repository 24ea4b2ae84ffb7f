//! The offline table: loss against h* after 0, 1, 2 and 5 updates on each test user's support
//! set, per method, support (iid, single situation) and protocol (labels, instructions),
//! with the model-free reference losses of the peer (population, user mean).

use mpl_learner::dataset::{Split, Support};
use mpl_learner::eval::{Evaluator, Protocol};
use mpl_oracle::{Family, User};
use serde::Serialize;

use super::models::Trained;
use super::stats::{summary, Summary};

/// Update counts of the table.
pub const AFTER: [usize; 4] = [0, 1, 2, 5];

/// One row: a method under one support and protocol.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// The method.
    pub method: String,
    /// `iid` or `single`.
    pub support: &'static str,
    /// `labels` or `instr`.
    pub protocol: &'static str,
    /// The step α.
    pub alpha: f64,
    /// Per update count of [`AFTER`]: mean, sd and CI over users.
    pub loss: Vec<Summary>,
    /// Mean loss before any update per user type (aggressive, medium, reserved).
    pub after_0_by_type: [Option<f64>; 3],
    /// Mean loss after 2 updates per user type (aggressive, medium, reserved).
    pub after_2_by_type: [Option<f64>; 3],
}

/// The table and the references.
#[derive(Debug, Clone, Serialize)]
pub struct Table {
    /// Every row.
    pub rows: Vec<Row>,
    /// Predicting clip(m(x)), the user-blind population preference (support-free).
    pub reference_population: Summary,
    /// Predicting the mean of the user's 10 (iid) support labels.
    pub reference_user_mean: Summary,
}

impl Table {
    /// The row of `method` under support iid and the labels protocol.
    pub fn main_row(&self, method: &str) -> Option<&Row> {
        self.rows
            .iter()
            .find(|r| r.method == method && r.support == "iid" && r.protocol == "labels")
    }
}

/// Computes the table over the test users of the trained set (the eval's users).
pub fn table(trained: &Trained, users: &[User], family: Family) -> Table {
    let set = &trained.set;
    let types: Vec<usize> = users
        .iter()
        .map(|u| {
            mpl_oracle::UserType::ALL
                .iter()
                .position(|t| *t == u.user_type)
                .unwrap_or(1)
        })
        .collect();
    let mut rows = Vec::new();
    for m in &trained.methods {
        let ev = Evaluator {
            mlp: &m.model.mlp,
            params: &m.model.params,
            split: &set.test,
            d_in: set.d_in,
            d_out: set.d_out,
            alpha: m.alpha,
            step_sizes: m.model.step_sizes.as_deref(),
        };
        for (support, sname) in [(Support::Iid, "iid"), (Support::Single, "single")] {
            if support == Support::Single && !set.test.has_single() {
                continue;
            }
            for protocol in [Protocol::Labels, Protocol::Instr] {
                let per_user: Vec<Vec<f64>> = (0..set.test.users)
                    .map(|u| ev.losses_after(u, support, protocol, &AFTER))
                    .collect();
                let loss = (0..AFTER.len())
                    .map(|j| summary(&per_user.iter().map(|l| l[j]).collect::<Vec<_>>()))
                    .collect();
                let by_type = |j: usize| {
                    [0, 1, 2].map(|t| {
                        let v: Vec<f64> = per_user
                            .iter()
                            .zip(&types)
                            .filter(|(_, ty)| **ty == t)
                            .map(|(l, _)| l[j])
                            .collect();
                        super::stats::mean(&v)
                    })
                };
                rows.push(Row {
                    method: m.name.clone(),
                    support: sname,
                    protocol: protocol.name(),
                    alpha: m.alpha,
                    loss,
                    after_0_by_type: by_type(0),
                    after_2_by_type: by_type(2),
                });
            }
        }
    }
    Table {
        rows,
        reference_population: summary(&per_user_reference(&set.test, |x, _| population(family, x))),
        reference_user_mean: summary(&per_user_reference(&set.test, |_, mean| mean.to_vec())),
    }
}

/// The user-blind prediction clip(m(x)).
fn population(family: Family, x: &[f64]) -> Vec<f64> {
    let mut f = [0.0; 20];
    f.copy_from_slice(&x[..20]);
    let (m, _, _) = mpl_oracle::synth::terms(family, &f);
    m.iter().map(|v| v.clamp(0.0, 1.0)).collect()
}

/// Per user: the query loss of a predictor of (query state, mean support label).
fn per_user_reference(split: &Split, predict: impl Fn(&[f64], &[f64]) -> Vec<f64>) -> Vec<f64> {
    let (d_in, d_out) = (20, 4);
    (0..split.users)
        .map(|u| {
            let (_, ys, _) = split.support(u, Support::Iid, d_in, d_out);
            let mean: Vec<f64> = (0..d_out)
                .map(|j| ys.chunks(d_out).map(|r| r[j]).sum::<f64>() / split.k as f64)
                .collect();
            let (xq, _, hq) = split.query(u, d_in, d_out);
            let total: f64 = xq
                .chunks(d_in)
                .zip(hq.chunks(d_out))
                .map(|(x, h)| {
                    let p = predict(x, &mean);
                    0.5 * p.iter().zip(h).map(|(a, b)| (a - b).powi(2)).sum::<f64>()
                })
                .sum();
            total / split.q as f64
        })
        .collect()
}
