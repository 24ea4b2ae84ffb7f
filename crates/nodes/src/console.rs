//! The console core: a person's answers become the `instruction` of each period (the same
//! periods and message as the simulated supervisor's, so the learner, the intervention count
//! and the recordings see no difference), and the team becomes the frame the page shows.

use std::collections::VecDeque;

use mpl_console::view::{
    BehaviourView, Frame, LogEntry, ObstacleView, PeriodView, SiteView, TargetView,
};
use mpl_flocking::preference::RANGES;
use mpl_oracle::{InterventionLog, Judgement, PeriodClock, PeriodEnd};
use mpl_schema::{Instruction, ObstacleShape, Plan, Scene, State, TargetKind};

/// Periods with an instruction kept for the page's log.
pub const LOG_SHOWN: usize = 30;

/// What a console keeps for its restart (`services/console-log.json`).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Saved {
    /// The intervention log.
    pub log: InterventionLog,
    /// The periods with an instruction the page lists.
    pub shown: Vec<LogEntry>,
}

/// What the page shows beside the state.
#[derive(Debug, Clone, Copy)]
pub struct Shown<'a> {
    /// The preference flown, normalised.
    pub h_hat: [f64; 4],
    /// The learner's updates (None: no learner runs).
    pub updates: Option<u32>,
    /// The plan in force.
    pub plan: Option<&'a Plan>,
    /// Lockstep: the period waiting for the person's answer (the page then shows its mean R).
    pub ended: Option<&'a PeriodEnd>,
    /// The site's bounds (the region's slice is clipped to them).
    pub bounds: [f64; 4],
    /// Wall clock (Unix ms) when the state was taken.
    pub taken_unix_ms: f64,
    /// Wall clock (Unix ms) of the last instruction published.
    pub answered_unix_ms: Option<f64>,
    /// Wall clock (Unix ms) when the learner's current update count was first seen.
    pub updated_unix_ms: Option<f64>,
}

/// One person supervising one mission through the console.
#[derive(Debug, Clone)]
pub struct ConsoleNode {
    clock: PeriodClock,
    /// Seconds of wall clock per tick at the run's pace (`run.tick_s / run.speed`).
    pace_s: f64,
    log: InterventionLog,
    shown: VecDeque<LogEntry>,
}

/// A behaviour value in physical units (the behaviour's range, not clamped).
fn physical(b: usize, x: f64) -> f64 {
    let (lo, hi) = RANGES[b];
    lo + x * (hi - lo)
}

/// True when the team is near an obstacle (safety distance observable).
pub fn near_obstacle(features: &[f64; 20]) -> bool {
    mpl_oracle::synth::situation_bits(features) & 1 != 0
}

impl ConsoleNode {
    /// A console of `period_ticks` ticks a period, at `pace_s` wall-clock seconds a tick.
    pub fn new(period_ticks: u32, pace_s: f64) -> Self {
        Self {
            clock: PeriodClock::new(period_ticks),
            pace_s,
            log: InterventionLog::default(),
            shown: VecDeque::with_capacity(LOG_SHOWN),
        }
    }

    /// Takes the state of `tick`: the period it ends, if any.
    pub fn observe(&mut self, tick: u64, behaviour: &[f64; 4]) -> Option<PeriodEnd> {
        self.clock.observe(tick, behaviour)
    }

    /// The person's answer `ins` to the period `end`: recorded in the intervention log and
    /// written into the `instruction` message (everything but the header). Every behaviour the
    /// page offered counts as judged (safety only near an obstacle, as for the oracle).
    pub fn answer(&mut self, end: &PeriodEnd, ins: [i32; 4], near: bool, m: &mut Instruction) {
        let judgement = Judgement {
            ins: ins.map(|v| v.signum()),
            judged: 0b0111 | (u32::from(near) << 3),
            waiting: 0,
        };
        self.log.record(end.period, end.tick, &judgement);
        if judgement.intervening() {
            if self.shown.len() == LOG_SHOWN {
                self.shown.pop_front();
            }
            self.shown.push_back(LogEntry {
                period: end.period,
                tick: end.tick,
                ins: judgement.ins,
            });
        }
        m.ins = judgement.ins;
        m.judged = judgement.judged;
        m.intervening = u32::from(judgement.intervening());
        m.behaviour = end.behaviour;
        m.state_tick = end.tick;
    }

    /// The intervention log so far.
    pub fn log(&self) -> &InterventionLog {
        &self.log
    }

    /// What a restarted console goes on from: the interventions and the page's log.
    pub fn saved(&self) -> Saved {
        Saved {
            log: self.log.clone(),
            shown: self.shown.iter().copied().collect(),
        }
    }

    /// Goes on from what a previous console process of the run left.
    pub fn resume(&mut self, saved: Saved) {
        self.clock.resume_after(saved.log.periods);
        self.log = saved.log;
        self.shown = saved
            .shown
            .into_iter()
            .rev()
            .take(LOG_SHOWN)
            .rev()
            .collect();
    }

    /// The frame the page shows of state `st`.
    pub fn frame(&self, st: &State, with: &Shown<'_>) -> Frame {
        let Shown {
            h_hat,
            updates,
            plan,
            ended,
            bounds,
            taken_unix_ms,
            answered_unix_ms,
            updated_unix_ms,
        } = *with;
        let n = (st.n_robots as usize).min(st.robots.len());
        let robots = st.robots[..n]
            .iter()
            .map(|r| [r.pos[0], r.pos[1], r.pos[2], r.vel[0], r.vel[1]].map(|v| v as f32))
            .collect::<Vec<_>>();
        let mean_z = st.robots[..n].iter().map(|r| r.pos[2]).sum::<f64>() / n.max(1) as f64;
        let r_period = ended
            .map(|e| e.behaviour)
            .or_else(|| self.clock.mean())
            .unwrap_or(st.behaviour);
        let behaviours = std::array::from_fn(|b| BehaviourView {
            h_hat: h_hat[b],
            h_hat_physical: physical(b, h_hat[b]),
            r: st.behaviour[b],
            r_physical: physical(b, st.behaviour[b]),
            r_period: r_period[b],
            r_period_physical: physical(b, r_period[b]),
        });
        let tick = st.header.tick;
        let end_tick = match ended {
            Some(e) => e.tick,
            None => self
                .clock
                .end_tick()
                .unwrap_or((tick / self.clock.period_ticks() + 1) * self.clock.period_ticks() - 1),
        };
        let ticks_left = end_tick.saturating_sub(tick);
        let (route, region) = match plan {
            Some(p) => {
                let w = (p.n_waypoints as usize).min(p.waypoints.len());
                let f = (p.n_faces as usize).min(p.region_a.len());
                (
                    p.waypoints[..w].iter().map(|w| [w[0], w[1]]).collect(),
                    mpl_console::region::slice(&p.region_a[..f], &p.region_b[..f], mean_z, bounds),
                )
            }
            None => (Vec::new(), Vec::new()),
        };
        Frame {
            tick,
            sim_time: st.sim_time,
            taken_unix_ms,
            robots,
            visited: st.targets_visited,
            collisions: st.collision_events,
            route,
            region: if plan.is_some_and(|p| p.n_faces > 0) {
                region
            } else {
                Vec::new()
            },
            behaviours,
            features: st.features,
            near_obstacle: near_obstacle(&st.features),
            updates,
            period: PeriodView {
                index: ended.map_or(self.clock.ended(), |e| e.period),
                end_tick,
                ticks_left,
                seconds_left: ticks_left as f64 * self.pace_s,
            },
            log: self.shown.iter().copied().collect(),
            interventions: self.log.count() as u64,
            instruction_steps: self.log.instruction_steps,
            answered_unix_ms,
            updated_unix_ms,
        }
    }

    /// The report (`services/console.json`), shaped as the oracle's so that `summary.json`
    /// counts a person's interventions as it counts the oracle's.
    pub fn report(&self) -> serde_json::Value {
        let person = serde_json::json!({ "id": "person", "type": "person" });
        crate::oracle::supervisor_report("console", person, &self.log)
    }
}

/// The site as the page draws it.
pub fn site(scene: &Scene) -> SiteView {
    let no = (scene.n_obstacles as usize).min(scene.obstacles.len());
    let nt = (scene.n_targets as usize).min(scene.targets.len());
    SiteView {
        bounds: scene.bounds,
        obstacles: scene.obstacles[..no]
            .iter()
            .map(|o| ObstacleView {
                center: [o.center[0], o.center[1]],
                half: [o.half_extents[0], o.half_extents[1]],
                top: o.center[2] + o.half_extents[2],
                yaw: o.yaw,
                round: o.shape == ObstacleShape::Cylinder as u32,
            })
            .collect(),
        targets: scene.targets[..nt]
            .iter()
            .map(|t| TargetView {
                pos: [t.pos[0], t.pos[1]],
                kind: if t.kind == TargetKind::Fire as u32 {
                    "fire"
                } else {
                    "victim"
                },
            })
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_answer_is_the_oracles_message_and_log() {
        let mut c = ConsoleNode::new(4, 0.05);
        let mut ends = Vec::new();
        for t in 0..8u64 {
            ends.extend(c.observe(t, &[0.2, 0.4, 0.6, 0.8]));
        }
        assert_eq!(ends.len(), 2);
        let mut m = crate::oracle::blank_instruction();
        c.answer(&ends[0], [0, 1, -1, 1], false, &mut m);
        assert_eq!(
            (m.ins, m.judged, m.intervening, m.state_tick),
            ([0, 1, -1, 1], 0b0111, 1, 3)
        );
        assert_eq!(m.behaviour, [0.2, 0.4, 0.6, 0.8]);
        c.answer(&ends[1], [0; 4], true, &mut m);
        assert_eq!((m.intervening, m.judged), (0, 0b1111));
        let r = c.report();
        assert_eq!(
            (r["interventions"].as_u64(), r["periods"].as_u64()),
            (Some(1), Some(2))
        );
        assert_eq!(r["qualified_periods"].as_u64(), Some(1));
        assert!((physical(2, 0.5) - 5.5).abs() < 1e-12);
    }
}
