//! Online adaptation (spec/mpl.md section 5): instructions become labels
//! clip(Ĥ(I) + 0.1 Ins, 0, 1) in a support buffer of the last K states, and a few SGD steps
//! from the current adapted weights follow each instruction. Options (issue 24): per-parameter
//! step sizes (a Meta-SGD model's) and a buffer that keeps the last K states of each
//! situation ([`BufferPolicy::PerSituation`]) instead of the last K overall.
//!
//! The adapter computes in `R` (f32 by default in the learner service: an adaptation step
//! costs about 0.6x of f64 and the instruction threshold is 0.1).

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::mlp::{Batch, Mlp};
use crate::real::Real;

/// The adapted state of one user (weights θ', support buffer, update count), saved after each
/// update so that a restarted learner resumes the user instead of starting over.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint {
    /// Adapted parameters θ' (exact: every f32 is an f64).
    pub params: Vec<f64>,
    /// Labelled states (I, label), oldest first.
    pub buffer: Vec<(Vec<f64>, Vec<f64>)>,
    /// Updates applied for the user.
    pub updates: u32,
}

/// Why a checkpoint does not fit this adapter.
#[derive(Debug, Error, PartialEq)]
pub enum CheckpointError {
    /// Sizes differ from the network or the buffer capacity.
    #[error("checkpoint {what} is {found}, the adapter needs {expected}")]
    Size {
        /// What has the wrong size.
        what: &'static str,
        /// Size in the checkpoint.
        found: usize,
        /// Size the adapter needs.
        expected: usize,
    },
    /// A value is NaN or infinite.
    #[error("checkpoint holds a value that is not finite")]
    NotFinite,
}

/// Which labelled states the support buffer keeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BufferPolicy {
    /// The last K states (the paper's).
    #[default]
    Last,
    /// The last K states of each situation (open, near an obstacle, near a target: features
    /// 16 and 17, spec/mpl.md section 2), so that a correction in one situation does not push
    /// out what was learnt in another; at most 3 K states.
    PerSituation,
}

impl BufferPolicy {
    /// Every policy.
    pub const ALL: [BufferPolicy; 2] = [BufferPolicy::Last, BufferPolicy::PerSituation];

    /// Name in launch files and method names.
    pub fn name(self) -> &'static str {
        match self {
            BufferPolicy::Last => "last",
            BufferPolicy::PerSituation => "per-situation",
        }
    }

    /// The policy of this name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == name)
    }

    /// Most states the buffer holds for capacity K.
    fn max_len(self, capacity: usize) -> usize {
        match self {
            BufferPolicy::Last => capacity,
            BufferPolicy::PerSituation => 3 * capacity,
        }
    }
}

/// The situation of a feature vector: 0 open, 1 near an obstacle (wins), 2 near a target.
fn situation<R: Real>(x: &[R]) -> u8 {
    if x[16].to_f64() > 0.5 {
        1
    } else if x[17].to_f64() > 0.5 {
        2
    } else {
        0
    }
}

/// The learner's per-user state.
#[derive(Debug, Clone)]
pub struct OnlineAdapter<R: Real = f32> {
    mlp: Mlp,
    meta: Vec<R>,
    params: Vec<R>,
    buffer: VecDeque<(Vec<R>, Vec<R>)>,
    capacity: usize,
    policy: BufferPolicy,
    /// Step size per parameter (all α, or a Meta-SGD model's).
    steps: Vec<R>,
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
            steps: vec![R::from_f64(alpha); params.len()],
            params,
            buffer: VecDeque::new(),
            capacity: capacity.max(1),
            policy: BufferPolicy::Last,
            inner_steps,
            updates: 0,
        }
    }

    /// The same adapter stepping with a step size per parameter (a Meta-SGD model's, laid
    /// out as the parameters; a wrong length leaves α everywhere).
    pub fn with_step_sizes(mut self, steps: &[f64]) -> Self {
        if steps.len() == self.steps.len() {
            self.steps = steps.iter().map(|a| R::from_f64(*a)).collect();
        }
        self
    }

    /// The same adapter with the buffer policy `policy`.
    pub fn with_buffer_policy(mut self, policy: BufferPolicy) -> Self {
        self.policy = policy;
        self
    }

    /// Makes room for a new state of features `x`.
    fn make_room(&mut self, x: &[R]) {
        match self.policy {
            BufferPolicy::Last => {
                if self.buffer.len() == self.capacity {
                    self.buffer.pop_front();
                }
            }
            BufferPolicy::PerSituation => {
                let s = situation(x);
                let same: Vec<usize> = (0..self.buffer.len())
                    .filter(|i| situation(&self.buffer[*i].0) == s)
                    .collect();
                if same.len() >= self.capacity {
                    self.buffer.remove(same[0]);
                }
            }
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
        self.make_room(&x);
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
            for ((p, d), a) in self.params.iter_mut().zip(&g).zip(&self.steps) {
                *p -= *a * *d;
            }
        }
        self.updates += 1;
    }

    /// Updates applied for the current user.
    pub fn updates(&self) -> u32 {
        self.updates
    }

    /// The current user's adapted state.
    pub fn checkpoint(&self) -> Checkpoint {
        let wide = |v: &[R]| v.iter().map(|x| x.to_f64()).collect::<Vec<f64>>();
        Checkpoint {
            params: wide(&self.params),
            buffer: self
                .buffer
                .iter()
                .map(|(x, y)| (wide(x), wide(y)))
                .collect(),
            updates: self.updates,
        }
    }

    /// Resumes the user of `c` (checked against the network and the buffer capacity).
    pub fn restore(&mut self, c: &Checkpoint) -> Result<(), CheckpointError> {
        let size = |what, found, expected| {
            if found == expected {
                Ok(())
            } else {
                Err(CheckpointError::Size {
                    what,
                    found,
                    expected,
                })
            }
        };
        size("parameter count", c.params.len(), self.mlp.n_params())?;
        if c.buffer.len() > self.policy.max_len(self.capacity) {
            return Err(CheckpointError::Size {
                what: "buffer length",
                found: c.buffer.len(),
                expected: self.policy.max_len(self.capacity),
            });
        }
        for (x, y) in &c.buffer {
            size("state width", x.len(), self.mlp.d_in())?;
            size("label width", y.len(), self.mlp.d_out())?;
        }
        let all = c
            .params
            .iter()
            .chain(c.buffer.iter().flat_map(|(x, y)| x.iter().chain(y)));
        if !all.clone().all(|v| v.is_finite()) {
            return Err(CheckpointError::NotFinite);
        }
        let narrow = |v: &[f64]| v.iter().map(|x| R::from_f64(*x)).collect::<Vec<R>>();
        self.params = narrow(&c.params);
        self.buffer = c
            .buffer
            .iter()
            .map(|(x, y)| (narrow(x), narrow(y)))
            .collect();
        self.updates = c.updates;
        Ok(())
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

    /// A restored adapter continues exactly as the original would have.
    #[test]
    fn a_restored_checkpoint_continues_the_same_user() {
        let m = Mlp::new(&[20, 8, 4]);
        let p = m.glorot(2);
        let mut a = OnlineAdapter::<f32>::new(m.clone(), &p, 0.5, 1, 3);
        let x: Vec<f64> = (0..20).map(|i| (0.3 * i as f64).sin()).collect();
        for k in 0..5 {
            a.instruct(&x, &[1, 0, -1, k % 2]);
        }
        let c = a.checkpoint();
        let mut b = OnlineAdapter::<f32>::new(m.clone(), &p, 0.5, 1, 3);
        b.restore(&c).unwrap();
        assert_eq!(b.checkpoint(), c);
        a.instruct(&x, &[-1, 1, 0, 0]);
        b.instruct(&x, &[-1, 1, 0, 0]);
        assert_eq!(a.predict(&x), b.predict(&x));
        assert_eq!(b.updates(), 6);
        let mut bad = c.clone();
        bad.params.pop();
        assert!(matches!(
            b.restore(&bad),
            Err(CheckpointError::Size {
                what: "parameter count",
                ..
            })
        ));
        let mut nan = c;
        nan.buffer[0].1[2] = f64::NAN;
        assert_eq!(b.restore(&nan), Err(CheckpointError::NotFinite));
    }

    /// Per situation, the last K states of each situation stay; the plain buffer keeps the
    /// last K overall.
    #[test]
    fn the_per_situation_buffer_keeps_each_situations_last_states() {
        let m = Mlp::new(&[20, 6, 4]);
        let p = m.glorot(3);
        let state = |s: u8, v: f64| {
            let mut x = vec![v; 20];
            (x[16], x[17]) = (f64::from(u8::from(s == 1)), f64::from(u8::from(s == 2)));
            x
        };
        let run = |policy| {
            let mut a =
                OnlineAdapter::<f64>::new(m.clone(), &p, 0.5, 1, 2).with_buffer_policy(policy);
            // Two obstacle states, then five open ones.
            for (k, s) in [1, 1, 0, 0, 0, 0, 0].into_iter().enumerate() {
                a.instruct(&state(s, 0.1 * k as f64), &[1, 0, 0, 0]);
            }
            a.checkpoint()
                .buffer
                .iter()
                .map(|(x, _)| (situation(x), (10.0 * x[0]).round() as u8))
                .collect::<Vec<_>>()
        };
        assert_eq!(run(BufferPolicy::Last), [(0, 5), (0, 6)]);
        assert_eq!(
            run(BufferPolicy::PerSituation),
            [(1, 0), (1, 1), (0, 5), (0, 6)]
        );
    }

    /// Per-parameter step sizes: all equal to α is the plain adapter; zero freezes the model.
    #[test]
    fn step_sizes_per_parameter() {
        let m = Mlp::new(&[3, 8, 2]);
        let p = m.glorot(1);
        let x = [0.2, 0.4, 0.6];
        let mut plain = OnlineAdapter::<f64>::new(m.clone(), &p, 0.5, 1, 10);
        let mut same = OnlineAdapter::<f64>::new(m.clone(), &p, 0.1, 1, 10)
            .with_step_sizes(&vec![0.5; m.n_params()]);
        let mut frozen = OnlineAdapter::<f64>::new(m.clone(), &p, 0.5, 1, 10)
            .with_step_sizes(&vec![0.0; m.n_params()]);
        let before = frozen.predict(&x);
        for a in [&mut plain, &mut same, &mut frozen] {
            a.instruct(&x, &[1, -1]);
        }
        assert_eq!(plain.predict(&x), same.predict(&x));
        assert_eq!(frozen.predict(&x), before);
    }

    #[test]
    fn instructions_move_the_prediction_their_way_and_reset_restores() {
        check::<f32>();
        check::<f64>();
    }
}
