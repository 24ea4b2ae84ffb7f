//! The planning schedule (spec/flocking.md section 3.5, design "Time"): the planner plans from
//! the state of every tick k with k mod P = 0, and flocking takes that plan into use at tick
//! k + L. The planner, flocking and `mpl simulate` all read it from here.

/// Period P and lead L of the planner, in ticks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlanSchedule {
    /// Ticks between two plans (at least 1).
    pub period: u64,
    /// Ticks from the state a plan is computed from to the tick it is valid from.
    pub lead: u64,
}

impl PlanSchedule {
    /// A schedule of period `period` (at least 1) and lead `lead`.
    pub fn new(period: u64, lead: u64) -> Self {
        Self {
            period: period.max(1),
            lead,
        }
    }

    /// True when the state of tick `k` is planned from.
    pub fn plans_at(&self, k: u64) -> bool {
        k.is_multiple_of(self.period)
    }

    /// The planning tick at or before `k`.
    pub fn planning_tick_of(&self, k: u64) -> u64 {
        k / self.period * self.period
    }

    /// The first planning tick after `k`.
    pub fn next_after(&self, k: u64) -> u64 {
        (k / self.period + 1) * self.period
    }

    /// The tick from which the plan computed from state `k` is valid.
    pub fn valid_from(&self, k: u64) -> u64 {
        k + self.lead
    }

    /// The planning tick whose plan becomes valid at `tick`, if one does.
    pub fn planned_for(&self, tick: u64) -> Option<u64> {
        let k = tick.checked_sub(self.lead)?;
        self.plans_at(k).then_some(k)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_plan_is_due_lead_ticks_after_its_planning_tick() {
        let s = PlanSchedule::new(20, 3);
        for k in 0..200 {
            assert_eq!(s.plans_at(k), k % 20 == 0);
            if s.plans_at(k) {
                assert_eq!(s.planned_for(s.valid_from(k)), Some(k));
            }
            let due = s.planned_for(k);
            assert_eq!(due.is_some(), k >= 3 && (k - 3) % 20 == 0, "{k}");
            assert!(s.next_after(k) > k && s.plans_at(s.next_after(k)));
            assert!(s.planning_tick_of(k) <= k && s.plans_at(s.planning_tick_of(k)));
        }
        assert_eq!(PlanSchedule::new(0, 0).period, 1);
    }
}
