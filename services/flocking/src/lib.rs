//! The flocking library: the desired-velocity law of spec/flocking.md section 3 driven by the
//! human preference H, its calibration, and the order parameters of section 6.
//!
//! One module per term (goal with obstacle sliding, repulsion, attraction, alignment, shills,
//! height keeping, cap), each a pure function unit-tested on its own; `law` sums them in the
//! order of section 3.7 and `hold` keeps v_d between control updates.

pub mod airspace;
pub mod alignment;
pub mod attraction;
pub mod braking_curve;
pub mod cap;
pub mod cluster;
pub mod goal;
pub mod grid;
pub mod height;
pub mod hold;
pub mod law;
pub mod mapping;
pub mod order;
pub mod preference;
pub mod region;
pub mod repulsion;
pub mod route;
pub mod shill;

pub use airspace::{Airspace, ConvexObstacle, PieceShape};
pub use grid::Search;
pub use hold::ZeroOrderHold;
pub use law::{desired_velocities, Goal, Kinematics, Params};
pub use mapping::{Calibration, Setpoints};
pub use order::{OrderAccumulator, OrderConfig, OrderReport};
pub use preference::HumanPreference;
pub use region::RegionWall;
pub use route::Route;
