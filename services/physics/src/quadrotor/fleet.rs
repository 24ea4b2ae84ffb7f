//! [`QuadrotorFleet`]: N rigid-body quadrotors, each with its own geometric controller,
//! advanced one control tick at a time with the desired velocity held (zero-order hold),
//! sub-stepped by RK4 at the physics rate; ground contact at z = 0.

use nalgebra::{UnitQuaternion, Vector3, Vector4};

use super::airframe::Airframe;
use super::controller::GeometricController;
use super::params::{QuadrotorError, QuadrotorParams};
use super::rigid_body::{self, RigidBodyState};
use crate::point_mass::PointMass;

/// One vehicle of the fleet.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Vehicle {
    /// Rigid-body state.
    pub state: RigidBodyState,
    /// Rotor speed commands held since the last control step, rad/s.
    pub rotor_cmd: Vector4<f64>,
    /// Mean acceleration over the last physics step (contact included), m/s².
    pub acc: Vector3<f64>,
    /// On or touched the ground (z = 0) during the last tick.
    pub ground_contact: bool,
}

/// What drives the vehicles during a tick.
#[derive(Clone, Copy)]
enum Drive<'a> {
    /// Desired velocities v_d through the controller, which sees the velocity plus the
    /// given measurement errors (none: the true velocity).
    Velocity(&'a [[f64; 3]], &'a [[f64; 3]]),
    /// Rotor speed commands Ω_cmd directly (open loop).
    Rotors(&'a [[f64; 4]]),
}

/// A team of quadrotors sharing one airframe and controller.
#[derive(Debug, Clone)]
pub struct QuadrotorFleet {
    airframe: Airframe,
    controller: GeometricController,
    vehicles: Vec<Vehicle>,
    wind: Vector3<f64>,
    h: f64,
    control_every: u64,
    steps: u64,
    ground_events: u64,
}

impl QuadrotorFleet {
    /// Vehicles level and at rest at `starts`, rotors at hover speed (a start at z = 0 rests
    /// on the ground), after checking `params`.
    pub fn new(starts: &[[f64; 3]], params: &QuadrotorParams) -> Result<Self, QuadrotorError> {
        let airframe = Airframe::new(params)?;
        let hover = params.hover_speed();
        let vehicles = starts
            .iter()
            .map(|p| {
                let mut pos = Vector3::from(*p);
                pos.z = pos.z.max(0.0);
                Vehicle {
                    state: RigidBodyState::at_rest(pos, hover),
                    rotor_cmd: Vector4::repeat(hover),
                    acc: Vector3::zeros(),
                    ground_contact: pos.z <= 0.0,
                }
            })
            .collect();
        Ok(Self {
            airframe,
            controller: GeometricController::new(params.controller),
            vehicles,
            wind: Vector3::zeros(),
            h: params.step_s(),
            control_every: u64::from(params.physics_hz / params.control_hz),
            steps: 0,
            ground_events: 0,
        })
    }

    /// Vehicles resumed from known states (a restarted physics process), each holding its
    /// current rotor speeds as the command until the first control step.
    pub fn from_states(
        states: &[RigidBodyState],
        params: &QuadrotorParams,
    ) -> Result<Self, QuadrotorError> {
        let mut fleet = Self::new(&[], params)?;
        fleet.vehicles = states
            .iter()
            .map(|s| Vehicle {
                state: *s,
                rotor_cmd: s.rotors,
                acc: Vector3::zeros(),
                ground_contact: s.pos.z <= 0.0,
            })
            .collect();
        Ok(fleet)
    }

    /// Stops every rotor (Ω = 0, command 0): the fleet falls unless commanded again.
    pub fn stop_rotors(&mut self) {
        for v in &mut self.vehicles {
            v.state.rotors = Vector4::zeros();
            v.rotor_cmd = Vector4::zeros();
        }
    }

    /// Sets a constant wind w (world frame, m/s).
    pub fn set_wind(&mut self, wind: [f64; 3]) {
        self.wind = Vector3::from(wind);
    }

    /// Physics steps in a tick of `tick_s` (rounded, at least 1; the caller validates
    /// `tick_s`, as the World does).
    pub fn substeps(&self, tick_s: f64) -> usize {
        ((tick_s / self.h).round() as usize).max(1)
    }

    /// Advances one control tick of `tick_s` with desired velocities `v_desired` (m/s, world
    /// frame) held; a vehicle without an entry (or with a non-finite one) is told v_d = 0.
    pub fn advance(&mut self, v_desired: &[[f64; 3]], tick_s: f64) {
        self.run(Drive::Velocity(v_desired, &[]), tick_s);
    }

    /// As [`Self::advance`], with the controller fed the measured velocity v + `vel_error`
    /// (the GPS velocity error of each vehicle, held over the tick; missing entries: 0), as
    /// the point mass's v̂ = v + gps_v.
    pub fn advance_measured(
        &mut self,
        v_desired: &[[f64; 3]],
        vel_error: &[[f64; 3]],
        tick_s: f64,
    ) {
        self.run(Drive::Velocity(v_desired, vel_error), tick_s);
    }

    /// Advances one tick with rotor speed commands Ω_cmd (rad/s) held, bypassing the
    /// controller; a vehicle without an entry gets 0 (rotors off: it falls).
    pub fn advance_open_loop(&mut self, rotor_cmd: &[[f64; 4]], tick_s: f64) {
        self.run(Drive::Rotors(rotor_cmd), tick_s);
    }

    fn run(&mut self, drive: Drive<'_>, tick_s: f64) {
        let n = self.substeps(tick_s);
        let (af, ctl, wind, h) = (&self.airframe, &self.controller, self.wind, self.h);
        for (i, v) in self.vehicles.iter_mut().enumerate() {
            let was_down = v.ground_contact && v.state.pos.z <= 0.0;
            v.ground_contact = false;
            // A missing or non-finite entry reads as zero.
            let at = |cmds: &[[f64; 3]]| match cmds.get(i) {
                Some(c) if c.iter().all(|x| x.is_finite()) => Vector3::from(*c),
                _ => Vector3::zeros(),
            };
            let (controlled, v_d, err) = match drive {
                Drive::Velocity(cmds, errors) => (true, at(cmds), at(errors)),
                Drive::Rotors(cmds) => {
                    let c = cmds.get(i).copied().unwrap_or([0.0; 4]);
                    v.rotor_cmd = Vector4::from(c).map(|w| {
                        if w.is_finite() {
                            af.rotors.clip(w)
                        } else {
                            af.rotors.omega_min
                        }
                    });
                    (false, Vector3::zeros(), Vector3::zeros())
                }
            };
            for k in 0..n as u64 {
                if controlled && (self.steps + k).is_multiple_of(self.control_every) {
                    let mut seen = v.state;
                    seen.vel += err;
                    v.rotor_cmd = ctl.control(&seen, &v_d, af).rotor_cmd;
                }
                let before = v.state.vel;
                let mut next = rigid_body::step(&v.state, h, af, &v.rotor_cmd, &wind);
                if next.pos.z <= 0.0 {
                    next.pos.z = 0.0;
                    next.vel.z = next.vel.z.max(0.0);
                    v.ground_contact = true;
                }
                v.acc = (next.vel - before) / h;
                v.state = next;
            }
            if v.ground_contact && !was_down {
                self.ground_events += 1;
            }
        }
        self.steps += n as u64;
    }

    /// Number of vehicles.
    pub fn len(&self) -> usize {
        self.vehicles.len()
    }

    /// True when the fleet has no vehicle.
    pub fn is_empty(&self) -> bool {
        self.vehicles.is_empty()
    }

    /// The vehicles (state, held rotor commands, last acceleration, contact flag).
    pub fn vehicles(&self) -> &[Vehicle] {
        &self.vehicles
    }

    /// The airframe every vehicle shares.
    pub fn airframe(&self) -> &Airframe {
        &self.airframe
    }

    /// Physics steps taken so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Positions p, m.
    pub fn positions(&self) -> impl ExactSizeIterator<Item = [f64; 3]> + '_ {
        self.vehicles.iter().map(|v| v.state.pos.into())
    }

    /// Velocities v, m/s.
    pub fn velocities(&self) -> impl ExactSizeIterator<Item = [f64; 3]> + '_ {
        self.vehicles.iter().map(|v| v.state.vel.into())
    }

    /// Accelerations over the last physics step, m/s² (free fall reads (0, 0, −g)).
    pub fn accelerations(&self) -> impl ExactSizeIterator<Item = [f64; 3]> + '_ {
        self.vehicles.iter().map(|v| v.acc.into())
    }

    /// Attitudes q (body to world).
    pub fn attitudes(&self) -> impl ExactSizeIterator<Item = UnitQuaternion<f64>> + '_ {
        self.vehicles.iter().map(|v| v.state.attitude())
    }

    /// Ground-contact flags of the last tick.
    pub fn ground_contacts(&self) -> impl ExactSizeIterator<Item = bool> + '_ {
        self.vehicles.iter().map(|v| v.ground_contact)
    }

    /// Each vehicle's kinematic state as a [`PointMass`] (position, velocity, last
    /// acceleration), for the World's sensing and contact code.
    pub fn point_masses(&self) -> impl ExactSizeIterator<Item = PointMass> + '_ {
        self.vehicles.iter().map(|v| PointMass {
            pos: v.state.pos,
            vel: v.state.vel,
            acc: v.acc,
        })
    }

    /// Ground-contact events so far (a vehicle reaching the ground from the air).
    pub fn ground_events(&self) -> u64 {
        self.ground_events
    }
}
