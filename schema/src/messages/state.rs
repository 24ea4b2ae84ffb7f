//! `state`: the physics' truth and what the robots measure, once per tick.

use iceoryx2::prelude::ZeroCopySend;

use super::message;
use crate::limits::{MAX_ROBOTS, N_BEHAVIOURS, N_FEATURES};
use crate::validate::{count, finite, finite_named, Validate, ValidationError};
use crate::{describe, Header};

/// Bits of [`RobotState::flags`].
pub mod robot_flags {
    /// Within the collision distance of another robot this tick.
    pub const ROBOT_CONTACT: u32 = 1 << 0;
    /// Touching a building this tick.
    pub const OBSTACLE_CONTACT: u32 = 1 << 1;
    /// Touching the ground this tick.
    pub const GROUND_CONTACT: u32 = 1 << 2;
    /// Outside the site boundary.
    pub const OUTSIDE_SITE: u32 = 1 << 3;
    /// Every defined bit.
    pub const ALL: u32 = ROBOT_CONTACT | OBSTACLE_CONTACT | GROUND_CONTACT | OUTSIDE_SITE;
}

/// One robot: true state, its own noisy measurement, and what its neighbours see of it
/// (measured, delayed by the communication delay t_del).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("mpl::RobotState")]
#[repr(C)]
pub struct RobotState {
    /// True position p_i, m, world frame (z up).
    pub pos: [f64; 3],
    /// True velocity v_i, m/s.
    pub vel: [f64; 3],
    /// Position as measured by the robot itself (GPS error included), m.
    pub meas_pos: [f64; 3],
    /// Velocity as measured by the robot itself, m/s.
    pub meas_vel: [f64; 3],
    /// Measured position as received by neighbours, t_del old, m.
    pub shared_pos: [f64; 3],
    /// Measured velocity as received by neighbours, t_del old, m/s.
    pub shared_vel: [f64; 3],
    /// Contact flags, see [`robot_flags`].
    pub flags: u32,
    /// Explicit padding, always 0.
    pub reserved: u32,
}

describe!(RobotState as "mpl::RobotState" { pos, vel, meas_pos, meas_vel, shared_pos, shared_vel, flags, reserved });

/// `state`: published by physics every tick k.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("mpl::State")]
#[repr(C)]
pub struct State {
    /// Common header; `tick` is k.
    pub header: Header,
    /// Simulated time t = k * tick period, s.
    pub sim_time: f64,
    /// Robots in use (`robots[..n_robots]`).
    pub n_robots: u32,
    /// Collision events (a pair or robot entering contact) so far in the run.
    pub collision_events: u32,
    /// Mission targets visited so far: bit j is the scene's target j (the planner routes to
    /// the others).
    pub targets_visited: u64,
    /// The robots; only the first `n_robots` are meaningful.
    pub robots: [RobotState; MAX_ROBOTS],
    /// Measured behaviour R, normalised to [0, 1] (spec/mpl.md section 1).
    pub behaviour: [f64; N_BEHAVIOURS],
    /// Feature vector I (spec/mpl.md section 2), each entry in [-1, 1].
    pub features: [f64; N_FEATURES],
}

describe!(State as "mpl::State" { header, sim_time, n_robots, collision_events, targets_visited, robots[n_robots], behaviour, features });
message!(State);

impl State {
    /// The robots in use.
    pub fn active(&self) -> &[RobotState] {
        &self.robots[..(self.n_robots as usize).min(MAX_ROBOTS)]
    }
}

impl Validate for State {
    fn validate(&self) -> Result<(), ValidationError> {
        const M: &str = "State";
        self.header.validate()?;
        count(M, "n_robots", self.n_robots, MAX_ROBOTS)?;
        finite(M, "sim_time", &[self.sim_time])?;
        for (i, r) in self.active().iter().enumerate() {
            let vectors = [
                ("pos", &r.pos),
                ("vel", &r.vel),
                ("meas_pos", &r.meas_pos),
                ("meas_vel", &r.meas_vel),
                ("shared_pos", &r.shared_pos),
                ("shared_vel", &r.shared_vel),
            ];
            for (name, v) in vectors {
                finite_named(M, || format!("robots[{i}].{name}"), v)?;
            }
            if r.flags & !robot_flags::ALL != 0 {
                return Err(ValidationError::new(
                    M,
                    format!("robots[{i}].flags"),
                    format!("unknown bits {:#x}", r.flags),
                ));
            }
        }
        finite(M, "behaviour", &self.behaviour)?;
        finite(M, "features", &self.features)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_nan_is_refused_naming_the_robot_the_vector_and_the_component() {
        let mut st = crate::zeroed_box::<State>();
        st.n_robots = 3;
        st.header.source = crate::SourceId::Physics as u32;
        assert_eq!(st.validate(), Ok(()));
        st.robots[2].meas_vel[1] = f64::NAN;
        let e = st.validate().unwrap_err();
        assert_eq!(
            (e.message, e.field.as_str()),
            ("State", "robots[2].meas_vel[1]")
        );
        st.robots[2].meas_vel[1] = 0.0;
        st.robots[1].pos[0] = f64::INFINITY;
        assert_eq!(st.validate().unwrap_err().field, "robots[1].pos[0]");
        // Robots past n_robots are not in use and not checked.
        st.robots[1].pos[0] = 0.0;
        st.robots[3].vel[2] = f64::NAN;
        assert_eq!(st.validate(), Ok(()));
    }
}
