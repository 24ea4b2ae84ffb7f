//! Instruction periods: the ticks `k·P .. k·P + P − 1` of an episode (P = `period_ticks`) and
//! the behaviour R averaged over the states of each. The simulated supervisor and a person at
//! the console judge the same periods.

/// One period that ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeriodEnd {
    /// Ordinal of the period among those that ended, from 0.
    pub period: u64,
    /// Tick of its last state.
    pub tick: u64,
    /// Behaviour R averaged over its states.
    pub behaviour: [f64; 4],
}

/// Counts the states of the running period and tells when it ends.
#[derive(Debug, Clone)]
pub struct PeriodClock {
    ticks: u64,
    sum: [f64; 4],
    states: u32,
    /// Last tick of the running period (None: no state of it yet).
    end: Option<u64>,
    ended: u64,
}

impl PeriodClock {
    /// A clock of periods of `period_ticks` ticks (at least 1), before the first state.
    pub fn new(period_ticks: u32) -> Self {
        Self {
            ticks: u64::from(period_ticks.max(1)),
            sum: [0.0; 4],
            states: 0,
            end: None,
            ended: 0,
        }
    }

    /// Goes on after `ended` periods that ended before (a restarted supervisor's).
    pub fn resume_after(&mut self, ended: u64) {
        self.ended = ended;
    }

    /// Ticks per period.
    pub fn period_ticks(&self) -> u64 {
        self.ticks
    }

    /// True when the state of `tick` is the last of its period (`(tick + 1) mod P = 0`).
    pub fn is_last_tick(&self, tick: u64) -> bool {
        (tick + 1).is_multiple_of(self.ticks)
    }

    /// Periods that ended so far.
    pub fn ended(&self) -> u64 {
        self.ended
    }

    /// Last tick of the running period, once it has a state.
    pub fn end_tick(&self) -> Option<u64> {
        self.end
    }

    /// The mean behaviour of the running period's states so far (None: no state yet).
    pub fn mean(&self) -> Option<[f64; 4]> {
        let n = f64::from(self.states);
        (self.states > 0).then(|| self.sum.map(|s| s / n))
    }

    /// Takes the state of `tick` with behaviour `r`: the period it closes, if any. A period
    /// ends with its last tick's state or, when that state was never seen (real time skips
    /// states), with the first state after it, which then counts as its last.
    pub fn observe(&mut self, tick: u64, r: &[f64; 4]) -> Option<PeriodEnd> {
        let end = *self
            .end
            .get_or_insert((tick / self.ticks + 1) * self.ticks - 1);
        for (s, x) in self.sum.iter_mut().zip(r) {
            *s += x;
        }
        self.states += 1;
        if tick < end {
            return None;
        }
        let closed = PeriodEnd {
            period: self.ended,
            tick,
            behaviour: self.mean().unwrap_or_default(),
        };
        self.ended += 1;
        self.sum = [0.0; 4];
        self.states = 0;
        self.end = None;
        Some(closed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn periods_end_on_their_last_tick_or_the_first_state_after_it() {
        let mut c = PeriodClock::new(4);
        let ends: Vec<PeriodEnd> = (0..8)
            .filter_map(|t| c.observe(t, &[t as f64, 0.0, 0.0, 1.0]))
            .collect();
        assert_eq!(ends.iter().map(|e| e.tick).collect::<Vec<_>>(), [3, 7]);
        assert_eq!(ends[0].behaviour, [1.5, 0.0, 0.0, 1.0]);
        assert_eq!((ends[1].period, ends[1].behaviour[0]), (1, 5.5));
        // Real time: ticks 10 and 11 were skipped; 12 closes the period 8..11.
        assert_eq!(c.observe(9, &[1.0; 4]), None);
        let late = c.observe(12, &[3.0; 4]).unwrap();
        assert_eq!((late.period, late.tick, late.behaviour[0]), (2, 12, 2.0));
        // The next period starts with the next state seen.
        assert_eq!(c.observe(13, &[0.0; 4]), None);
        assert_eq!(c.end_tick(), Some(15));
        assert!(c.is_last_tick(15) && !c.is_last_tick(13));
    }
}
