//! The physics library: the point-mass agent model with realistic flaws
//! (spec/flocking.md section 4) and the behaviour sensing the oracle and learner read
//! (spec/mpl.md sections 1 and 2).
//!
//! Knows nothing of iceoryx2: the physics service shell feeds it commands and publishes what
//! [`World::state`] reports.

pub mod delay;
pub mod gps;
pub mod point_mass;
pub mod preset;
pub mod quadrotor;
pub mod sensing;
pub mod world;

pub use preset::{FlawPreset, PresetName};
pub use quadrotor::{QuadrotorFleet, QuadrotorParams};
pub use world::{RobotSnapshot, World, WorldConfig, WorldError};
