//! The exact Hessian-vector product H(θ) v of the loss: Pearlmutter's R-operator (the
//! directional derivative along v) applied to the forward and the backward pass.

use crate::kernel::{accumulate_grad, accumulate_weights, affine, back};
use crate::mlp::{activation_slope, Batch, Mlp, Tape};
use crate::real::Real;

/// R{δ_L} of δ_L = e σ', e = (a − y)/n: R{a}/n σ' + e (1 − 2a) R{a}, for `n` samples per task.
pub(crate) fn r_output_delta<R: Real>(out: &[R], y: &[R], r_out: &[R], n: usize) -> Vec<R> {
    let (one, two) = (R::from_f64(1.0), R::from_f64(2.0));
    let inv_n = R::from_f64(1.0 / n as f64);
    out.iter()
        .zip(y)
        .zip(r_out)
        .map(|((a, y), ra)| {
            *ra * inv_n * *a * (one - *a) + (*a - *y) * inv_n * (one - two * *a) * *ra
        })
        .collect()
}

impl Mlp {
    /// H(θ) v of the loss on `batch`.
    pub fn hvp<R: Real>(&self, params: &[R], batch: &Batch<R>, v: &[R]) -> Vec<R> {
        let (_, _, tape) = self.loss_grad_tape(params, batch);
        self.hvp_on_tape(params, batch, &tape, v)
    }

    /// H(θ) v reusing the passes of [`Mlp::loss_grad_tape`] at the same `params` and `batch`
    /// (what exact MAML does: the support gradient at θ, then H_s(θ) ∇L_q). Bit-identical to
    /// [`Mlp::hvp`].
    pub fn hvp_on_tape<R: Real>(
        &self,
        params: &[R],
        batch: &Batch<R>,
        tape: &Tape<R>,
        v: &[R],
    ) -> Vec<R> {
        let (zero, one, two) = (R::default(), R::from_f64(1.0), R::from_f64(2.0));
        let n = batch.n;
        let nl = self.layers.len();
        let acts = &tape.acts;
        // Forward: R{z_l} = R{a_{l-1}} W_l + a_{l-1} V_W + V_b; R{a_l} = f'(z_l) R{z_l}.
        let mut r_acts: Vec<Vec<R>> = vec![vec![zero; n * self.d_in()]];
        for (li, l) in self.layers.iter().enumerate() {
            let mut rz = vec![zero; n * l.dout];
            affine(
                &r_acts[li],
                &params[l.w..l.b],
                Some(&v[l.b..l.b + l.dout]),
                n,
                l.din,
                l.dout,
                &mut rz,
            );
            let mut extra = vec![zero; n * l.dout];
            affine(&acts[li], &v[l.w..l.b], None, n, l.din, l.dout, &mut extra);
            for ((r, e), a) in rz.iter_mut().zip(&extra).zip(&acts[li + 1]) {
                *r = (*r + *e) * activation_slope(li == nl - 1, *a);
            }
            r_acts.push(rz);
        }
        let out = &acts[nl];
        let r_out = &r_acts[nl];
        let mut r_delta = r_output_delta(out, batch.y, r_out, n);
        let mut hv = vec![zero; self.n_params()];
        for li in (0..nl).rev() {
            let l = self.layers[li];
            let delta = &tape.deltas[li];
            let (hw, hb) = hv[l.w..l.b + l.dout].split_at_mut(l.din * l.dout);
            // R{g_W} = R{a_{l-1}}ᵀ δ + a_{l-1}ᵀ R{δ}; R{g_b} = Σ R{δ}.
            accumulate_weights(&r_acts[li], delta, n, l.din, l.dout, hw);
            accumulate_grad(&acts[li], &r_delta, n, l.din, l.dout, hw, hb);
            if li > 0 {
                let back_d = &tape.back[li];
                let mut back_rd = vec![zero; n * l.din];
                back(&r_delta, &params[l.w..l.b], n, l.din, l.dout, &mut back_rd);
                let mut back_dv = vec![zero; n * l.din];
                back(delta, &v[l.w..l.b], n, l.din, l.dout, &mut back_dv);
                let a = &acts[li];
                let ra = &r_acts[li];
                // δ_{l-1} = (δ Wᵀ) t', t' = 1 − a²; R{t'} = −2 a R{a}.
                r_delta = (0..n * l.din)
                    .map(|k| {
                        let t = one - a[k] * a[k];
                        (back_rd[k] + back_dv[k]) * t + back_d[k] * (-(two * a[k] * ra[k]))
                    })
                    .collect();
            }
        }
        hv
    }
}

#[cfg(test)]
mod tests {
    use crate::mlp::{test_data as data, Batch, Mlp};

    #[test]
    fn hvp_matches_finite_differences_of_gradients() {
        let m = Mlp::new(&[5, 7, 6, 3]);
        let p = m
            .glorot(2)
            .iter()
            .enumerate()
            .map(|(i, w)| w + 0.05 * (i as f64).sin())
            .collect::<Vec<_>>();
        let (x, y) = data(6, 5, 3);
        let b = Batch { x: &x, y: &y, n: 6 };
        let v: Vec<f64> = (0..m.n_params()).map(|i| (1.3 * i as f64).cos()).collect();
        let hv = m.hvp(&p, &b, &v);
        let eps = 1e-5;
        let plus: Vec<f64> = p.iter().zip(&v).map(|(a, d)| a + eps * d).collect();
        let minus: Vec<f64> = p.iter().zip(&v).map(|(a, d)| a - eps * d).collect();
        let (gp, gm) = (m.grad(&plus, &b), m.grad(&minus, &b));
        for i in 0..m.n_params() {
            let fd = (gp[i] - gm[i]) / (2.0 * eps);
            assert!(
                (fd - hv[i]).abs() < 1e-7 * (1.0 + fd.abs()),
                "entry {i}: fd {fd} vs {}",
                hv[i]
            );
        }
    }
}
