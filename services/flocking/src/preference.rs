//! The human preference H in physical units (spec/flocking.md section 1).

use serde::{Deserialize, Serialize};

/// Physical ranges: inner distance, height, speed, safety distance.
pub const RANGES: [(f64, f64); 4] = [(2.0, 5.0), (0.0, 30.0), (3.0, 8.0), (0.0, 3.0)];

/// H = (h_in, h_z, h_v, h_s) in m, m, m/s, m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HumanPreference {
    /// Inner distance h_in, m (repulsion cutoff).
    pub inner: f64,
    /// Height h_z, m.
    pub height: f64,
    /// Speed h_v, m/s (goal speed and cap).
    pub speed: f64,
    /// Safety distance h_s, m.
    pub safety: f64,
}

impl HumanPreference {
    /// From physical values, clamped to the ranges; `None` when any value is not finite.
    pub fn physical(values: [f64; 4]) -> Option<Self> {
        if values.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let c: Vec<f64> = values
            .iter()
            .zip(RANGES)
            .map(|(v, (lo, hi))| v.clamp(lo, hi))
            .collect();
        Some(Self {
            inner: c[0],
            height: c[1],
            speed: c[2],
            safety: c[3],
        })
    }

    /// From normalised values in [0, 1] (the `preference` message's Ĥ).
    pub fn from_normalised(h: [f64; 4]) -> Option<Self> {
        let mut p = [0.0; 4];
        for i in 0..4 {
            let (lo, hi) = RANGES[i];
            p[i] = lo + h[i].clamp(0.0, 1.0) * (hi - lo);
        }
        Self::physical(p)
    }

    /// The normalised form.
    pub fn normalised(&self) -> [f64; 4] {
        let v = [self.inner, self.height, self.speed, self.safety];
        let mut out = [0.0; 4];
        for i in 0..4 {
            let (lo, hi) = RANGES[i];
            out[i] = (v[i] - lo) / (hi - lo);
        }
        out
    }
}

impl Default for HumanPreference {
    /// The middle of every range.
    fn default() -> Self {
        Self {
            inner: 3.5,
            height: 15.0,
            speed: 5.5,
            safety: 1.5,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clamps_and_round_trips() {
        let p = HumanPreference::physical([10.0, 15.0, 1.0, 1.5]).unwrap();
        assert_eq!((p.inner, p.speed), (5.0, 3.0));
        let q = HumanPreference::from_normalised(p.normalised()).unwrap();
        assert!((q.height - p.height).abs() < 1e-12);
        assert!(HumanPreference::physical([f64::NAN, 0.0, 0.0, 0.0]).is_none());
    }
}
