//! Optional rigid-body quadrotor model ("real-gravity" physics, spec/flocking.md section 5):
//! quaternion attitude, four rotors with first-order motor lag, thrust and drag, ground
//! contact, an SE(3) geometric controller tracking the desired velocity, fixed-step RK4 at
//! 500–1000 Hz with no heap allocation per step.
//!
//! The World drives a [`QuadrotorFleet`] like its point masses:
//!
//! ```
//! use mpl_physics::quadrotor::{QuadrotorFleet, QuadrotorParams};
//! let params = QuadrotorParams::default(); // from `[physics.quadrotor]`, then validated
//! let starts = [[0.0, 0.0, 10.0], [3.0, 0.0, 10.0]];
//! let mut fleet = QuadrotorFleet::new(&starts, &params).unwrap(); // hovering at the starts
//! let (v_d, gps_vel_error) = ([[1.0, 0.0, 0.0]; 2], [[0.0; 3]; 2]);
//! for _ in 0..20 {
//!     // One control tick (0.05 s = 50 RK4 steps at 1 kHz), v_d held.
//!     fleet.advance_measured(&v_d, &gps_vel_error, 0.05);
//! }
//! let robots: Vec<_> = fleet.point_masses().collect(); // pos, vel, acc for sensing
//! let on_ground: Vec<bool> = fleet.ground_contacts().collect();
//! assert!(robots[0].vel.x > 0.9 && !on_ground[0]);
//! ```
//!
//! Measured step response with the default parameters ([`QuadrotorParams::default`]): a
//! 1 m/s step in desired horizontal velocity from hover reaches 63 % at
//! [`STEP_RESPONSE_T63_XY`]; a vertical step at [`STEP_RESPONSE_T63_Z`] (test
//! `velocity_step_settles_with_the_documented_time_constant` checks both).

pub mod airframe;
pub mod controller;
pub mod fleet;
pub mod params;
pub mod rigid_body;
pub mod rk4;
pub mod rotor;

pub use airframe::Airframe;
pub use controller::GeometricController;
pub use fleet::{QuadrotorFleet, Vehicle};
pub use params::{ControllerGains, QuadrotorError, QuadrotorParams, GRAVITY};
pub use rigid_body::RigidBodyState;

/// Measured 63 % rise time of the horizontal velocity after a 1 m/s step in v_d, s
/// (default parameters; the velocity loop alone would give 1/K_v = 0.25 s).
pub const STEP_RESPONSE_T63_XY: f64 = 0.273;

/// Measured 63 % rise time of the vertical velocity after a 1 m/s step in v_d, s.
pub const STEP_RESPONSE_T63_Z: f64 = 0.254;
