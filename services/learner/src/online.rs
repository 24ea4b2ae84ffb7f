//! Online adaptation (spec/mpl.md section 5): instructions become labels
//! clip(Ĥ(I) + 0.1 Ins, 0, 1) in a support buffer of the last K states, and a few SGD steps
//! from the current adapted weights follow each instruction.
//!
//! The adapter computes in `R` (f32 by default in the learner service: an adaptation step
//! costs about 0.6x of f64 and the instruction threshold is 0.1).

use std::collections::VecDeque;

use crate::mlp::{Batch, Mlp};
use crate::real::Real;

/// The learner's per-user state.
#[derive(Debug, Clone)]
pub struct OnlineAdapter<R: Real = f32> {
    mlp: Mlp,
    meta: Vec<R>,
    params: Vec<R>,
    buffer: VecDeque<(Vec<R>, Vec<R>)>,
    capacity: usize,
    alpha: R,
    inner_steps: usize,
    updates: u32,
}

impl<R: Real> OnlineAdapter<R> {
    /// An adapter starting from the meta-trained `params`; buffer of `capacity` states.
    pub fn new(mlp: Mlp, params: &[f64], alpha: f64, inner_steps: usize, capacity: usize) -> Self {
        let params: Vec<R> = params.iter().map(|p| R::from_f64(*p)).collect();
        Self {
            mlp,
            meta: params.clone(),
            params,
            buffer: VecDeque::new(),
            capacity: capacity.max(1),
            alpha: R::from_f64(alpha),
            inner_steps,
            updates: 0,
        }
    }

    fn predict_r(&self, x: &[R]) -> Vec<R> {
        self.mlp.forward(&self.params, x, 1)
    }

    /// Ĥ = M(θ')(I).
    pub fn predict(&self, x: &[f64]) -> Vec<f64> {
        let x: Vec<R> = x.iter().map(|v| R::from_f64(*v)).collect();
        self.predict_r(&x).into_iter().map(R::to_f64).collect()
    }

    /// Takes the instruction `ins` (+1/0/−1 per behaviour, 0 also for "not judged") given in
    /// state `x`: adds the label to the buffer, then adapts.
    pub fn instruct(&mut self, x: &[f64], ins: &[i32]) {
        let x: Vec<R> = x.iter().map(|v| R::from_f64(*v)).collect();
        let (zero, one, tenth) = (R::default(), R::from_f64(1.0), R::from_f64(0.1));
        let label: Vec<R> = self
            .predict_r(&x)
            .iter()
            .zip(ins)
            .map(|(h, i)| {
                let v = *h + tenth * R::from_f64(f64::from(*i));
                if v < zero {
                    zero
                } else if v > one {
                    one
                } else {
                    v
                }
            })
            .collect();
        if self.buffer.len() == self.capacity {
            self.buffer.pop_front();
        }
        self.buffer.push_back((x, label));
        let n = self.buffer.len();
        let xs: Vec<R> = self
            .buffer
            .iter()
            .flat_map(|(x, _)| x.iter().copied())
            .collect();
        let ys: Vec<R> = self
            .buffer
            .iter()
            .flat_map(|(_, y)| y.iter().copied())
            .collect();
        for _ in 0..self.inner_steps {
            let g = self.mlp.grad(&self.params, &Batch { x: &xs, y: &ys, n });
            for (p, d) in self.params.iter_mut().zip(&g) {
                *p -= self.alpha * *d;
            }
        }
        self.updates += 1;
    }

    /// Updates applied for the current user.
    pub fn updates(&self) -> u32 {
        self.updates
    }

    /// A new user: back to the meta-trained weights, empty buffer.
    pub fn reset(&mut self) {
        self.params.clone_from(&self.meta);
        self.buffer.clear();
        self.updates = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check<R: Real>() {
        let m = Mlp::new(&[3, 8, 2]);
        let p = m.glorot(1);
        let mut a = OnlineAdapter::<R>::new(m, &p, 0.5, 1, 10);
        let x = [0.2, 0.4, 0.6];
        let before = a.predict(&x);
        for _ in 0..5 {
            a.instruct(&x, &[1, -1]);
        }
        let after = a.predict(&x);
        assert!(
            after[0] > before[0] && after[1] < before[1],
            "{before:?} -> {after:?}"
        );
        assert_eq!(a.updates(), 5);
        a.reset();
        assert_eq!(a.predict(&x), before);
    }

    #[test]
    fn instructions_move_the_prediction_their_way_and_reset_restores() {
        check::<f32>();
        check::<f64>();
    }
}
