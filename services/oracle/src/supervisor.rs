//! [`Supervisor`]: one simulated user watching one episode, tick by tick.

use serde::{Deserialize, Serialize};

use crate::causes::{CauseTracker, PeriodFacts};
use crate::instruction::{instruct, Judgement};
use crate::interventions::InterventionLog;
use crate::period::PeriodClock;
use crate::synth::{h_star, situation_bits, situation_of, Family};
use crate::user::User;

/// How the supervisor behaves.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SupervisorConfig {
    /// Task family of the true preference.
    pub family: Family,
    /// Ticks per instruction period (default 20 = 1 s at 20 Hz).
    pub period_ticks: u32,
    /// Wait on behaviours still moving toward the last preference (spec default on).
    pub patience: bool,
}

impl Default for SupervisorConfig {
    fn default() -> Self {
        Self {
            family: Family::V1,
            period_ticks: 20,
            patience: true,
        }
    }
}

/// What the supervisor says at the end of a period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeriodReport {
    /// Period index, from 0.
    pub period: u64,
    /// Tick of the last state of the period.
    pub tick: u64,
    /// The instructions.
    pub judgement: Judgement,
    /// Behaviour R averaged over the period.
    pub behaviour: [f64; 4],
    /// h* at the last state of the period.
    pub h_star: [f64; 4],
}

/// The truth of one tick: h* and the situation bits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Truth {
    /// h*(I) of the current state.
    pub h_star: [f64; 4],
    /// Bit 0 near obstacle, bit 1 near target.
    pub situation: u32,
}

/// One user supervising one episode.
#[derive(Debug, Clone)]
pub struct Supervisor {
    cfg: SupervisorConfig,
    user: User,
    clock: PeriodClock,
    log: InterventionLog,
    causes: CauseTracker,
}

impl Supervisor {
    /// A supervisor for `user`, at the start of an episode.
    pub fn new(cfg: SupervisorConfig, user: User) -> Self {
        Self {
            cfg,
            user,
            clock: PeriodClock::new(cfg.period_ticks),
            log: InterventionLog::default(),
            causes: CauseTracker::default(),
        }
    }

    /// The user.
    pub fn user(&self) -> &User {
        &self.user
    }

    /// The intervention log so far.
    pub fn log(&self) -> &InterventionLog {
        &self.log
    }

    /// Watches the state of `tick` (measured behaviour R and feature vector I); `h_hat` is the
    /// preference the team currently flies (None when unknown). Returns the truth of this
    /// tick and, at the end of a period, the period's instructions.
    pub fn observe(
        &mut self,
        tick: u64,
        behaviour: &[f64; 4],
        features: &[f64; 20],
        h_hat: Option<&[f64; 4]>,
    ) -> (Truth, Option<PeriodReport>) {
        let truth = Truth {
            h_star: h_star(self.cfg.family, &self.user, features),
            situation: situation_bits(features),
        };
        let Some(end) = self.clock.observe(tick, behaviour) else {
            return (truth, None);
        };
        let judgement = instruct(
            &truth.h_star,
            &end.behaviour,
            h_hat,
            truth.situation & 1 != 0,
            self.cfg.patience,
        );
        let cause = self.causes.observe(&PeriodFacts {
            ins: judgement.ins,
            h_star: truth.h_star,
            h_hat: h_hat.copied(),
            situation: situation_of(features),
        });
        self.log
            .record_with_cause(end.period, tick, &judgement, cause);
        let report = PeriodReport {
            period: end.period,
            tick,
            judgement,
            behaviour: end.behaviour,
            h_star: truth.h_star,
        };
        (truth, Some(report))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::user::UserType;

    #[test]
    fn instructs_once_per_period_on_the_average_behaviour() {
        let user = User {
            id: "u".into(),
            user_type: UserType::Medium,
            a: 0.0,
            c: 0.0,
            b: [0.0; 4],
        };
        let cfg = SupervisorConfig {
            period_ticks: 4,
            patience: false,
            ..Default::default()
        };
        let mut s = Supervisor::new(cfg, user);
        let mut x = [0.0; 20];
        (x[0], x[1], x[7], x[11], x[15]) = (0.5, 0.5, 0.5, 1.0, 1.0);
        // h* = (0.5, 0.55, 0.55, 0.35); inner distance averages 0.8 over the period: too far.
        let mut reports = Vec::new();
        for (k, inner) in [0.9, 0.7, 0.9, 0.7, 0.5, 0.5, 0.5, 0.5].iter().enumerate() {
            let (truth, report) = s.observe(k as u64, &[*inner, 0.55, 0.55, 0.35], &x, None);
            assert!((truth.h_star[0] - 0.5).abs() < 1e-12);
            reports.extend(report);
        }
        assert_eq!(reports.len(), 2);
        assert_eq!((reports[0].tick, reports[1].tick), (3, 7));
        assert_eq!(reports[0].judgement.ins, [-1, 0, 0, 0]);
        assert!((reports[0].behaviour[0] - 0.8).abs() < 1e-12);
        assert_eq!(reports[1].judgement.ins, [0; 4]);
        assert_eq!(s.log().count(), 1);
        assert_eq!(s.log().interventions[0].duration, 1);
    }
}
