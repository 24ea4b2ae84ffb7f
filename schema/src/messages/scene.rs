//! `scene`: the site, published once by physics (with history, so late joiners get it).

use iceoryx2::prelude::ZeroCopySend;

use super::message;
use crate::limits::{MAX_OBSTACLES, MAX_TARGETS};
use crate::validate::{code, count, finite, Validate, ValidationError};
use crate::{describe, Header};

/// Shape codes of [`Obstacle::shape`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum ObstacleShape {
    /// Box with yaw: `half_extents` along its local axes.
    Box = 1,
    /// Vertical cylinder: radius `half_extents[0]`, half height `half_extents[2]`.
    Cylinder = 2,
}

/// Kind codes of [`Target::kind`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum TargetKind {
    /// A victim to find.
    Victim = 1,
    /// A fire or smoke spot.
    Fire = 2,
}

/// One convex obstacle piece (a collapsed building or merged rubble).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("mpl::Obstacle")]
#[repr(C)]
pub struct Obstacle {
    /// Centre of the piece, m.
    pub center: [f64; 3],
    /// Half extents along the local x, y, z axes, m (> 0).
    pub half_extents: [f64; 3],
    /// Rotation about z, rad.
    pub yaw: f64,
    /// An [`ObstacleShape`] code.
    pub shape: u32,
    /// Explicit padding, always 0.
    pub reserved: u32,
}

describe!(Obstacle as "mpl::Obstacle" { center, half_extents, yaw, shape, reserved });

/// A search target.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("mpl::Target")]
#[repr(C)]
pub struct Target {
    /// Position, m.
    pub pos: [f64; 3],
    /// A [`TargetKind`] code.
    pub kind: u32,
    /// Explicit padding, always 0.
    pub reserved: u32,
}

describe!(Target as "mpl::Target" { pos, kind, reserved });

/// `scene`: the site the mission flies over.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("mpl::Scene")]
#[repr(C)]
pub struct Scene {
    /// Common header.
    pub header: Header,
    /// Site bounds `[x_min, y_min, x_max, y_max]`, m.
    pub bounds: [f64; 4],
    /// Centre of the start area, m.
    pub start: [f64; 3],
    /// Obstacles in use (`obstacles[..n_obstacles]`).
    pub n_obstacles: u32,
    /// Targets in use (`targets[..n_targets]`).
    pub n_targets: u32,
    /// Obstacle pieces.
    pub obstacles: [Obstacle; MAX_OBSTACLES],
    /// Search targets.
    pub targets: [Target; MAX_TARGETS],
}

describe!(Scene as "mpl::Scene" { header, bounds, start, n_obstacles, n_targets, obstacles[n_obstacles],
    targets[n_targets] });
message!(Scene);

impl Validate for Scene {
    fn validate(&self) -> Result<(), ValidationError> {
        const M: &str = "Scene";
        self.header.validate()?;
        finite(M, "bounds", &self.bounds)?;
        finite(M, "start", &self.start)?;
        count(M, "n_obstacles", self.n_obstacles, MAX_OBSTACLES)?;
        count(M, "n_targets", self.n_targets, MAX_TARGETS)?;
        let shapes = [
            (ObstacleShape::Box as u32, "box"),
            (ObstacleShape::Cylinder as u32, "cylinder"),
        ];
        for (i, o) in self.obstacles[..self.n_obstacles as usize]
            .iter()
            .enumerate()
        {
            finite(M, &format!("obstacles[{i}].center"), &o.center)?;
            finite(M, &format!("obstacles[{i}].half_extents"), &o.half_extents)?;
            finite(M, &format!("obstacles[{i}].yaw"), &[o.yaw])?;
            if o.half_extents.iter().any(|h| *h <= 0.0) {
                return Err(ValidationError::new(
                    M,
                    format!("obstacles[{i}].half_extents"),
                    "every half extent must be > 0",
                ));
            }
            code(M, &format!("obstacles[{i}].shape"), o.shape, &shapes)?;
        }
        let kinds = [
            (TargetKind::Victim as u32, "victim"),
            (TargetKind::Fire as u32, "fire"),
        ];
        for (i, t) in self.targets[..self.n_targets as usize].iter().enumerate() {
            finite(M, &format!("targets[{i}].pos"), &t.pos)?;
            code(M, &format!("targets[{i}].kind"), t.kind, &kinds)?;
        }
        Ok(())
    }
}
