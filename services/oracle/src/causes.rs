//! Why an intervention opened: each intervention is classified at its first period from the
//! period's h*, the preference the team was told to fly Ĥ, the measured behaviour R and the
//! situation (issue 24's diagnosis).
//!
//! The causes, tried in this order:
//! - **cold start**: the user's first intervention;
//! - **realisation** (not the learner's fault): every instructed behaviour had Ĥ within
//!   [`THRESHOLD`] of h*, so the instruction came because R did not reach Ĥ. With the
//!   patience rule on, a judged behaviour has |R − Ĥ| ≤ [`PATIENCE_BAND`]
//!   (crate::PATIENCE_BAND), so this is the case where that small realisation error carried R
//!   across the band;
//! - **situation change**: the team passed through another situation since the last period
//!   with an instruction (the model's prediction for the new situation was off);
//! - **within situation**: still the situation of the last correction (slow adaptation or
//!   overshoot).

use serde::{Deserialize, Serialize};

use crate::instruction::THRESHOLD;
use crate::synth::Situation;

/// The cause of one intervention.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Cause {
    /// (a) The user's first intervention.
    ColdStart,
    /// (b) The first correction since the team entered another situation.
    SituationChange,
    /// (c) Ĥ was within the threshold of h* on every instructed behaviour; R missed it.
    Realisation,
    /// (d) Within the situation of an earlier correction.
    WithinSituation,
}

impl Cause {
    /// Every cause, in the report's order (a), (b), (c), (d).
    pub const ALL: [Cause; 4] = [
        Cause::ColdStart,
        Cause::SituationChange,
        Cause::Realisation,
        Cause::WithinSituation,
    ];

    /// Name as in the reports.
    pub fn name(self) -> &'static str {
        match self {
            Cause::ColdStart => "cold_start",
            Cause::SituationChange => "situation_change",
            Cause::Realisation => "realisation",
            Cause::WithinSituation => "within_situation",
        }
    }

    /// Index in [`Cause::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }
}

/// What the classifier needs of one judged period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeriodFacts {
    /// The instructions of the period.
    pub ins: [i32; 4],
    /// h* at the period's last state.
    pub h_star: [f64; 4],
    /// The preference the team was told to fly at that state (None: unknown).
    pub h_hat: Option<[f64; 4]>,
    /// The situation at that state.
    pub situation: Situation,
}

impl PeriodFacts {
    fn intervening(&self) -> bool {
        self.ins.iter().any(|i| *i != 0)
    }

    /// Ĥ within the threshold of h* on every instructed behaviour (false when Ĥ is unknown).
    fn learner_within_band(&self) -> bool {
        let Some(h) = self.h_hat else { return false };
        (0..4)
            .filter(|b| self.ins[*b] != 0)
            .all(|b| (h[b] - self.h_star[b]).abs() <= THRESHOLD)
    }
}

/// Follows the periods of one episode and names the cause of each intervention as it opens.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CauseTracker {
    /// The previous period had an instruction.
    previous_intervening: bool,
    /// Situation of the last period with an instruction (None: none yet).
    last_instructed: Option<Situation>,
    /// A period since then was in another situation.
    moved_since: bool,
}

impl CauseTracker {
    /// Takes the next period; returns the cause when an intervention opens with it.
    pub fn observe(&mut self, p: &PeriodFacts) -> Option<Cause> {
        let intervening = p.intervening();
        if let Some(s) = self.last_instructed {
            self.moved_since |= s != p.situation;
        }
        let cause = (intervening && !self.previous_intervening).then(|| {
            if self.last_instructed.is_none() {
                Cause::ColdStart
            } else if p.learner_within_band() {
                Cause::Realisation
            } else if self.moved_since {
                Cause::SituationChange
            } else {
                Cause::WithinSituation
            }
        });
        if intervening {
            self.last_instructed = Some(p.situation);
            self.moved_since = false;
        }
        self.previous_intervening = intervening;
        cause
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn period(ins: [i32; 4], h_hat: f64, s: Situation) -> PeriodFacts {
        PeriodFacts {
            ins,
            h_star: [0.5; 4],
            h_hat: Some([h_hat; 4]),
            situation: s,
        }
    }

    /// A hand-made episode with one intervention of each cause, and periods that continue an
    /// intervention (no cause) or have none.
    #[test]
    fn each_cause_on_hand_made_periods() {
        use Situation::{Obstacle, Open, Target};
        let script = [
            // (a): the first intervention, whatever Ĥ; it lasts two periods.
            (period([1, 0, 0, 0], 0.3, Open), Some(Cause::ColdStart)),
            (period([1, 0, 0, 0], 0.35, Open), None),
            (period([0; 4], 0.45, Open), None),
            // (d): the same situation as the last correction, Ĥ 0.2 off.
            (
                period([0, -1, 0, 0], 0.7, Open),
                Some(Cause::WithinSituation),
            ),
            (period([0; 4], 0.5, Obstacle), None),
            (period([0; 4], 0.5, Open), None),
            // (b): back in the open, but the team was near an obstacle in between.
            (
                period([0, 0, 1, 0], 0.3, Open),
                Some(Cause::SituationChange),
            ),
            (period([0; 4], 0.5, Target), None),
            // (c): Ĥ within 0.1 of h* on the instructed behaviour: R missed it. Takes
            // precedence over the change of situation.
            (period([0, 0, 0, 1], 0.42, Target), Some(Cause::Realisation)),
            (period([0; 4], 0.5, Target), None),
            // Ĥ 0.1 off exactly counts as within; 0.1 + a little does not.
            (period([1, 0, 0, 0], 0.6, Target), Some(Cause::Realisation)),
            (period([0; 4], 0.5, Target), None),
            (
                period([1, 0, 0, 0], 0.4 - 1e-9, Target),
                Some(Cause::WithinSituation),
            ),
        ];
        let mut t = CauseTracker::default();
        for (i, (p, want)) in script.iter().enumerate() {
            assert_eq!(t.observe(p), *want, "period {i}");
        }
    }

    /// Only the instructed behaviours decide (c); an unknown Ĥ is never (c).
    #[test]
    fn realisation_needs_every_instructed_behaviour_within_the_band() {
        let mut t = CauseTracker::default();
        let first = period([1, 0, 0, 0], 0.0, Situation::Open);
        assert_eq!(t.observe(&first), Some(Cause::ColdStart));
        t.observe(&period([0; 4], 0.5, Situation::Open));
        let mut p = period([1, 1, 0, 0], 0.5, Situation::Open);
        p.h_hat = Some([0.55, 0.3, 0.0, 0.0]);
        assert_eq!(t.observe(&p), Some(Cause::WithinSituation));
        t.observe(&period([0; 4], 0.5, Situation::Open));
        p.h_hat = Some([0.55, 0.45, 0.0, 0.0]);
        assert_eq!(t.observe(&p), Some(Cause::Realisation));
        t.observe(&period([0; 4], 0.5, Situation::Open));
        p.h_hat = None;
        assert_eq!(t.observe(&p), Some(Cause::WithinSituation));
    }
}
