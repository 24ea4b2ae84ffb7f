//! `command`: the desired velocity of every robot for tick k.

use iceoryx2::prelude::ZeroCopySend;

use super::message;
use crate::limits::MAX_ROBOTS;
use crate::validate::{count, finite3, Validate, ValidationError};
use crate::{describe, Header};

/// `command`: published by flocking in answer to `state` k.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("mpl::Command")]
#[repr(C)]
pub struct Command {
    /// Common header; `tick` is the k of the state it answers.
    pub header: Header,
    /// Robots commanded (`v_desired[..n_robots]`).
    pub n_robots: u32,
    /// Explicit padding, always 0.
    pub reserved: u32,
    /// Desired velocity v_d_i per robot, m/s (spec/flocking.md section 3).
    pub v_desired: [[f64; 3]; MAX_ROBOTS],
}

describe!(Command as "mpl::Command" { header, n_robots, reserved, v_desired[n_robots] });
message!(Command);

impl Command {
    /// The desired velocities in use.
    pub fn active(&self) -> &[[f64; 3]] {
        &self.v_desired[..(self.n_robots as usize).min(MAX_ROBOTS)]
    }
}

impl Validate for Command {
    fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate()?;
        count("Command", "n_robots", self.n_robots, MAX_ROBOTS)?;
        finite3("Command", "v_desired", self.active())
    }
}
