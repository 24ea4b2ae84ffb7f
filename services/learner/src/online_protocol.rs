//! Meta-training tasks that look like the pipeline's adaptation (issue 24): the support set is
//! a short run of states from one or two situations (what the learner's buffer holds during a
//! mission), labelled as the learner labels instructions, clip(Ĥ + 0.1 Ins, 0, 1) with Ĥ the
//! model's own prediction and Ins the supervisor's rule against h* (threshold 0.1, safety
//! judged only near an obstacle); the query set covers every situation.

use crate::real::Real;

/// How meta-training tasks are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub enum TaskKind {
    /// The paper's: i.i.d. support states with noisy labels of h*.
    #[default]
    Iid,
    /// Sequential support from one or two situations, labelled by the instruction rule from
    /// the model's own prediction.
    Online,
}

impl TaskKind {
    /// Name in weight files and method names.
    pub fn name(self) -> &'static str {
        match self {
            TaskKind::Iid => "iid",
            TaskKind::Online => "online",
        }
    }
}

/// The supervisor's threshold on |h* − R| (the oracle's `THRESHOLD`).
pub const THRESHOLD: f64 = 0.1;
/// The label step per instruction (spec/mpl.md section 5).
pub const LABEL_STEP: f64 = 0.1;
/// Feature index of "near an obstacle" (spec/mpl.md section 2).
const NEAR_OBSTACLE: usize = 16;
/// Index of the safety distance in H.
const SAFETY: usize = 3;

/// The labels of `n` states `x` (rows of `d_in`) with true preference `h` (rows of `d_out`)
/// given the prediction `pred`: clip(Ĥ + 0.1 Ins, 0, 1), Ins = +1 / −1 where h* − Ĥ is
/// beyond ±0.1, 0 otherwise and for safety away from obstacles.
pub fn instruction_labels<R: Real>(pred: &[R], x: &[R], h: &[R], d_in: usize) -> Vec<R> {
    let d_out = if x.is_empty() {
        0
    } else {
        pred.len() / (x.len() / d_in)
    };
    pred.iter()
        .zip(h)
        .enumerate()
        .map(|(i, (p, t))| {
            let (row, b) = (i / d_out.max(1), i % d_out.max(1));
            let judged = b != SAFETY || x[row * d_in + NEAR_OBSTACLE].to_f64() > 0.5;
            let d = t.to_f64() - p.to_f64();
            let ins = if judged && d > THRESHOLD {
                1.0
            } else if judged && d < -THRESHOLD {
                -1.0
            } else {
                0.0
            };
            R::from_f64((p.to_f64() + LABEL_STEP * ins).clamp(0.0, 1.0))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_follow_the_instruction_rule() {
        let mut x = vec![0.0; 2 * 20];
        x[20 + NEAR_OBSTACLE] = 1.0; // the second state is near an obstacle
        let pred: [f64; 8] = [0.5, 0.5, 0.5, 0.5, 0.95, 0.5, 0.5, 0.2];
        let h: [f64; 8] = [0.7, 0.45, 0.3, 0.9, 1.0, 0.5, 0.5, 0.9];
        let y = instruction_labels(&pred, &x, &h, 20);
        let want = [0.6, 0.5, 0.4, 0.5, 0.95, 0.5, 0.5, 0.3];
        for (a, b) in y.iter().zip(want) {
            assert!((a - b).abs() < 1e-12, "{y:?}");
        }
        // Clipped at 1.
        let y = instruction_labels(&[0.95f64], &[0.0; 20], &[1.0], 20);
        assert_eq!(y, [0.95]);
        let y = instruction_labels(
            &[0.95f64, 0.0, 0.0, 0.0],
            &[0.0; 20],
            &[1.2, 0.0, 0.0, 0.0],
            20,
        );
        assert_eq!(y[0], 1.0);
    }
}
