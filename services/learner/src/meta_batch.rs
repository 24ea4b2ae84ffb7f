//! Exact one-step MAML over a group of tasks at once: the passes at the shared θ (the support
//! pass and the Hessian-vector product's products with W) run once on the tasks' rows stacked,
//! and the Hessian-vector products are summed inside one weight-gradient product, since only
//! the meta-batch's sum Σ_t (I − α H_s,t) ∇L_q,t is needed. Per task remain the support
//! gradient (θ'_t differs per task), the query pass at θ'_t and the products with v_t. A group's
//! sums are in the group's precision R (the training loop adds the groups up in f64).

use crate::hvp::r_output_delta;
use crate::kernel::{accumulate_grad, accumulate_weights, affine, affine_add, back, back_add};
use crate::maml::Task;
use crate::mlp::{activation_slope, output_delta, Mlp, Tape};
use crate::real::Real;

/// The stacked support pass of a group: activations, δ and δWᵀ per layer, and each task's
/// support gradient.
struct Stacked<R> {
    /// Activations, δ_l and δ_l W_lᵀ of every layer, the tasks' rows one after another.
    tape: Tape<R>,
    /// ∇L_s,t(θ) per task.
    grads: Vec<Vec<R>>,
    /// The support labels, stacked.
    ys: Vec<R>,
}

/// Rows of task `t` in a stacked array of `width` columns, `n` rows per task.
fn rows<R>(v: &[R], t: usize, n: usize, width: usize) -> &[R] {
    &v[t * n * width..(t + 1) * n * width]
}

/// As [`rows`], mutable.
fn rows_mut<R>(v: &mut [R], t: usize, n: usize, width: usize) -> &mut [R] {
    &mut v[t * n * width..(t + 1) * n * width]
}

impl Mlp {
    /// The support pass at θ of every task in `tasks` (each with `n` support rows), stacked.
    fn support_stacked<R: Real>(&self, params: &[R], tasks: &[Task<R>], n: usize) -> Stacked<R> {
        let nl = self.layers.len();
        let rows_all = tasks.len() * n;
        let (d_in, d_out) = (self.d_in(), self.d_out());
        let mut x = Vec::with_capacity(rows_all * d_in);
        let mut y = Vec::with_capacity(rows_all * d_out);
        for t in tasks {
            x.extend_from_slice(&t.support.x[..n * d_in]);
            y.extend_from_slice(&t.support.y[..n * d_out]);
        }
        let acts = self.trace(params, &x, rows_all);
        let mut delta = output_delta(&acts[nl], &y, n);
        let mut s = Stacked {
            tape: Tape::of_layers(nl),
            grads: vec![vec![R::default(); self.n_params()]; tasks.len()],
            ys: Vec::new(),
        };
        for li in (0..nl).rev() {
            let l = self.layers[li];
            for (t, g) in s.grads.iter_mut().enumerate() {
                let (gw, gb) = g[l.w..l.b + l.dout].split_at_mut(l.din * l.dout);
                let a = rows(&acts[li], t, n, l.din);
                accumulate_grad(a, rows(&delta, t, n, l.dout), n, l.din, l.dout, gw, gb);
            }
            self.step_back(li, params, rows_all, &acts, &mut delta, &mut s.tape);
        }
        s.tape.acts = acts;
        s.ys = y;
        s
    }

    /// Σ_t H_s,t(θ) v_t over the tasks of the stacked support pass `s`, the Hessian of each
    /// task's own support loss along its own vector `vs[t]` (Pearlmutter's R-operator, as
    /// [`Mlp::hvp_on_tape`], with the shared-θ products stacked).
    fn hvp_sum<R: Real>(&self, params: &[R], s: &Stacked<R>, n: usize, vs: &[Vec<R>]) -> Vec<R> {
        let (zero, one, two) = (R::default(), R::from_f64(1.0), R::from_f64(2.0));
        let nl = self.layers.len();
        let tasks = vs.len();
        let rows_all = tasks * n;
        let acts = &s.tape.acts;
        // Forward: R{z_l} = R{a_{l-1}} W_l + a_{l-1} V_W + V_b, R{a_0} = 0; R{a_l} = f'(z_l) R{z_l}.
        let mut r_acts: Vec<Vec<R>> = vec![Vec::new()];
        for (li, l) in self.layers.iter().enumerate() {
            let mut rz = vec![zero; rows_all * l.dout];
            if li > 0 {
                affine(
                    &r_acts[li],
                    &params[l.w..l.b],
                    None,
                    rows_all,
                    l.din,
                    l.dout,
                    &mut rz,
                );
            }
            for (t, v) in vs.iter().enumerate() {
                let a = rows(&acts[li], t, n, l.din);
                let rz_t = rows_mut(&mut rz, t, n, l.dout);
                for row in rz_t.chunks_exact_mut(l.dout) {
                    row.iter_mut()
                        .zip(&v[l.b..l.b + l.dout])
                        .for_each(|(r, vb)| *r += *vb);
                }
                affine_add(a, &v[l.w..l.b], n, l.din, l.dout, rz_t);
            }
            for (r, a) in rz.iter_mut().zip(&acts[li + 1]) {
                *r *= activation_slope(li == nl - 1, *a);
            }
            r_acts.push(rz);
        }
        let mut r_delta = r_output_delta(&acts[nl], &s.ys, &r_acts[nl], n);
        let mut hv = vec![zero; self.n_params()];
        for li in (0..nl).rev() {
            let l = self.layers[li];
            let delta = &s.tape.deltas[li];
            let (hw, hb) = hv[l.w..l.b + l.dout].split_at_mut(l.din * l.dout);
            // Σ_t R{g_W,t} = Σ_t R{a}ᵀ δ + aᵀ R{δ}: the tasks' rows stacked, summed in one
            // product (R{a_0} = 0 adds nothing); R{g_b} = Σ R{δ}.
            if li > 0 {
                accumulate_weights(&r_acts[li], delta, rows_all, l.din, l.dout, hw);
            }
            accumulate_grad(&acts[li], &r_delta, rows_all, l.din, l.dout, hw, hb);
            if li > 0 {
                let mut back_r = vec![zero; rows_all * l.din];
                back(
                    &r_delta,
                    &params[l.w..l.b],
                    rows_all,
                    l.din,
                    l.dout,
                    &mut back_r,
                );
                for (t, v) in vs.iter().enumerate() {
                    let d_t = rows(delta, t, n, l.dout);
                    let out = rows_mut(&mut back_r, t, n, l.din);
                    back_add(d_t, &v[l.w..l.b], n, l.din, l.dout, out);
                }
                let (a, ra, back_d) = (&acts[li], &r_acts[li], &s.tape.back[li]);
                // δ_{l-1} = (δ Wᵀ) t', t' = 1 − a²; R{t'} = −2 a R{a}.
                r_delta = (0..rows_all * l.din)
                    .map(|k| {
                        let t = one - a[k] * a[k];
                        back_r[k] * t + back_d[k] * (-(two * a[k] * ra[k]))
                    })
                    .collect();
            }
        }
        hv
    }

    /// Σ over `tasks` of the exact one-step MAML meta-gradient (I − α H_s,t(θ)) ∇L_q,t(θ'_t),
    /// θ'_t = θ − α ∇L_s,t(θ), and Σ_t L_q,t(θ'_t). Every task needs the same number of
    /// support rows. Equal to the sum of [`crate::maml_gradient`] with one step up to the
    /// order of the sums.
    pub fn maml_sum_one_step<R: Real>(
        &self,
        params: &[R],
        tasks: &[Task<R>],
        alpha: f64,
    ) -> (f64, Vec<R>) {
        let Some(first) = tasks.first() else {
            return (0.0, vec![R::default(); self.n_params()]);
        };
        let n = first.support.n;
        assert!(
            tasks.iter().all(|t| t.support.n == n),
            "every task of a stacked group needs the same number of support rows"
        );
        let s = self.support_stacked(params, tasks, n);
        let a = R::from_f64(alpha);
        let mut loss = 0.0;
        let mut sum_v = vec![R::default(); self.n_params()];
        let vs: Vec<Vec<R>> = tasks
            .iter()
            .zip(&s.grads)
            .map(|(t, g)| {
                let adapted: Vec<R> = params.iter().zip(g).map(|(p, d)| *p - a * *d).collect();
                let (l, v) = self.loss_grad(&adapted, &t.query);
                loss += l;
                for (sv, vi) in sum_v.iter_mut().zip(&v) {
                    *sv += *vi;
                }
                v
            })
            .collect();
        let hv = self.hvp_sum(params, &s, n, &vs);
        for (g, h) in sum_v.iter_mut().zip(&hv) {
            *g -= a * *h;
        }
        (loss, sum_v)
    }
}

#[cfg(test)]
mod tests {
    use crate::maml::{maml_gradient, Task};
    use crate::mlp::{test_data, Batch, Mlp};

    /// The stacked sum equals the per-task meta-gradients summed, for groups of 1 to 4 tasks.
    #[test]
    fn the_stacked_sum_equals_the_per_task_meta_gradients() {
        let m = Mlp::new(&[5, 7, 6, 3]);
        let p: Vec<f64> = m
            .glorot(9)
            .iter()
            .enumerate()
            .map(|(i, w)| w + 0.05 * (i as f64).sin())
            .collect();
        let (x, y) = test_data(4 * 6, 5, 3);
        let (xq, yq) = test_data(4 * 3 + 1, 5, 3);
        let task = |t: usize| Task {
            support: Batch {
                x: &x[t * 6 * 5..(t + 1) * 6 * 5],
                y: &y[t * 6 * 3..(t + 1) * 6 * 3],
                n: 6,
            },
            query: Batch {
                x: &xq[(t * 3 + 1) * 5..(t * 3 + 4) * 5],
                y: &yq[(t * 3 + 1) * 3..(t * 3 + 4) * 3],
                n: 3,
            },
        };
        for group in 1..=4 {
            let tasks: Vec<Task> = (0..group).map(task).collect();
            let (loss, g) = m.maml_sum_one_step(&p, &tasks, 0.5);
            let mut want = vec![0.0; m.n_params()];
            let mut want_loss = 0.0;
            for t in &tasks {
                let (l, gt) = maml_gradient(&m, &p, t, 0.5, 1);
                want_loss += l;
                want.iter_mut().zip(&gt).for_each(|(w, v)| *w += v);
            }
            assert!(
                (loss - want_loss).abs() < 1e-14 * want_loss.max(1.0),
                "{loss} {want_loss}"
            );
            let norm = want.iter().map(|v| v * v).sum::<f64>().sqrt();
            for (i, (a, b)) in g.iter().zip(&want).enumerate() {
                assert!(
                    (a - b).abs() < 1e-13 * norm,
                    "group {group} entry {i}: {a} vs {b}"
                );
            }
            // Second order: the Hessian term is really there.
            let first_order: f64 = tasks
                .iter()
                .map(|t| crate::fomaml_gradient(&m, &p, t, 0.5, 1).1[0])
                .sum();
            assert!(
                (first_order - g[0]).abs() > 1e-6,
                "{first_order} vs {}",
                g[0]
            );
        }
    }
}
