//! The physics library: the earthquake site ([`site`]), the point-mass agent model with
//! realistic flaws (spec/flocking.md section 4), contacts with parry3d-f64 and the behaviour
//! sensing the oracle and learner read (spec/mpl.md sections 1 and 2).
//!
//! Knows nothing of iceoryx2: the physics service shell feeds it commands and publishes what
//! [`World::snapshots`] and [`World::sensed`] report.

pub mod contacts;
pub mod delay;
pub mod gps;
pub mod mission;
pub mod neighbours;
pub mod obstacles;
pub mod point_mass;
pub mod preset;
pub mod quadrotor;
pub mod sensing;
pub mod site;
pub mod world;

pub use preset::{FlawPreset, PresetName};
pub use quadrotor::{QuadrotorFleet, QuadrotorParams};
pub use site::{Site, SiteBox, Target, TargetKind};
pub use world::{RobotSnapshot, World, WorldConfig, WorldError};
