//! The zero-order hold of spec/flocking.md section 3.7: v_d is recomputed every control
//! update t_upd and held in between.

use nalgebra::Vector3;

/// Holds the last desired velocities until the next control update is due.
#[derive(Debug, Clone, PartialEq)]
pub struct ZeroOrderHold {
    period: u64,
    held: Vec<Vector3<f64>>,
    last: Option<u64>,
}

impl ZeroOrderHold {
    /// A hold recomputing every t_upd seconds on a tick of `tick_s` seconds (at least every
    /// tick).
    pub fn new(t_upd: f64, tick_s: f64) -> Self {
        let period = (t_upd / tick_s).round().max(1.0) as u64;
        Self {
            period,
            held: Vec::new(),
            last: None,
        }
    }

    /// Ticks between two control updates.
    pub fn period(&self) -> u64 {
        self.period
    }

    /// The desired velocities of `tick`: `compute()` when an update is due (tick a multiple of
    /// the period, the first tick, or the team size changed), else the held ones.
    pub fn at(
        &mut self,
        tick: u64,
        n: usize,
        compute: impl FnOnce() -> Vec<Vector3<f64>>,
    ) -> &[Vector3<f64>] {
        if self.last.is_none() || tick.is_multiple_of(self.period) || self.held.len() != n {
            self.held = compute();
            self.last = Some(tick);
        }
        &self.held
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn holds_between_updates() {
        let mut h = ZeroOrderHold::new(0.2, 0.05);
        assert_eq!(h.period(), 4);
        let mut calls = 0;
        for tick in 0..9 {
            let v = h.at(tick, 1, || {
                calls += 1;
                vec![Vector3::new(tick as f64, 0.0, 0.0)]
            });
            assert_eq!(v[0].x, (tick / 4 * 4) as f64);
        }
        assert_eq!(calls, 3, "ticks 0, 4, 8");
        let mut every = ZeroOrderHold::new(0.05, 0.05);
        assert_eq!(every.period(), 1);
        assert_eq!(every.at(7, 1, || vec![Vector3::zeros()]).len(), 1);
    }
}
