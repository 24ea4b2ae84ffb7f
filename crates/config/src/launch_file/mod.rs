//! `launch.toml`: the deployment file (services, run mode, scenario, preference), parsed with
//! unknown keys denied and validated with errors that name file, line, column and the
//! allowed values.

mod console;
pub mod cpu;
mod diagnostic;
#[cfg(test)]
mod fuzz;
mod hosts;
mod learner;
mod nodes;
mod oracle;
mod order;
mod overrides;
mod planner;
mod preference;
mod recording;
mod scenario;
mod services;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use mpl_physics::PresetName;
use mpl_runtime::Wakeup;
use serde::Deserialize;
use toml::Spanned;

pub use console::ConsoleSection;
pub use diagnostic::ConfigError;
pub use hosts::{HostSection, TlsSection};
pub use learner::LearnerSection;
pub use oracle::OracleSection;
pub use order::start_order;
pub use planner::PlannerSection;
pub use preference::PreferenceSection;
pub use recording::{LoggerSection, RecorderSection, ReplaySection, LIVE_ADDRESS};
pub use scenario::ScenarioSection;

/// The whole launch file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaunchFile {
    /// Name of the deployment; part of the run directory name.
    #[serde(default = "default_name")]
    pub name: Spanned<String>,
    /// Seed of every random draw of the run.
    #[serde(default)]
    pub seed: u64,
    /// Run mode and timing.
    #[serde(default)]
    pub run: RunSection,
    /// The team and its route.
    #[serde(default)]
    pub scenario: ScenarioSection,
    /// The physics model.
    #[serde(default)]
    pub physics: PhysicsSection,
    /// The preference when no learner runs.
    #[serde(default)]
    pub preference: PreferenceSection,
    /// The planner (A* waypoints, IRIS region, feasibility).
    #[serde(default)]
    pub planner: PlannerSection,
    /// The simulated supervisor.
    #[serde(default)]
    pub oracle: OracleSection,
    /// The preference model.
    #[serde(default)]
    pub learner: LearnerSection,
    /// The MCAP recorder.
    #[serde(default)]
    pub recorder: RecorderSection,
    /// The rerun logger sidecar.
    #[serde(default)]
    pub logger: LoggerSection,
    /// The supervisor's web console.
    #[serde(default)]
    pub console: ConsoleSection,
    /// Replay of a recording in place of physics (written by `mpl replay`).
    #[serde(default)]
    pub replay: Option<ReplaySection>,
    /// The machines the services run on (empty: one host); docs/hosts.md.
    #[serde(default)]
    pub hosts: BTreeMap<Spanned<String>, HostSection>,
    /// The services to start, by name.
    pub services: BTreeMap<Spanned<String>, ServiceSection>,
}

fn default_name() -> Spanned<String> {
    Spanned::new(0..0, "mpl".to_string())
}

impl LaunchFile {
    /// False for a listed service that its own section switches off (`[logger] enabled =
    /// false`).
    pub fn enabled(&self, service: &str) -> bool {
        match service {
            "recorder" => self.recorder.enabled,
            "logger" => self.logger.enabled,
            _ => true,
        }
    }
}

/// `[run]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSection {
    /// `lockstep` (deterministic) or `realtime` (wall-clock rate).
    #[serde(default)]
    pub mode: Mode,
    /// Ticks to simulate.
    #[serde(default = "default_ticks")]
    pub ticks: Spanned<u64>,
    /// Control period, s.
    #[serde(default = "default_tick_s")]
    pub tick_s: Spanned<f64>,
    /// Real-time speed factor (2.0 = twice wall-clock rate).
    #[serde(default = "default_one")]
    pub speed: Spanned<f64>,
    /// `event` or `busy-poll`.
    #[serde(default, deserialize_with = "wakeup_by_name")]
    pub wakeup: Wakeup,
    /// Seconds a service gets to stop after a stop request before it is killed.
    #[serde(default = "default_grace")]
    pub grace_s: Spanned<f64>,
    /// Seconds a service gets to report ready.
    #[serde(default = "default_ready")]
    pub ready_timeout_s: Spanned<f64>,
    /// Seconds without a health notice after which a ready service counts as hung (stopped,
    /// deadlocked) and is killed; its restart policy then applies.
    #[serde(default = "default_heartbeat_timeout")]
    pub heartbeat_timeout_s: Spanned<f64>,
    /// Serve missions one after another (`mpl eval`): physics flies `ticks` per `episode`
    /// start from the same initial conditions and exits on an episode stop (lockstep only).
    #[serde(default = "default_false")]
    pub series: Spanned<bool>,
    /// End a lockstep mission once every target of the site has been visited (`run.ticks`
    /// stays the longest it may fly).
    #[serde(default = "default_false")]
    pub until_done: Spanned<bool>,
    /// Record spans per tick and stage and write `trace.json` at the end of the run.
    #[serde(default = "default_true")]
    pub trace: Spanned<bool>,
}

impl Default for RunSection {
    fn default() -> Self {
        Self {
            mode: Mode::default(),
            ticks: default_ticks(),
            tick_s: default_tick_s(),
            speed: default_one(),
            wakeup: Wakeup::default(),
            grace_s: default_grace(),
            ready_timeout_s: default_ready(),
            heartbeat_timeout_s: default_heartbeat_timeout(),
            series: default_false(),
            until_done: default_false(),
            trace: default_true(),
        }
    }
}

fn default_true() -> Spanned<bool> {
    Spanned::new(0..0, true)
}
fn default_false() -> Spanned<bool> {
    Spanned::new(0..0, false)
}
fn default_ticks() -> Spanned<u64> {
    Spanned::new(0..0, 2000)
}
fn default_tick_s() -> Spanned<f64> {
    Spanned::new(0..0, 0.05)
}
fn default_one() -> Spanned<f64> {
    Spanned::new(0..0, 1.0)
}
fn default_grace() -> Spanned<f64> {
    Spanned::new(0..0, 3.0)
}
fn default_ready() -> Spanned<f64> {
    Spanned::new(0..0, 30.0)
}
fn default_heartbeat_timeout() -> Spanned<f64> {
    Spanned::new(0..0, 5.0)
}

/// Run mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Every stage waits for its inputs of tick k; deterministic.
    #[default]
    Lockstep,
    /// Physics steps at wall-clock rate times the speed factor.
    Realtime,
}

impl Mode {
    /// Name as in the file.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Lockstep => "lockstep",
            Mode::Realtime => "realtime",
        }
    }
}

/// `run.wakeup`: the runtime's wakeup mode by its name (`event`, `busy-poll`).
fn wakeup_by_name<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Wakeup, D::Error> {
    let name = String::deserialize(d)?;
    Wakeup::from_name(&name).ok_or_else(|| {
        serde::de::Error::custom(format!(
            "unknown variant `{name}`, expected `{}` or `{}`",
            Wakeup::Event.name(),
            Wakeup::BusyPoll.name()
        ))
    })
}

/// `[physics]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhysicsSection {
    /// Flaw preset: `airsim` (default) or `paper`.
    #[serde(default)]
    pub preset: PresetName,
    /// Agent model: `point-mass` (default; hovers by assumption) or `quadrotor` (rigid body
    /// with real gravity, spec/flocking.md section 5).
    #[serde(default = "default_model")]
    pub model: Spanned<AgentModel>,
    /// `[physics.quadrotor]`: the airframe, rotors and controller gains (defaults: a 1 kg
    /// class quadrotor; every key optional).
    #[serde(default)]
    pub quadrotor: Option<Spanned<mpl_physics::QuadrotorParams>>,
}

fn default_model() -> Spanned<AgentModel> {
    Spanned::new(0..0, AgentModel::PointMass)
}

/// `physics.model`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AgentModel {
    /// The point mass with realistic flaws (spec/flocking.md section 4).
    #[default]
    PointMass,
    /// The rigid-body quadrotor.
    Quadrotor,
}

impl Default for PhysicsSection {
    fn default() -> Self {
        Self {
            preset: PresetName::default(),
            model: default_model(),
            quadrotor: None,
        }
    }
}

impl PhysicsSection {
    /// The quadrotor parameters in use (the defaults when the table is absent).
    pub fn quadrotor_params(&self) -> mpl_physics::QuadrotorParams {
        self.quadrotor
            .as_ref()
            .map(|q| *q.get_ref())
            .unwrap_or_default()
    }
}

/// `[services.NAME]`.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServiceSection {
    /// Services that must be ready before this one starts.
    #[serde(default)]
    pub depends_on: Vec<Spanned<String>>,
    /// `never`, `on-failure` or `always`.
    #[serde(default)]
    pub restart: Restart,
    /// Restarts allowed before the run is stopped.
    #[serde(default = "default_max_restarts")]
    pub max_restarts: u32,
    /// First restart delay, ms; doubles with every restart.
    #[serde(default = "default_backoff")]
    pub backoff_ms: u64,
    /// The CPU to pin the service to (see [`cpu`]); none: the scheduler's choice.
    #[serde(default)]
    pub cpu: Option<Spanned<i64>>,
    /// A user's own node: the program and its arguments (`{python}` is the project's Python
    /// environment). Built-in services have none.
    #[serde(default)]
    pub command: Option<Spanned<Vec<String>>>,
    /// A user's own node: the topics it reads.
    #[serde(default)]
    pub inputs: Option<Spanned<Vec<String>>>,
    /// A user's own node: the topics it publishes (besides `health`).
    #[serde(default)]
    pub outputs: Option<Spanned<Vec<String>>>,
    /// A user's own node: it only observes (when it dies for good the run goes on).
    #[serde(default)]
    pub observer: Option<Spanned<bool>>,
    /// The host it runs on (`[hosts.NAME]`; default: physics' host).
    #[serde(default)]
    pub host: Option<Spanned<String>>,
}

fn default_max_restarts() -> u32 {
    3
}
fn default_backoff() -> u64 {
    200
}

/// Restart policy of a service.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Restart {
    /// A dead service stops the run.
    #[default]
    Never,
    /// Restart after a failure: any exit before the run ends (a crash, a non-zero exit, or a
    /// clean exit on someone else's SIGTERM), or no heartbeat.
    OnFailure,
    /// Restart after any exit; within a run the same as `OnFailure`, since every exit
    /// before the end is a failure.
    Always,
}

impl Restart {
    /// Name as in the file.
    pub fn name(self) -> &'static str {
        match self {
            Restart::Never => "never",
            Restart::OnFailure => "on-failure",
            Restart::Always => "always",
        }
    }
}

/// A parsed and validated launch file with its source text (as used, overrides applied).
#[derive(Debug, Clone)]
pub struct Loaded {
    /// The parsed file.
    pub file: LaunchFile,
    /// The text it was parsed from.
    pub text: String,
    /// Service names in start order.
    pub order: Vec<String>,
    /// The folder relative paths in the file are resolved against.
    pub base_dir: PathBuf,
    /// The supervisor `[oracle]` names (sampled test user 0 when the section is absent).
    pub user: mpl_oracle::User,
    /// The site `[scenario]` names (generated, loaded or open terrain).
    pub site: std::sync::Arc<mpl_physics::Site>,
    /// The user's own nodes among the services, by name.
    pub user_nodes: BTreeMap<String, crate::registry::UserNode>,
}

/// Reads, overrides (`--set section.key=value`), parses and validates a launch file; relative
/// paths in it are resolved against the file's folder.
pub fn load(path: &Path, overrides: &[String]) -> Result<Loaded, ConfigError> {
    let parent = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let base = std::fs::canonicalize(parent).unwrap_or_else(|_| parent.to_path_buf());
    load_with_base(path, overrides, &base)
}

/// As [`load`], resolving relative paths against `base` (services read the run directory's
/// copy of the file but resolve against the original's folder).
pub fn load_with_base(
    path: &Path,
    overrides: &[String],
    base: &Path,
) -> Result<Loaded, ConfigError> {
    let original = mpl_files::read_text_limited(path, mpl_files::LAUNCH_FILE_LIMIT)
        .map_err(|e| ConfigError::io(path, &e))?;
    let text = overrides::apply(path, &original, overrides)?;
    parse(path, &text, base).map_err(|mut e| {
        if !overrides.is_empty() {
            // Lines and columns then refer to the file with the overrides applied.
            e.path = PathBuf::from(format!("{} (with command-line overrides)", path.display()));
        }
        e
    })
}

/// Parses and validates launch-file text; `path` names it in errors, `base` resolves its
/// relative paths.
pub fn parse(path: &Path, text: &str, base: &Path) -> Result<Loaded, ConfigError> {
    let file: LaunchFile =
        toml::from_str(text).map_err(|e| ConfigError::from_toml(path, text, &e))?;
    validate(path, text, &file)?;
    let user_nodes = services::user_nodes(path, text, &file)?;
    hosts::validate(path, text, &file)?;
    cpu::validate(path, text, &file)?;
    file.learner.validate(path, text)?;
    file.planner
        .validate(path, text, *file.run.tick_s.get_ref())?;
    let mut order = start_order(path, text, &file)?;
    order.retain(|n| file.enabled(n));
    recording::observers_first(&mut order, &file);
    let user = oracle::resolve_user(path, text, &file.oracle, base)?;
    let site = scenario::resolve_site(path, text, &file.scenario, base)?;
    let loaded = Loaded {
        file,
        text: text.to_string(),
        order,
        base_dir: base.to_path_buf(),
        user,
        site,
        user_nodes,
    };
    // The team at tick 0, with the contact rule of every tick: no start in contact.
    if let Err(e) = mpl_physics::World::on_site(loaded.world_config(), &loaded.site) {
        let s = &loaded.file.scenario;
        return Err(ConfigError::at(
            path,
            text,
            s.robots.span(),
            "scenario.robots, scenario.spacing, scenario.start",
            e.to_string(),
        ));
    }
    Ok(loaded)
}

fn validate(path: &Path, text: &str, f: &LaunchFile) -> Result<(), ConfigError> {
    let err = |span: std::ops::Range<usize>, field: &str, msg: String| {
        ConfigError::at(path, text, span, field, msg)
    };
    if *f.physics.model.get_ref() == AgentModel::Quadrotor {
        let span = f
            .physics
            .quadrotor
            .as_ref()
            .map_or(f.physics.model.span(), |q| q.span());
        let q = f.physics.quadrotor_params();
        if let Err(e) = q.validate() {
            return Err(err(span, "physics.quadrotor", e.to_string()));
        }
        let steps = *f.run.tick_s.get_ref() * f64::from(q.physics_hz);
        if (steps - steps.round()).abs() > 1e-9 || steps.round() < 1.0 {
            return Err(err(
                f.run.tick_s.span(),
                "run.tick_s",
                format!(
                    "{} s is not a whole number of quadrotor steps at physics_hz = {}: \
                     use a multiple of {} s",
                    f.run.tick_s.get_ref(),
                    q.physics_hz,
                    1.0 / f64::from(q.physics_hz)
                ),
            ));
        }
    }
    let name = f.name.get_ref();
    if name.is_empty()
        || name.len() > 32
        || !name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
    {
        return Err(err(
            f.name.span(),
            "name",
            format!("{name:?} is not allowed: use 1 to 32 letters, digits, '-' or '_'"),
        ));
    }
    let r = &f.run;
    if *r.ticks.get_ref() == 0 || *r.ticks.get_ref() > 100_000_000 {
        return Err(err(
            r.ticks.span(),
            "run.ticks",
            format!(
                "{} is out of range; allowed 1..=100000000",
                r.ticks.get_ref()
            ),
        ));
    }
    let ranged = |v: &Spanned<f64>, field: &str, lo: f64, hi: f64| {
        let x = *v.get_ref();
        if x.is_finite() && x >= lo && x <= hi {
            Ok(())
        } else {
            Err(err(
                v.span(),
                field,
                format!("{x} is out of range; allowed {lo}..={hi}"),
            ))
        }
    };
    ranged(&r.tick_s, "run.tick_s", 0.01, 1.0)?;
    ranged(&r.speed, "run.speed", 0.01, 1000.0)?;
    ranged(&r.grace_s, "run.grace_s", 0.1, 60.0)?;
    ranged(&r.ready_timeout_s, "run.ready_timeout_s", 1.0, 600.0)?;
    // Heartbeats come every second: anything shorter than two would kill healthy services.
    ranged(
        &r.heartbeat_timeout_s,
        "run.heartbeat_timeout_s",
        2.0,
        3600.0,
    )?;
    if *r.until_done.get_ref() && r.mode != Mode::Lockstep {
        return Err(err(
            r.until_done.span(),
            "run.until_done",
            "ending at the last target is for lockstep runs; set run.mode = \"lockstep\"".into(),
        ));
    }
    if *r.series.get_ref() && r.mode != Mode::Lockstep {
        return Err(err(
            r.series.span(),
            "run.series",
            "a series of missions runs in lockstep only; set run.mode = \"lockstep\"".into(),
        ));
    }
    let robots = *f.scenario.robots.get_ref();
    if !(1..=mpl_schema::MAX_ROBOTS as u32).contains(&robots) {
        return Err(err(
            f.scenario.robots.span(),
            "scenario.robots",
            format!(
                "{robots} is out of range; allowed 1..={}",
                mpl_schema::MAX_ROBOTS
            ),
        ));
    }
    ranged(&f.scenario.spacing, "scenario.spacing", 0.5, 100.0)?;
    if f.scenario.waypoints.get_ref().len() > mpl_schema::MAX_WAYPOINTS {
        return Err(err(
            f.scenario.waypoints.span(),
            "scenario.waypoints",
            format!(
                "{} waypoints; allowed at most {}",
                f.scenario.waypoints.get_ref().len(),
                mpl_schema::MAX_WAYPOINTS
            ),
        ));
    }
    f.preference.validate(path, text)?;
    f.logger.validate(path)?;
    f.console.validate(path, text)?;
    let listed = |n: &str| f.services.keys().any(|k| k.get_ref() == n);
    if listed("console") && *r.series.get_ref() {
        return Err(err(
            r.series.span(),
            "run.series",
            "a person at the console supervises one mission; a series (mpl eval) runs the \
             simulated supervisor: remove [services.console] or run.series"
                .into(),
        ));
    }
    // A replay of a person's run publishes their instructions from the recording.
    let replayed_instructions = f.replay.as_ref().is_some_and(|r| {
        r.topics
            .iter()
            .any(|t| t.get_ref() == mpl_schema::Topic::Instruction.name())
    });
    if f.oracle.shadow && !listed("console") && !replayed_instructions {
        return Err(err(
            0..0,
            "oracle.shadow",
            "a shadow oracle stays silent beside a person at the console, and no \
             [services.console] is listed: remove oracle.shadow, or add [services.console]"
                .into(),
        ));
    }
    if !f.services.keys().any(|k| k.get_ref() == "physics") {
        return Err(err(
            0..0,
            "services",
            "no [services.physics]: physics owns the clock and must run".into(),
        ));
    }
    Ok(())
}
