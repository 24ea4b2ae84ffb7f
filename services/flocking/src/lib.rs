//! The flocking library: the desired-velocity law of spec/flocking.md section 3, driven by the
//! human preference H.
//!
//! This first version implements the goal term (3.1, without obstacle sliding) and the
//! short-range repulsion (3.2) with the cap (3.7); the remaining terms land with the
//! flocking issue. Every term is a pure function, unit-tested on its own.

pub mod braking_curve;
pub mod cap;
pub mod goal;
pub mod law;
pub mod preference;
pub mod repulsion;
pub mod route;

pub use law::{desired_velocities, Neighbour, Params};
pub use preference::HumanPreference;
pub use route::Route;
