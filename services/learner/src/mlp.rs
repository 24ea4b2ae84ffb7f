//! The multilayer perceptron M(θ): tanh hidden layers, sigmoid output, squared-error loss,
//! with its gradient and its exact Hessian-vector product.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::kernel::{accumulate_grad, affine, back};
use crate::real::Real;

/// A batch of `n` samples: inputs `x` (`n × d_in`, row-major) and labels `y` (`n × d_out`).
#[derive(Debug, Clone, Copy)]
pub struct Batch<'a, R = f64> {
    /// Inputs, row-major.
    pub x: &'a [R],
    /// Labels, row-major.
    pub y: &'a [R],
    /// Number of samples.
    pub n: usize,
}

/// Where one layer's weights and bias sit in the flat parameter vector.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Layer {
    pub(crate) w: usize,
    pub(crate) b: usize,
    pub(crate) din: usize,
    pub(crate) dout: usize,
}

/// What the forward and backward passes of [`Mlp::loss_grad_tape`] leave behind, so that a
/// Hessian-vector product at the same θ and batch need not redo them.
#[derive(Debug, Clone)]
pub struct Tape<R> {
    /// Activations `[x, a_1, ..., a_L]`.
    pub(crate) acts: Vec<Vec<R>>,
    /// δ_l, the loss gradient with respect to each layer's pre-activation.
    pub(crate) deltas: Vec<Vec<R>>,
    /// δ_l W_lᵀ (layers after the first), before the tanh derivative.
    pub(crate) back: Vec<Vec<R>>,
}

impl<R: Clone> Tape<R> {
    /// A tape for `nl` layers, before the backward pass fills it.
    pub(crate) fn of_layers(nl: usize) -> Self {
        Self {
            acts: Vec::new(),
            deltas: vec![Vec::new(); nl],
            back: vec![Vec::new(); nl],
        }
    }
}

/// The architecture (layer sizes); parameters are a separate flat vector.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Mlp {
    sizes: Vec<usize>,
    pub(crate) layers: Vec<Layer>,
}

fn sigmoid<R: Real>(z: R) -> R {
    let one = R::from_f64(1.0);
    one / (one + (-z).exp())
}

/// The layer's activation in place: sigmoid on the output layer, tanh on the hidden ones.
pub(crate) fn activate<R: Real>(output_layer: bool, z: &mut [R]) {
    if output_layer {
        z.iter_mut().for_each(|v| *v = sigmoid(*v));
    } else {
        R::tanh_in_place(z);
    }
}

/// f'(z) of the layer's activation from its output a: σ' = a(1 − a) on the output layer,
/// tanh' = 1 − a² on the hidden ones.
pub(crate) fn activation_slope<R: Real>(output_layer: bool, a: R) -> R {
    let one = R::from_f64(1.0);
    if output_layer {
        a * (one - a)
    } else {
        one - a * a
    }
}

/// δ_L = (a_L − y)/n ⊙ σ'(z_L), σ' = a(1 − a), for `n` samples per task.
pub(crate) fn output_delta<R: Real>(out: &[R], y: &[R], n: usize) -> Vec<R> {
    let (inv_n, one) = (R::from_f64(1.0 / n as f64), R::from_f64(1.0));
    out.iter()
        .zip(y)
        .map(|(a, y)| (*a - *y) * inv_n * *a * (one - *a))
        .collect()
}

/// δ_{l-1} = (δ_l W_lᵀ) ⊙ tanh'(z_{l-1}), tanh' = 1 − a².
pub(crate) fn tanh_backward<R: Real>(back: &[R], acts: &[R]) -> Vec<R> {
    let one = R::from_f64(1.0);
    back.iter()
        .zip(acts)
        .map(|(p, a)| *p * (one - *a * *a))
        .collect()
}

impl Mlp {
    /// A network with these layer sizes, e.g. `[20, 64, 64, 4]`.
    pub fn new(sizes: &[usize]) -> Self {
        assert!(
            sizes.len() >= 2 && sizes.iter().all(|s| *s > 0),
            "an MLP needs at least two non-zero layer sizes"
        );
        let mut layers = Vec::new();
        let mut off = 0;
        for win in sizes.windows(2) {
            let (din, dout) = (win[0], win[1]);
            layers.push(Layer {
                w: off,
                b: off + din * dout,
                din,
                dout,
            });
            off += din * dout + dout;
        }
        Self {
            sizes: sizes.to_vec(),
            layers,
        }
    }

    /// The paper's network, 20 → 64 → 64 → 4.
    pub fn paper() -> Self {
        Self::new(&[20, 64, 64, 4])
    }

    /// Layer sizes.
    pub fn sizes(&self) -> &[usize] {
        &self.sizes
    }

    /// Input width d_in.
    pub fn d_in(&self) -> usize {
        self.sizes[0]
    }

    /// Output width d_out.
    pub fn d_out(&self) -> usize {
        *self.sizes.last().unwrap_or(&0)
    }

    /// Number of parameters |θ|.
    pub fn n_params(&self) -> usize {
        self.layers.last().map(|l| l.b + l.dout).unwrap_or(0)
    }

    /// Glorot-uniform weights (limit √(6 / (fan_in + fan_out))), zero biases, from `seed`.
    pub fn glorot(&self, seed: u64) -> Vec<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut p = vec![0.0; self.n_params()];
        for l in &self.layers {
            let lim = (6.0 / (l.din + l.dout) as f64).sqrt();
            for w in &mut p[l.w..l.w + l.din * l.dout] {
                *w = rng.random_range(-lim..lim);
            }
        }
        p
    }

    /// Activations of every layer for `n` inputs: `[x, a_1, ..., a_L]`.
    pub(crate) fn trace<R: Real>(&self, params: &[R], x: &[R], n: usize) -> Vec<Vec<R>> {
        let mut acts = vec![x.to_vec()];
        let last = self.layers.len() - 1;
        for (li, l) in self.layers.iter().enumerate() {
            let mut z = vec![R::default(); n * l.dout];
            affine(
                &acts[li],
                &params[l.w..l.b],
                Some(&params[l.b..l.b + l.dout]),
                n,
                l.din,
                l.dout,
                &mut z,
            );
            activate(li == last, &mut z);
            acts.push(z);
        }
        acts
    }

    /// Ĥ = M(θ)(x) for `n` inputs (`n × d_out`, row-major).
    pub fn forward<R: Real>(&self, params: &[R], x: &[R], n: usize) -> Vec<R> {
        self.trace(params, x, n).pop().unwrap_or_default()
    }

    /// L = mean over samples of ½ Σ_j (Ĥ_j − y_j)².
    pub fn loss<R: Real>(&self, params: &[R], batch: &Batch<R>) -> f64 {
        let out = self.forward(params, batch.x, batch.n);
        0.5 * out
            .iter()
            .zip(batch.y)
            .map(|(o, y)| (o.to_f64() - y.to_f64()).powi(2))
            .sum::<f64>()
            / batch.n as f64
    }

    /// The loss and its gradient ∇L(θ).
    pub fn loss_grad<R: Real>(&self, params: &[R], batch: &Batch<R>) -> (f64, Vec<R>) {
        let (loss, grad, _) = self.loss_grad_tape(params, batch);
        (loss, grad)
    }

    /// The loss, its gradient, and the [`Tape`] of both passes for a Hessian-vector product
    /// at the same θ and batch ([`Mlp::hvp_on_tape`]).
    pub fn loss_grad_tape<R: Real>(
        &self,
        params: &[R],
        batch: &Batch<R>,
    ) -> (f64, Vec<R>, Tape<R>) {
        let n = batch.n;
        let nl = self.layers.len();
        let acts = self.trace(params, batch.x, n);
        let out = &acts[nl];
        let loss = 0.5
            * out
                .iter()
                .zip(batch.y)
                .map(|(o, y)| (o.to_f64() - y.to_f64()).powi(2))
                .sum::<f64>()
            / n as f64;
        let mut grad = vec![R::default(); self.n_params()];
        let mut delta = output_delta(out, batch.y, n);
        let mut tape = Tape::of_layers(nl);
        for li in (0..nl).rev() {
            let l = self.layers[li];
            let (gw, gb) = grad[l.w..l.b + l.dout].split_at_mut(l.din * l.dout);
            accumulate_grad(&acts[li], &delta, n, l.din, l.dout, gw, gb);
            self.step_back(li, params, n, &acts, &mut delta, &mut tape);
        }
        tape.acts = acts;
        (loss, grad, tape)
    }

    /// Moves δ of layer `li` (over `n` rows) one layer back, δ ← f'(a_li) ⊙ δ W_liᵀ, and
    /// keeps on `tape` the layer's δ and δ W_liᵀ (the first layer keeps δ alone).
    pub(crate) fn step_back<R: Real>(
        &self,
        li: usize,
        params: &[R],
        n: usize,
        acts: &[Vec<R>],
        delta: &mut Vec<R>,
        tape: &mut Tape<R>,
    ) {
        if li == 0 {
            tape.deltas[0] = std::mem::take(delta);
            return;
        }
        let l = self.layers[li];
        let mut back_d = vec![R::default(); n * l.din];
        back(delta, &params[l.w..l.b], n, l.din, l.dout, &mut back_d);
        let prev = tanh_backward(&back_d, &acts[li]);
        tape.back[li] = back_d;
        tape.deltas[li] = std::mem::replace(delta, prev);
    }

    /// The gradient ∇L(θ) alone.
    pub fn grad<R: Real>(&self, params: &[R], batch: &Batch<R>) -> Vec<R> {
        self.loss_grad(params, batch).1
    }
}

/// Deterministic inputs and labels for the finite-difference tests of this crate.
#[cfg(test)]
pub(crate) fn test_data(n: usize, din: usize, dout: usize) -> (Vec<f64>, Vec<f64>) {
    let x = (0..n * din).map(|i| (0.37 * i as f64).sin()).collect();
    let y = (0..n * dout)
        .map(|i| 0.5 + 0.4 * (0.91 * i as f64).cos())
        .collect();
    (x, y)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn data(n: usize, din: usize, dout: usize) -> (Vec<f64>, Vec<f64>) {
        test_data(n, din, dout)
    }

    #[test]
    fn gradient_matches_central_finite_differences() {
        let m = Mlp::new(&[5, 7, 6, 3]);
        let p = m
            .glorot(1)
            .iter()
            .enumerate()
            .map(|(i, w)| w + 0.05 * (i as f64).cos())
            .collect::<Vec<_>>();
        let (x, y) = data(4, 5, 3);
        let b = Batch { x: &x, y: &y, n: 4 };
        let g = m.grad(&p, &b);
        let eps = 1e-6;
        for i in 0..m.n_params() {
            let (mut pp, mut pm) = (p.clone(), p.clone());
            pp[i] += eps;
            pm[i] -= eps;
            let fd = (m.loss(&pp, &b) - m.loss(&pm, &b)) / (2.0 * eps);
            assert!(
                (fd - g[i]).abs() < 1e-8 * (1.0 + fd.abs()),
                "param {i}: fd {fd} vs {}",
                g[i]
            );
        }
    }

    #[test]
    fn f32_gradient_agrees_with_f64() {
        let m = Mlp::paper();
        let p = m.glorot(5);
        let (x, y) = data(10, 20, 4);
        let g64 = m.grad(
            &p,
            &Batch {
                x: &x,
                y: &y,
                n: 10,
            },
        );
        let (p32, x32, y32): (Vec<f32>, Vec<f32>, Vec<f32>) = (
            p.iter().map(|v| *v as f32).collect(),
            x.iter().map(|v| *v as f32).collect(),
            y.iter().map(|v| *v as f32).collect(),
        );
        let g32 = m.grad(
            &p32,
            &Batch {
                x: &x32,
                y: &y32,
                n: 10,
            },
        );
        let norm = g64.iter().map(|v| v * v).sum::<f64>().sqrt();
        let err = g64
            .iter()
            .zip(&g32)
            .map(|(a, b)| (a - f64::from(*b)).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(err / norm < 1e-5, "relative error {}", err / norm);
    }

    #[test]
    fn glorot_is_seeded_and_bounded() {
        let m = Mlp::paper();
        assert_eq!(m.n_params(), 5764);
        let p = m.glorot(7);
        assert_eq!(p, m.glorot(7));
        assert_ne!(p, m.glorot(8));
        let lim = (6.0f64 / 84.0).sqrt();
        assert!(p[..20 * 64].iter().all(|w| w.abs() <= lim));
        assert!(p[20 * 64..20 * 64 + 64].iter().all(|b| *b == 0.0));
    }
}
