//! The per-tick core of every pipeline service, one module per service: typed config in,
//! messages out, no ports. A service process (`mpl service NAME`) wraps its core in ports,
//! waits, journals and checkpoints; `mpl simulate` calls the same cores in tick order in one
//! process. Each per-tick rule therefore exists once, here, and the two agree bit for bit.
//!
//! | module | core | what it does each tick |
//! |---|---|---|
//! | [`physics`] | [`physics::Horizon`], `mpl_physics::World` | advance, `state` and `scene` messages |
//! | [`planner`] | [`planner::PlannerNode`], [`schedule::PlanSchedule`] | a `plan` on planning ticks, valid L ticks later |
//! | [`flocking`] | [`flocking::FlockingNode`] | `command` k from `state` k, the plan due, Ĥ |
//! | [`learner`] | [`learner::LearnerNode`] | instructions first, then Ĥ of the state |
//! | [`oracle`] | `mpl_oracle::Supervisor` | `truth` every tick, `instruction` every period |
//! | [`console`] | [`console::ConsoleNode`] | a person's `instruction` every period, the page's frame |
//!
//! The preference a stage flies (Ĥ, else the fixed one) is [`preference::flown`].

pub mod console;
pub mod flocking;
pub mod learner;
pub mod oracle;
pub mod physics;
pub mod planner;
pub mod preference;
pub mod schedule;

/// Why a node could not be built from a message or a model.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    /// The `scene` message does not describe a site the flocking law can use.
    #[error("the scene message: {0}")]
    Scene(#[from] mpl_flocking::airspace::AirspaceError),
}
