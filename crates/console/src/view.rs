//! What the page shows, as the pipeline hands it over: the site once, then the newest frame of
//! the team. Serialised to JSON for the page (`console.js` reads these field names).

use serde::Serialize;

/// The site: bounds, buildings and targets (sent to a page when it connects).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct SiteView {
    /// `[x_min, y_min, x_max, y_max]`, m.
    pub bounds: [f64; 4],
    /// Buildings and other obstacles.
    pub obstacles: Vec<ObstacleView>,
    /// Victims and fire spots.
    pub targets: Vec<TargetView>,
}

/// One obstacle seen from above.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ObstacleView {
    /// Centre `[x, y]`, m.
    pub center: [f64; 2],
    /// Half extents `[x, y]`, m (a cylinder: radius, radius).
    pub half: [f64; 2],
    /// Height of its top, m.
    pub top: f64,
    /// Rotation about z, rad.
    pub yaw: f64,
    /// `true` for a cylinder, else a box.
    pub round: bool,
}

/// One target.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TargetView {
    /// Position `[x, y]`, m.
    pub pos: [f64; 2],
    /// `victim` or `fire`.
    pub kind: &'static str,
}

/// One behaviour as the page shows it: the preference flown Ĥ and the measured R, normalised
/// (0..1 over the behaviour's range) and in physical units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BehaviourView {
    /// Ĥ, normalised.
    pub h_hat: f64,
    /// Ĥ in physical units.
    pub h_hat_physical: f64,
    /// R of the newest state, normalised.
    pub r: f64,
    /// R of the newest state in physical units.
    pub r_physical: f64,
    /// R averaged over the running period's states so far (or the ended period's, while it
    /// waits for an answer), normalised.
    pub r_period: f64,
    /// [`Self::r_period`] in physical units.
    pub r_period_physical: f64,
}

/// The instruction period as the page counts it down.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PeriodView {
    /// Periods ended so far (the running one's ordinal).
    pub index: u64,
    /// Last tick of the running period.
    pub end_tick: u64,
    /// Ticks until it ends.
    pub ticks_left: u64,
    /// Seconds until it ends at the run's pace (`run.tick_s / run.speed` a tick).
    pub seconds_left: f64,
}

/// One period of the intervention log.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct LogEntry {
    /// The period's ordinal.
    pub period: u64,
    /// Tick of its last state.
    pub tick: u64,
    /// What was sent per behaviour.
    pub ins: [i32; 4],
}

/// The newest frame of the team.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Frame {
    /// Physics' tick of the state shown.
    pub tick: u64,
    /// Its simulated time, s.
    pub sim_time: f64,
    /// Wall clock (Unix ms) when the console took the state: the page shows its age.
    pub taken_unix_ms: f64,
    /// Per robot `[x, y, z, vx, vy]` (m, m/s).
    pub robots: Vec<[f32; 5]>,
    /// Bit i set when target i has been visited.
    pub visited: u64,
    /// Contact events so far.
    pub collisions: u32,
    /// The plan in force: waypoints `[x, y]` and the IRIS region's slice at the team's height.
    pub route: Vec<[f64; 2]>,
    /// The IRIS region's outline at the team's mean height (empty: no region).
    pub region: Vec<[f64; 2]>,
    /// Inner distance, height, speed, safety distance.
    pub behaviours: [BehaviourView; 4],
    /// The feature vector I of the state (the situation the team is in).
    pub features: [f64; 20],
    /// The team is near an obstacle (safety distance is observable).
    pub near_obstacle: bool,
    /// The learner's updates for this supervisor (None: no learner runs).
    pub updates: Option<u32>,
    /// The running instruction period.
    pub period: PeriodView,
    /// The newest periods in which something was sent, newest last.
    pub log: Vec<LogEntry>,
    /// Interventions so far (runs of periods with an instruction).
    pub interventions: u64,
    /// Periods with an instruction so far.
    pub instruction_steps: u64,
    /// Wall clock (Unix ms) when the console last published an instruction.
    pub answered_unix_ms: Option<f64>,
    /// Wall clock (Unix ms) when the console first saw the learner's current update count.
    pub updated_unix_ms: Option<f64>,
}
