//! Interventions: maximal runs of consecutive instruction periods with at least one non-zero
//! instruction (spec/mpl.md section 4; the paper's "boxes").

use serde::{Deserialize, Serialize};

use crate::causes::Cause;
use crate::instruction::Judgement;

/// One intervention.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Intervention {
    /// Tick of the first period of the run.
    pub start_tick: u64,
    /// Index of that period.
    pub start_period: u64,
    /// Periods in the run (the paper's steps per box).
    pub duration: u64,
    /// Non-zero instructions per behaviour over the run (inner, height, speed, safety).
    pub instructions: [u64; 4],
    /// Why it opened (None where the caller did not classify it).
    pub cause: Option<Cause>,
}

/// The interventions of one episode and its period counters.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct InterventionLog {
    /// Finished interventions, in order.
    pub interventions: Vec<Intervention>,
    /// The intervention under way, if any.
    pub open: Option<Intervention>,
    /// Periods judged so far.
    pub periods: u64,
    /// Periods with at least one non-zero instruction.
    pub instruction_steps: u64,
    /// Periods in which the team was qualified.
    pub qualified_periods: u64,
    /// First period from which every later period so far was qualified (None: the last
    /// period was not qualified).
    pub qualified_since: Option<u64>,
}

impl InterventionLog {
    /// Records the judgement of period `period`, which ended at `tick`.
    pub fn record(&mut self, period: u64, tick: u64, j: &Judgement) {
        self.record_with_cause(period, tick, j, None);
    }

    /// As [`record`](Self::record); `cause` is the cause of an intervention this period opens.
    pub fn record_with_cause(
        &mut self,
        period: u64,
        tick: u64,
        j: &Judgement,
        cause: Option<Cause>,
    ) {
        self.periods += 1;
        if j.qualified() {
            self.qualified_periods += 1;
            self.qualified_since.get_or_insert(period);
        } else {
            self.qualified_since = None;
        }
        if j.intervening() {
            self.instruction_steps += 1;
            let run = self.open.get_or_insert(Intervention {
                start_tick: tick,
                start_period: period,
                duration: 0,
                instructions: [0; 4],
                cause,
            });
            run.duration += 1;
            for (n, i) in run.instructions.iter_mut().zip(j.ins) {
                *n += u64::from(i != 0);
            }
        } else if let Some(run) = self.open.take() {
            self.interventions.push(run);
        }
    }

    /// Every intervention, the open one included (for reports at any time).
    pub fn all(&self) -> Vec<Intervention> {
        let mut v = self.interventions.clone();
        v.extend(self.open.clone());
        v
    }

    /// Number of interventions (the open one included).
    pub fn count(&self) -> usize {
        self.interventions.len() + usize::from(self.open.is_some())
    }

    /// Interventions per cause, in the order of [`Cause::ALL`] (unclassified ones not counted).
    pub fn by_cause(&self) -> [u64; 4] {
        let mut n = [0; 4];
        for c in self.all().iter().filter_map(|i| i.cause) {
            n[c.index()] += 1;
        }
        n
    }

    /// Mean and standard deviation of the durations, in periods (None without interventions).
    pub fn duration_stats(&self) -> Option<(f64, f64)> {
        let d: Vec<f64> = self.all().iter().map(|i| i.duration as f64).collect();
        if d.is_empty() {
            return None;
        }
        let mean = d.iter().sum::<f64>() / d.len() as f64;
        let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / d.len() as f64;
        Some((mean, var.sqrt()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn j(ins: [i32; 4]) -> Judgement {
        Judgement {
            ins,
            judged: 0b0111,
            waiting: 0,
        }
    }

    /// A scripted episode: 0 . + + . . - . + (periods of 20 ticks).
    #[test]
    fn runs_are_counted_with_their_durations() {
        let script = [
            [0; 4],
            [1, 0, 0, 0],
            [1, 1, 0, 0],
            [0; 4],
            [0; 4],
            [0, 0, -1, 0],
            [0; 4],
            [0, 1, 0, 0],
        ];
        let mut log = InterventionLog::default();
        for (p, ins) in script.iter().enumerate() {
            log.record(p as u64, 19 + 20 * p as u64, &j(*ins));
        }
        let all = log.all();
        assert_eq!(log.count(), 3);
        assert_eq!(
            all.iter().map(|i| i.duration).collect::<Vec<_>>(),
            [2, 1, 1]
        );
        assert_eq!(all[0].start_period, 1);
        assert_eq!(all[0].start_tick, 39);
        assert_eq!(all[0].instructions, [2, 1, 0, 0]);
        assert_eq!(all[1].instructions, [0, 0, 1, 0]);
        assert!(log.open.is_some(), "the last run is still open");
        assert_eq!(log.instruction_steps, 4);
        assert_eq!(log.qualified_periods, 4);
        assert_eq!(log.qualified_since, None);
        let (mean, sd) = log.duration_stats().unwrap();
        assert!((mean - 4.0 / 3.0).abs() < 1e-12 && (sd - (2.0f64 / 9.0).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn qualified_since_tracks_the_last_unqualified_period() {
        let mut log = InterventionLog::default();
        for (p, ins) in [[1, 0, 0, 0], [0; 4], [1, 0, 0, 0], [0; 4], [0; 4]]
            .iter()
            .enumerate()
        {
            log.record(p as u64, p as u64, &j(*ins));
        }
        assert_eq!(log.qualified_since, Some(3));
        assert_eq!(log.count(), 2);
        assert!(log.open.is_none());
    }
}
