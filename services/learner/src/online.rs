//! Online adaptation (spec/mpl.md section 5): instructions become labels
//! clip(Ĥ(I) + 0.1 Ins, 0, 1) in a support buffer of the last K states, and a few SGD steps
//! from the current adapted weights follow each instruction.

use std::collections::VecDeque;

use crate::mlp::{Batch, Mlp};

/// The learner's per-user state.
#[derive(Debug, Clone)]
pub struct OnlineAdapter {
    mlp: Mlp,
    meta: Vec<f64>,
    params: Vec<f64>,
    buffer: VecDeque<(Vec<f64>, Vec<f64>)>,
    capacity: usize,
    alpha: f64,
    inner_steps: usize,
    updates: u32,
}

impl OnlineAdapter {
    /// An adapter starting from the meta-trained `params`; buffer of `capacity` states.
    pub fn new(
        mlp: Mlp,
        params: Vec<f64>,
        alpha: f64,
        inner_steps: usize,
        capacity: usize,
    ) -> Self {
        Self {
            mlp,
            meta: params.clone(),
            params,
            buffer: VecDeque::new(),
            capacity: capacity.max(1),
            alpha,
            inner_steps,
            updates: 0,
        }
    }

    /// Ĥ = M(θ')(I).
    pub fn predict(&self, x: &[f64]) -> Vec<f64> {
        self.mlp.forward(&self.params, x, 1)
    }

    /// Takes the instruction `ins` (+1/0/−1 per behaviour, 0 also for "not judged") given in
    /// state `x`: adds the label to the buffer, then adapts.
    pub fn instruct(&mut self, x: &[f64], ins: &[i32]) {
        let label: Vec<f64> = self
            .predict(x)
            .iter()
            .zip(ins)
            .map(|(h, i)| (h + 0.1 * f64::from(*i)).clamp(0.0, 1.0))
            .collect();
        if self.buffer.len() == self.capacity {
            self.buffer.pop_front();
        }
        self.buffer.push_back((x.to_vec(), label));
        let n = self.buffer.len();
        let x: Vec<f64> = self
            .buffer
            .iter()
            .flat_map(|(x, _)| x.iter().copied())
            .collect();
        let y: Vec<f64> = self
            .buffer
            .iter()
            .flat_map(|(_, y)| y.iter().copied())
            .collect();
        for _ in 0..self.inner_steps {
            let g = self.mlp.grad(&self.params, &Batch { x: &x, y: &y, n });
            for (p, d) in self.params.iter_mut().zip(&g) {
                *p -= self.alpha * d;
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

    #[test]
    fn instructions_move_the_prediction_their_way_and_reset_restores() {
        let m = Mlp::new(&[3, 8, 2]);
        let p = m.glorot(1);
        let mut a = OnlineAdapter::new(m, p, 0.5, 1, 10);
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
}
