//! The earthquake site: domain bounds, convex obstacle pieces (collapsed buildings and merged
//! rubble, boxes with yaw), the start area and the search targets (victims, fire spots).
//!
//! A site is saved as the scene JSON of the IRIS peer (`dimension`, `domain`, `boxes`, `seed`,
//! `options`) with two extra keys, `start` and `targets` ([`file`]); [`generate`] builds one
//! from a seed and [`reach`] checks that the start area and every target can be reached.

pub mod file;
pub mod footprint;
pub mod generate;
pub mod reach;

use serde::{Deserialize, Serialize};
use thiserror::Error;

pub use file::SceneError;
pub use generate::generate;

/// Most obstacle pieces a site may hold (the `scene` message carries at most this many).
pub const MAX_BOXES: usize = 1024;
/// Most targets a site may hold (the `scene` message carries at most this many).
pub const MAX_TARGETS: usize = 64;
/// Widest a site may be along x and along y, m: the reachability grid has a cell per square
/// metre (4000 m x 4000 m: 16 million cells, 32 MB), the default site is 400 m.
pub const MAX_EXTENT_XY: f64 = 4000.0;
/// Highest a site may be (upper z - lower z), m.
pub const MAX_EXTENT_Z: f64 = 1000.0;
/// Largest magnitude of a domain coordinate, m (f64 keeps sub-millimetre steps up to it).
pub const MAX_COORDINATE: f64 = 1.0e6;

/// Axis-aligned bounds of the site, m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Domain {
    /// Lower corner `[x, y, z]`.
    pub lower: [f64; 3],
    /// Upper corner `[x, y, z]`.
    pub upper: [f64; 3],
}

impl Domain {
    /// True when `p` lies within the bounds (boundary included).
    pub fn contains(&self, p: [f64; 3]) -> bool {
        (0..3).all(|k| p[k] >= self.lower[k] && p[k] <= self.upper[k])
    }

    /// True when the horizontal position of `p` lies within the bounds.
    pub fn contains_xy(&self, p: [f64; 2]) -> bool {
        (0..2).all(|k| p[k] >= self.lower[k] && p[k] <= self.upper[k])
    }
}

/// One convex obstacle piece: {center + R_z(yaw) diag(half_extents) w : w in [-1, 1]^3}.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SiteBox {
    /// Centre, m (a piece standing on the ground has `center[2] == half_extents[2]`).
    pub center: [f64; 3],
    /// Half extents along the local axes, m (> 0).
    pub half_extents: [f64; 3],
    /// Rotation about +z, rad, counter-clockwise.
    #[serde(default)]
    pub yaw: f64,
}

impl SiteBox {
    /// Height of the top face above z = 0, m.
    pub fn top(&self) -> f64 {
        self.center[2] + self.half_extents[2]
    }

    /// The footprint rectangle in the ground plane.
    pub fn footprint(&self) -> footprint::Rect {
        footprint::Rect {
            center: [self.center[0], self.center[1]],
            half: [self.half_extents[0], self.half_extents[1]],
            yaw: self.yaw,
        }
    }
}

/// Kind of a search target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TargetKind {
    /// A victim to find.
    Victim,
    /// A fire or smoke spot.
    Fire,
}

/// A search target.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Target {
    /// Position, m.
    pub pos: [f64; 3],
    /// Victim or fire.
    pub kind: TargetKind,
}

/// The start area: an axis-aligned square of free ground the team takes off from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StartArea {
    /// Centre of the start formation `[x, y, z]`, m (z: the formation's altitude).
    pub center: [f64; 3],
    /// Half extents of the free square `[x, y]`, m (> 0).
    pub half_extents: [f64; 2],
}

impl StartArea {
    /// The free square as a footprint rectangle.
    pub fn footprint(&self) -> footprint::Rect {
        footprint::Rect {
            center: [self.center[0], self.center[1]],
            half: self.half_extents,
            yaw: 0.0,
        }
    }
}

/// Drake's `IrisOptions` as the IRIS peer reads them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct IrisOptions {
    /// Stop when the ellipsoid volume grows by at most this fraction.
    #[serde(default = "default_relative")]
    pub relative_termination_threshold: f64,
    /// Stop when the ellipsoid volume grows by at most this much, m^3.
    #[serde(default)]
    pub termination_threshold: f64,
    /// Most IRIS passes.
    #[serde(default = "default_iterations")]
    pub iteration_limit: u32,
}

fn default_relative() -> f64 {
    0.02
}
fn default_iterations() -> u32 {
    100
}

impl Default for IrisOptions {
    fn default() -> Self {
        Self {
            relative_termination_threshold: default_relative(),
            termination_threshold: 0.0,
            iteration_limit: default_iterations(),
        }
    }
}

/// A whole site.
#[derive(Debug, Clone, PartialEq)]
pub struct Site {
    /// Bounds of the site.
    pub domain: Domain,
    /// Obstacle pieces.
    pub boxes: Vec<SiteBox>,
    /// Where the team starts.
    pub start: StartArea,
    /// Victims and fire spots.
    pub targets: Vec<Target>,
    /// The IRIS seed point (free space; the generator puts it at the start formation).
    pub seed: [f64; 3],
    /// IRIS options for the peer.
    pub options: IrisOptions,
}

/// A site that breaks a rule: the field (a JSON path such as `boxes[3].half_extents[1]`) and
/// what is wrong with it, with the allowed values.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{field}: {problem}")]
pub struct SiteError {
    /// JSON path of the offending value.
    pub field: String,
    /// What is wrong and what is allowed.
    pub problem: String,
}

fn bad(field: impl Into<String>, problem: impl Into<String>) -> SiteError {
    SiteError {
        field: field.into(),
        problem: problem.into(),
    }
}

fn finite(field: &str, v: &[f64]) -> Result<(), SiteError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(i) => Err(bad(format!("{field}[{i}]"), "not a finite number")),
        None => Ok(()),
    }
}

impl Site {
    /// An obstacle-free site of `size` m square with the start area at `start` (open terrain,
    /// no targets).
    pub fn open(size: f64, start: [f64; 3]) -> Self {
        Self {
            domain: Domain {
                lower: [0.0, 0.0, 0.0],
                upper: [size, size, 50.0],
            },
            boxes: Vec::new(),
            start: StartArea {
                center: start,
                half_extents: [10.0, 10.0],
            },
            targets: Vec::new(),
            seed: start,
            options: IrisOptions::default(),
        }
    }

    /// Checks every rule a usable site obeys: finite numbers, positive extents, the start
    /// area, the IRIS seed and the targets inside the domain and outside every obstacle.
    pub fn validate(&self) -> Result<(), SiteError> {
        let d = &self.domain;
        finite("domain.lower", &d.lower)?;
        finite("domain.upper", &d.upper)?;
        for (name, v) in [("lower", d.lower), ("upper", d.upper)] {
            if let Some(k) = v.iter().position(|x| x.abs() > MAX_COORDINATE) {
                return Err(bad(
                    format!("domain.{name}[{k}]"),
                    format!(
                        "{} is not allowed; allowed: -{MAX_COORDINATE}..={MAX_COORDINATE} m",
                        v[k]
                    ),
                ));
            }
        }
        for k in 0..3 {
            if d.upper[k] <= d.lower[k] {
                return Err(bad(
                    format!("domain.upper[{k}]"),
                    format!(
                        "{} is not above domain.lower[{k}] = {}; allowed: upper > lower on every axis",
                        d.upper[k], d.lower[k]
                    ),
                ));
            }
        }
        for k in 0..3 {
            let (extent, max) = (
                d.upper[k] - d.lower[k],
                [MAX_EXTENT_XY, MAX_EXTENT_XY, MAX_EXTENT_Z][k],
            );
            if extent > max {
                return Err(bad(
                    format!("domain.upper[{k}]"),
                    format!(
                        "{} makes the site {extent} m {} (domain.lower[{k}] = {}); allowed: at most {max} m",
                        d.upper[k],
                        if k == 2 { "high" } else { "wide" },
                        d.lower[k]
                    ),
                ));
            }
        }
        if self.boxes.len() > MAX_BOXES {
            return Err(bad(
                "boxes",
                format!("{} boxes; allowed at most {MAX_BOXES}", self.boxes.len()),
            ));
        }
        for (i, b) in self.boxes.iter().enumerate() {
            finite(&format!("boxes[{i}].center"), &b.center)?;
            finite(&format!("boxes[{i}].half_extents"), &b.half_extents)?;
            finite(&format!("boxes[{i}].yaw"), &[b.yaw])?;
            if let Some(k) = b.half_extents.iter().position(|h| *h <= 0.0) {
                return Err(bad(
                    format!("boxes[{i}].half_extents[{k}]"),
                    format!(
                        "{} is not allowed; every half extent must be > 0",
                        b.half_extents[k]
                    ),
                ));
            }
            if !d.contains_xy([b.center[0], b.center[1]]) {
                return Err(bad(
                    format!("boxes[{i}].center"),
                    format!(
                        "{:?} lies outside the domain; allowed: inside domain.lower..domain.upper",
                        b.center
                    ),
                ));
            }
        }
        let s = &self.start;
        finite("start.center", &s.center)?;
        finite("start.half_extents", &s.half_extents)?;
        if let Some(k) = s.half_extents.iter().position(|h| *h <= 0.0) {
            return Err(bad(
                format!("start.half_extents[{k}]"),
                format!("{} is not allowed; must be > 0", s.half_extents[k]),
            ));
        }
        if !d.contains(s.center) {
            return Err(bad(
                "start.center",
                format!(
                    "{:?} lies outside the domain; allowed: inside domain.lower..domain.upper",
                    s.center
                ),
            ));
        }
        let area = s.footprint();
        if let Some(i) = self
            .boxes
            .iter()
            .position(|b| b.footprint().overlaps(&area))
        {
            return Err(bad(
                "start",
                format!("the start area overlaps building boxes[{i}]; allowed: free ground only"),
            ));
        }
        finite("seed", &self.seed)?;
        if !d.contains(self.seed) {
            return Err(bad(
                "seed",
                format!("{:?} lies outside the domain", self.seed),
            ));
        }
        if let Some(i) = self.boxes.iter().position(|b| inside_box(b, self.seed)) {
            return Err(bad(
                "seed",
                format!(
                    "{:?} lies inside boxes[{i}]; allowed: free space",
                    self.seed
                ),
            ));
        }
        if self.targets.len() > MAX_TARGETS {
            return Err(bad(
                "targets",
                format!(
                    "{} targets; allowed at most {MAX_TARGETS}",
                    self.targets.len()
                ),
            ));
        }
        for (t, target) in self.targets.iter().enumerate() {
            finite(&format!("targets[{t}].pos"), &target.pos)?;
            if !d.contains(target.pos) {
                return Err(bad(
                    format!("targets[{t}].pos"),
                    format!(
                        "{:?} lies outside the domain; allowed: inside domain.lower..domain.upper",
                        target.pos
                    ),
                ));
            }
            if let Some(i) = self.boxes.iter().position(|b| inside_box(b, target.pos)) {
                return Err(bad(
                    format!("targets[{t}].pos"),
                    format!(
                        "{:?} lies inside boxes[{i}]; allowed: free space",
                        target.pos
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// The target positions in nearest-first order from `from` (horizontal distance; ties: the
/// first in `targets`), a simple tour until the planner orders them.
pub fn nearest_first(targets: &[Target], from: [f64; 3]) -> Vec<[f64; 3]> {
    let mut left: Vec<[f64; 3]> = targets.iter().map(|t| t.pos).collect();
    let mut at = from;
    let mut tour = Vec::with_capacity(left.len());
    while !left.is_empty() {
        let (i, _) = left
            .iter()
            .enumerate()
            .map(|(i, p)| (i, (p[0] - at[0]).hypot(p[1] - at[1])))
            .fold((0, f64::INFINITY), |b, c| if c.1 < b.1 { c } else { b });
        at = left.remove(i);
        tour.push(at);
    }
    tour
}

/// True when `p` lies inside (or on) box `b`.
pub fn inside_box(b: &SiteBox, p: [f64; 3]) -> bool {
    (p[2] - b.center[2]).abs() <= b.half_extents[2] && b.footprint().contains([p[0], p[1]])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn site() -> Site {
        let mut s = Site::open(100.0, [20.0, 20.0, 10.0]);
        s.boxes.push(SiteBox {
            center: [60.0, 60.0, 5.0],
            half_extents: [5.0, 5.0, 5.0],
            yaw: 0.3,
        });
        s.targets.push(Target {
            pos: [80.0, 80.0, 0.0],
            kind: TargetKind::Victim,
        });
        s
    }

    #[test]
    fn a_good_site_passes_and_each_rule_names_its_field() {
        site().validate().unwrap();
        let mut s = site();
        s.boxes[0].half_extents[1] = -1.0;
        assert_eq!(s.validate().unwrap_err().field, "boxes[0].half_extents[1]");
        let mut s = site();
        s.start.center = [60.0, 60.0, 10.0];
        assert_eq!(s.validate().unwrap_err().field, "start");
        let mut s = site();
        s.targets[0].pos = [150.0, 0.0, 0.0];
        assert_eq!(s.validate().unwrap_err().field, "targets[0].pos");
        let mut s = site();
        s.targets[0].pos = [60.0, 60.0, 1.0];
        assert!(s
            .validate()
            .unwrap_err()
            .problem
            .contains("inside boxes[0]"));
        let mut s = site();
        s.domain.upper[2] = -1.0;
        assert_eq!(s.validate().unwrap_err().field, "domain.upper[2]");
    }
}
