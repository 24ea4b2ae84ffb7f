//! `plan`: A* waypoints, per-segment speed limits and the IRIS free region.

use iceoryx2::prelude::ZeroCopySend;

use super::message;
use crate::limits::{MAX_FACES, MAX_WAYPOINTS};
use crate::validate::{count, finite, finite3, Validate, ValidationError};
use crate::{describe, Header};

/// `plan`: published by the planner; computed from state k, valid from tick `valid_from`.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("mpl::Plan")]
#[repr(C)]
pub struct Plan {
    /// Common header; `tick` is the k of the state it was computed from.
    pub header: Header,
    /// First tick at which flocking may use this plan (k + L).
    pub valid_from: u64,
    /// Waypoints in use.
    pub n_waypoints: u32,
    /// Faces of the IRIS region in use.
    pub n_faces: u32,
    /// Waypoints w, m.
    pub waypoints: [[f64; 3]; MAX_WAYPOINTS],
    /// Speed limit of the segment ending at each waypoint, m/s (0 = none).
    pub speed_limit: [f64; MAX_WAYPOINTS],
    /// Face normals of the region {x : A x <= b}.
    pub region_a: [[f64; 3]; MAX_FACES],
    /// Face offsets of the region.
    pub region_b: [f64; MAX_FACES],
    /// Centre d of the inscribed ellipsoid {C u + d : |u| <= 1}, m.
    pub ellipsoid_center: [f64; 3],
    /// Matrix C of the inscribed ellipsoid, row-major.
    pub ellipsoid_c: [[f64; 3]; 3],
    /// Largest inner distance h_in for which the formation fits the region's ellipsoid, m
    /// (0 = no region, no bound).
    pub max_inner: f64,
    /// Largest safety distance h_s the clearance along the path allows, m (the top of its
    /// range, 3 m, when nothing narrower lies ahead).
    pub max_safety: f64,
    /// Index of the scene target the waypoints lead to (u32::MAX: none left).
    pub target: u32,
    /// Explicit padding, always 0.
    pub reserved: u32,
}

describe!(Plan as "mpl::Plan" {
    header, valid_from, n_waypoints, n_faces, waypoints[n_waypoints], speed_limit[n_waypoints],
    region_a[n_faces], region_b[n_faces],
    ellipsoid_center, ellipsoid_c, max_inner, max_safety, target, reserved
});
message!(Plan);

impl Validate for Plan {
    fn validate(&self) -> Result<(), ValidationError> {
        const M: &str = "Plan";
        self.header.validate()?;
        count(M, "n_waypoints", self.n_waypoints, MAX_WAYPOINTS)?;
        count(M, "n_faces", self.n_faces, MAX_FACES)?;
        let w = self.n_waypoints as usize;
        let f = self.n_faces as usize;
        finite3(M, "waypoints", &self.waypoints[..w])?;
        finite(M, "speed_limit", &self.speed_limit[..w])?;
        finite3(M, "region_a", &self.region_a[..f])?;
        finite(M, "region_b", &self.region_b[..f])?;
        finite(M, "ellipsoid_center", &self.ellipsoid_center)?;
        finite3(M, "ellipsoid_c", &self.ellipsoid_c)?;
        finite(M, "max_inner", &[self.max_inner])?;
        finite(M, "max_safety", &[self.max_safety])
    }
}
