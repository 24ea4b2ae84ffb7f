//! The supervisor's instruction rule (paper eq. 3, spec/mpl.md section 4).

/// An instruction is given when |h* − R| exceeds this (normalised units).
pub const THRESHOLD: f64 = 0.1;
/// Patience: a behaviour farther than this from the last published preference Ĥ is still
/// moving toward it and is not judged this period.
pub const PATIENCE_BAND: f64 = 0.05;
/// Index of the safety distance in H.
pub const SAFETY: usize = 3;

/// The outcome of one instruction period.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Judgement {
    /// Ins per behaviour: +1 more, 0 fine or not judged, −1 less.
    pub ins: [i32; 4],
    /// Bit b set when behaviour b was judged.
    pub judged: u32,
    /// Bit b set when behaviour b was observable (safety only near an obstacle) but skipped
    /// by the patience rule.
    pub waiting: u32,
}

impl Judgement {
    /// True when any instruction is non-zero (the supervisor intervenes).
    pub fn intervening(&self) -> bool {
        self.ins.iter().any(|i| *i != 0)
    }

    /// True when every observable behaviour was judged and found within the threshold. A
    /// period in which the supervisor still waits on a behaviour is not qualified.
    pub fn qualified(&self) -> bool {
        !self.intervening() && self.waiting == 0 && self.judged != 0
    }
}

/// Ins for one behaviour: +1 if h* − R > 0.1, −1 if h* − R < −0.1, else 0.
pub fn rule(h_star: f64, r: f64) -> i32 {
    let d = h_star - r;
    if d > THRESHOLD {
        1
    } else if d < -THRESHOLD {
        -1
    } else {
        0
    }
}

/// Judges one period: `h_star` the true preference, `r` the behaviour averaged over the
/// period, `h_hat` the preference the team was last told to fly (None: unknown),
/// `near_obstacle` whether safety is observable, `patience` whether to wait on behaviours
/// still moving toward Ĥ.
pub fn instruct(
    h_star: &[f64; 4],
    r: &[f64; 4],
    h_hat: Option<&[f64; 4]>,
    near_obstacle: bool,
    patience: bool,
) -> Judgement {
    let mut j = Judgement::default();
    for b in 0..4 {
        if b == SAFETY && !near_obstacle {
            continue;
        }
        if patience {
            if let Some(h) = h_hat {
                if (r[b] - h[b]).abs() > PATIENCE_BAND {
                    j.waiting |= 1 << b;
                    continue;
                }
            }
        }
        j.judged |= 1 << b;
        j.ins[b] = rule(h_star[b], r[b]);
    }
    j
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rule_and_its_boundary() {
        assert_eq!(rule(0.7, 0.5), 1);
        assert_eq!(rule(0.3, 0.5), -1);
        assert_eq!(rule(0.55, 0.5), 0);
        // Exactly 0.1 apart (binary fractions, no rounding): not an instruction.
        assert_eq!(rule(0.625, 0.525), 0);
        assert_eq!(rule(0.375, 0.5), -1);
        assert_eq!(rule(0.5, 0.375), 1);
        assert_eq!(rule(0.25, 0.125 + 0.0625), 0);
        // Just beyond: an instruction.
        assert_eq!(rule(0.6 + 1e-9, 0.5), 1);
        assert_eq!(rule(0.4 - 1e-9, 0.5), -1);
    }

    #[test]
    fn safety_is_judged_only_near_an_obstacle() {
        let h = [0.5, 0.5, 0.5, 0.9];
        let r = [0.5, 0.5, 0.5, 0.1];
        let far = instruct(&h, &r, None, false, false);
        assert_eq!(far.ins, [0, 0, 0, 0]);
        assert_eq!(far.judged, 0b0111);
        assert!(far.qualified());
        let near = instruct(&h, &r, None, true, false);
        assert_eq!(near.ins, [0, 0, 0, 1]);
        assert_eq!(near.judged, 0b1111);
        assert!(near.intervening() && !near.qualified());
    }

    #[test]
    fn patience_waits_on_a_behaviour_still_moving() {
        let h_star = [0.9, 0.5, 0.5, 0.5];
        let r = [0.2, 0.5, 0.5, 0.5];
        // The team was told 0.6 for inner distance and is still at 0.2: wait.
        let waiting = instruct(&h_star, &r, Some(&[0.6, 0.5, 0.5, 0.5]), false, true);
        assert_eq!(waiting.ins, [0; 4]);
        assert_eq!(waiting.waiting, 0b0001);
        assert!(!waiting.qualified());
        // Patience off: the plain rule of the paper.
        assert_eq!(
            instruct(&h_star, &r, Some(&[0.6, 0.5, 0.5, 0.5]), false, false).ins,
            [1, 0, 0, 0]
        );
        // Arrived where it was told (within 0.05) but that is not what the user wants.
        assert_eq!(
            instruct(&h_star, &r, Some(&[0.22, 0.5, 0.5, 0.5]), false, true).ins,
            [1, 0, 0, 0]
        );
    }
}
