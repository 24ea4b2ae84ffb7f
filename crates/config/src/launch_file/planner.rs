//! `[planner]`: the planning period, its pipelining lead L, the A* grid and the IRIS region.

use std::path::Path;

use serde::Deserialize;
use toml::Spanned;

use super::ConfigError;

/// `[planner]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannerSection {
    /// Seconds between two plans (a plan is computed from every state whose tick is a
    /// multiple of this period).
    #[serde(default = "one_second")]
    pub period_s: Spanned<f64>,
    /// Lead L, s: the plan computed from state k is used from tick k + L (pipelining: the
    /// planner has L to compute it, and lockstep stays deterministic).
    #[serde(default = "lead")]
    pub lead_s: Spanned<f64>,
    /// Side of an A* occupancy-grid cell, m.
    #[serde(default = "cell")]
    pub cell_m: Spanned<f64>,
    /// Obstacles within this horizontal distance of the team bound its IRIS region, m.
    #[serde(default = "radius")]
    pub region_radius_m: Spanned<f64>,
    /// The faces of the IRIS region that the route does not cross are walls for flocking.
    #[serde(default = "walls")]
    pub region_walls: bool,
}

impl Default for PlannerSection {
    fn default() -> Self {
        Self {
            period_s: one_second(),
            lead_s: lead(),
            cell_m: cell(),
            region_radius_m: radius(),
            region_walls: walls(),
        }
    }
}

fn one_second() -> Spanned<f64> {
    Spanned::new(0..0, 1.0)
}
fn lead() -> Spanned<f64> {
    Spanned::new(0..0, 0.2)
}
fn cell() -> Spanned<f64> {
    Spanned::new(0..0, 2.0)
}
fn radius() -> Spanned<f64> {
    Spanned::new(0..0, 60.0)
}
fn walls() -> bool {
    true
}

impl PlannerSection {
    /// The planning period in ticks of `tick_s`.
    pub fn period_ticks(&self, tick_s: f64) -> u64 {
        (self.period_s.get_ref() / tick_s).round().max(1.0) as u64
    }

    /// The lead L in ticks of `tick_s`.
    pub fn lead_ticks(&self, tick_s: f64) -> u64 {
        (self.lead_s.get_ref() / tick_s).round().max(1.0) as u64
    }

    /// Checks the values against each other and the tick; errors point at the offending key.
    pub fn validate(&self, path: &Path, text: &str, tick_s: f64) -> Result<(), ConfigError> {
        let err = |span: std::ops::Range<usize>, field: &str, msg: String| {
            ConfigError::at(path, text, span, field, msg)
        };
        for (v, field, lo, hi) in [
            (&self.period_s, "planner.period_s", tick_s, 60.0),
            (&self.lead_s, "planner.lead_s", tick_s, 60.0),
            (&self.cell_m, "planner.cell_m", 0.5, 10.0),
            (
                &self.region_radius_m,
                "planner.region_radius_m",
                5.0,
                1000.0,
            ),
        ] {
            let x = *v.get_ref();
            if !(x.is_finite() && (lo..=hi).contains(&x)) {
                return Err(err(
                    v.span(),
                    field,
                    format!("{x} is out of range; allowed {lo}..={hi}"),
                ));
            }
        }
        for (v, field) in [
            (&self.period_s, "planner.period_s"),
            (&self.lead_s, "planner.lead_s"),
        ] {
            let ticks = v.get_ref() / tick_s;
            if (ticks - ticks.round()).abs() > 1e-9 {
                return Err(err(
                    v.span(),
                    field,
                    format!(
                        "{} s is not a whole number of ticks of run.tick_s = {tick_s} s",
                        v.get_ref()
                    ),
                ));
            }
        }
        if self.lead_s.get_ref() > self.period_s.get_ref() {
            return Err(err(
                self.lead_s.span(),
                "planner.lead_s",
                format!(
                    "{} s is longer than planner.period_s = {} s; allowed: at most the period",
                    self.lead_s.get_ref(),
                    self.period_s.get_ref()
                ),
            ));
        }
        Ok(())
    }
}
