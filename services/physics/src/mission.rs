//! Mission bookkeeping: which targets the team has visited (its centroid passed within
//! [`VISIT_RADIUS`] horizontally) and when.

use nalgebra::Vector3;
use serde::Serialize;

use crate::site::{Target, TargetKind};

/// A target is visited when the team centroid passes within this horizontal distance, m.
pub const VISIT_RADIUS: f64 = 15.0;

/// One target and when it was visited.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TargetRecord {
    /// Position, m.
    pub pos: [f64; 3],
    /// Victim or fire.
    pub kind: TargetKind,
    /// Simulated time of the first visit, s (None: not yet).
    pub visited_at: Option<f64>,
}

/// The targets of a mission and their visits.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Mission {
    /// Every target, in the site's order.
    pub targets: Vec<TargetRecord>,
}

impl Mission {
    /// Nothing visited yet.
    pub fn new(targets: &[Target]) -> Self {
        Self {
            targets: targets
                .iter()
                .map(|t| TargetRecord {
                    pos: t.pos,
                    kind: t.kind,
                    visited_at: None,
                })
                .collect(),
        }
    }

    /// Marks the targets within [`VISIT_RADIUS`] of the centroid `c` visited at `time`.
    pub fn update(&mut self, c: &Vector3<f64>, time: f64) {
        for t in &mut self.targets {
            if t.visited_at.is_none() && (t.pos[0] - c.x).hypot(t.pos[1] - c.y) < VISIT_RADIUS {
                t.visited_at = Some(time);
            }
        }
    }

    /// The visited targets as a bit set (bit j: target j; the first 64 targets).
    pub fn visited_mask(&self) -> u64 {
        self.targets
            .iter()
            .take(64)
            .enumerate()
            .filter(|(_, t)| t.visited_at.is_some())
            .fold(0, |m, (j, _)| m | 1 << j)
    }

    /// Number of targets visited.
    pub fn visited(&self) -> usize {
        self.targets
            .iter()
            .filter(|t| t.visited_at.is_some())
            .count()
    }

    /// Time the last target was visited, when every target has been (None otherwise or
    /// without targets).
    pub fn completed_at(&self) -> Option<f64> {
        if self.targets.is_empty() {
            return None;
        }
        self.targets
            .iter()
            .map(|t| t.visited_at)
            .try_fold(0.0f64, |m, v| v.map(|v| m.max(v)))
    }

    /// The unvisited target horizontally nearest to `c` (ties: the first in site order).
    pub fn nearest_unvisited(&self, c: &Vector3<f64>) -> Option<Vector3<f64>> {
        self.targets
            .iter()
            .filter(|t| t.visited_at.is_none())
            .map(|t| ((t.pos[0] - c.x).hypot(t.pos[1] - c.y), t))
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, t)| Vector3::from(t.pos))
    }
}
