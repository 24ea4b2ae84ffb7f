//! The multilayer perceptron M(θ): tanh hidden layers, sigmoid output, squared-error loss,
//! with its gradient and its exact Hessian-vector product.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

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
struct Layer {
    w: usize,
    b: usize,
    din: usize,
    dout: usize,
}

/// The architecture (layer sizes); parameters are a separate flat vector.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Mlp {
    sizes: Vec<usize>,
    layers: Vec<Layer>,
}

/// z = a W + b for `n` rows (`a`: n × din, `w`: din × dout).
#[inline(always)]
fn affine_kernel<R: Real>(
    a: &[R],
    w: &[R],
    b: Option<&[R]>,
    n: usize,
    din: usize,
    dout: usize,
    z: &mut [R],
) {
    for i in 0..n {
        let zi = &mut z[i * dout..(i + 1) * dout];
        match b {
            Some(b) => zi.copy_from_slice(b),
            None => zi.fill(R::default()),
        }
        for k in 0..din {
            let aik = a[i * din + k];
            for (zij, wkj) in zi.iter_mut().zip(&w[k * dout..(k + 1) * dout]) {
                *zij += aik * *wkj;
            }
        }
    }
}

/// gW += aᵀ d and gb += Σ_i d (`a`: n × din, `d`: n × dout).
#[inline(always)]
fn accumulate_grad_kernel<R: Real>(
    a: &[R],
    d: &[R],
    n: usize,
    din: usize,
    dout: usize,
    gw: &mut [R],
    gb: &mut [R],
) {
    for i in 0..n {
        let di = &d[i * dout..(i + 1) * dout];
        for k in 0..din {
            let aik = a[i * din + k];
            for (g, dij) in gw[k * dout..(k + 1) * dout].iter_mut().zip(di) {
                *g += aik * *dij;
            }
        }
        for (g, dij) in gb.iter_mut().zip(di) {
            *g += *dij;
        }
    }
}

/// out = d Wᵀ (`d`: n × dout, `w`: din × dout, `out`: n × din).
#[inline(always)]
fn back_kernel<R: Real>(d: &[R], w: &[R], n: usize, din: usize, dout: usize, out: &mut [R]) {
    // Wᵀ first, so the inner loop runs over contiguous memory and vectorises; the sum over j
    // still runs in order, as a dot product would.
    let mut wt = vec![R::default(); din * dout];
    for k in 0..din {
        for j in 0..dout {
            wt[j * din + k] = w[k * dout + j];
        }
    }
    for i in 0..n {
        let oi = &mut out[i * din..(i + 1) * din];
        oi.fill(R::default());
        for j in 0..dout {
            let dij = d[i * dout + j];
            for (o, v) in oi.iter_mut().zip(&wt[j * din..(j + 1) * din]) {
                *o += dij * *v;
            }
        }
    }
}

/// Runs `$kernel` compiled for AVX2+FMA when the CPU has them (detected once at run time),
/// else for the baseline target: same arithmetic order, so results do not depend on the CPU
/// beyond FMA contraction, which Rust never applies implicitly.
macro_rules! dispatch {
    ($vis:vis fn $name:ident => $kernel:ident ( $($arg:ident : $ty:ty),* )) => {
        $vis fn $name<R: Real>($($arg: $ty),*) {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2,fma")]
                unsafe fn wide<R: Real>($($arg: $ty),*) {
                    $kernel::<R>($($arg),*)
                }
                if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
                    // SAFETY: the CPU supports the features `wide` was compiled for.
                    return unsafe { wide::<R>($($arg),*) };
                }
            }
            $kernel::<R>($($arg),*)
        }
    };
}

dispatch!(fn affine => affine_kernel(a: &[R], w: &[R], b: Option<&[R]>, n: usize, din: usize, dout: usize, z: &mut [R]));
dispatch!(fn accumulate_grad => accumulate_grad_kernel(a: &[R], d: &[R], n: usize, din: usize, dout: usize, gw: &mut [R], gb: &mut [R]));
dispatch!(fn back => back_kernel(d: &[R], w: &[R], n: usize, din: usize, dout: usize, out: &mut [R]));

fn sigmoid<R: Real>(z: R) -> R {
    let one = R::from_f64(1.0);
    one / (one + (-z).exp())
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
    fn trace<R: Real>(&self, params: &[R], x: &[R], n: usize) -> Vec<Vec<R>> {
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
            for v in &mut z {
                *v = if li == last { sigmoid(*v) } else { v.tanh() };
            }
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
        let n = batch.n;
        let acts = self.trace(params, batch.x, n);
        let out = &acts[acts.len() - 1];
        let loss = 0.5
            * out
                .iter()
                .zip(batch.y)
                .map(|(o, y)| (o.to_f64() - y.to_f64()).powi(2))
                .sum::<f64>()
            / n as f64;
        let mut grad = vec![R::default(); self.n_params()];
        // δ_L = (a_L − y)/n ⊙ σ'(z_L), σ' = a(1 − a).
        let (inv_n, one) = (R::from_f64(1.0 / n as f64), R::from_f64(1.0));
        let mut delta: Vec<R> = out
            .iter()
            .zip(batch.y)
            .map(|(a, y)| (*a - *y) * inv_n * *a * (one - *a))
            .collect();
        for li in (0..self.layers.len()).rev() {
            let l = self.layers[li];
            let (gw, gb) = grad[l.w..l.b + l.dout].split_at_mut(l.din * l.dout);
            accumulate_grad(&acts[li], &delta, n, l.din, l.dout, gw, gb);
            if li > 0 {
                let mut prev = vec![R::default(); n * l.din];
                back(&delta, &params[l.w..l.b], n, l.din, l.dout, &mut prev);
                // tanh' = 1 − a².
                for (p, a) in prev.iter_mut().zip(&acts[li]) {
                    *p *= one - *a * *a;
                }
                delta = prev;
            }
        }
        (loss, grad)
    }

    /// The gradient ∇L(θ) alone.
    pub fn grad<R: Real>(&self, params: &[R], batch: &Batch<R>) -> Vec<R> {
        self.loss_grad(params, batch).1
    }

    /// The exact Hessian-vector product H(θ) v of the loss: the R-operator (directional
    /// derivative along v) applied to the forward and the backward pass.
    pub fn hvp<R: Real>(&self, params: &[R], batch: &Batch<R>, v: &[R]) -> Vec<R> {
        let (zero, one, two) = (R::default(), R::from_f64(1.0), R::from_f64(2.0));
        let n = batch.n;
        let nl = self.layers.len();
        let acts = self.trace(params, batch.x, n);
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
                let fprime = if li == nl - 1 {
                    *a * (one - *a)
                } else {
                    one - *a * *a
                };
                *r = (*r + *e) * fprime;
            }
            r_acts.push(rz);
        }
        let out = &acts[nl];
        let r_out = &r_acts[nl];
        let inv_n = R::from_f64(1.0 / n as f64);
        // δ_L = e σ', e = (a − y)/n: R{δ_L} = R{a}/n σ' + e (1 − 2a) R{a}.
        let mut delta: Vec<R> = out
            .iter()
            .zip(batch.y)
            .map(|(a, y)| (*a - *y) * inv_n * *a * (one - *a))
            .collect();
        let mut r_delta: Vec<R> = out
            .iter()
            .zip(batch.y)
            .zip(r_out)
            .map(|((a, y), ra)| {
                *ra * inv_n * *a * (one - *a) + (*a - *y) * inv_n * (one - two * *a) * *ra
            })
            .collect();
        let mut hv = vec![zero; self.n_params()];
        for li in (0..nl).rev() {
            let l = self.layers[li];
            let (hw, hb) = hv[l.w..l.b + l.dout].split_at_mut(l.din * l.dout);
            // R{g_W} = R{a_{l-1}}ᵀ δ + a_{l-1}ᵀ R{δ}; R{g_b} = Σ R{δ}.
            accumulate_grad(
                &r_acts[li],
                &delta,
                n,
                l.din,
                l.dout,
                hw,
                &mut vec![zero; l.dout],
            );
            accumulate_grad(&acts[li], &r_delta, n, l.din, l.dout, hw, hb);
            if li > 0 {
                let w = &params[l.w..l.b];
                let mut back_d = vec![zero; n * l.din];
                back(&delta, w, n, l.din, l.dout, &mut back_d);
                let mut back_rd = vec![zero; n * l.din];
                back(&r_delta, w, n, l.din, l.dout, &mut back_rd);
                let mut back_dv = vec![zero; n * l.din];
                back(&delta, &v[l.w..l.b], n, l.din, l.dout, &mut back_dv);
                let a = &acts[li];
                let ra = &r_acts[li];
                // δ_{l-1} = (δ Wᵀ) t', t' = 1 − a²; R{t'} = −2 a R{a}.
                let mut next = vec![zero; n * l.din];
                let mut r_next = vec![zero; n * l.din];
                for k in 0..n * l.din {
                    let t = one - a[k] * a[k];
                    next[k] = back_d[k] * t;
                    r_next[k] = (back_rd[k] + back_dv[k]) * t + back_d[k] * (-(two * a[k] * ra[k]));
                }
                delta = next;
                r_delta = r_next;
            }
        }
        hv
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn data(n: usize, din: usize, dout: usize) -> (Vec<f64>, Vec<f64>) {
        let x = (0..n * din).map(|i| (0.37 * i as f64).sin()).collect();
        let y = (0..n * dout)
            .map(|i| 0.5 + 0.4 * (0.91 * i as f64).cos())
            .collect();
        (x, y)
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
