//! The obstacles the law avoids: convex pieces (yawed boxes, vertical cylinders) and the site
//! walls, turned into shill agents by parry's closest-point queries (spec/flocking.md 3.5).

use crate::region::RegionWall;
use nalgebra::Vector3;
use parry3d_f64::math::{Pose, Vector};
use parry3d_f64::query::PointQuery;
use parry3d_f64::shape::{Cuboid, Cylinder};
use thiserror::Error;

/// Half height given to every piece for the horizontal query: the closest point is then always
/// on a side face, never on the roof (the height test is separate).
const TALL: f64 = 1.0e6;

/// Why an obstacle cannot be used.
#[derive(Debug, Error, PartialEq)]
pub enum AirspaceError {
    /// A value is not finite or not positive.
    #[error("obstacle {index}: {field} must be finite and > 0 (got {value})")]
    Obstacle {
        /// Index of the piece.
        index: usize,
        /// The offending field.
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// The bounds are not an ordered, finite rectangle.
    #[error("bounds {0:?}: need finite x_min < x_max and y_min < y_max")]
    Bounds([f64; 4]),
}

/// Shape of a convex piece.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PieceShape {
    /// Box with half extents along its local axes, rotated by `yaw` about z.
    Box,
    /// Vertical cylinder of radius `half_extents[0]`.
    Cylinder,
}

/// One convex obstacle piece as the flocking law sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConvexObstacle {
    /// Box or cylinder.
    pub shape: PieceShape,
    /// Centre, m.
    pub center: [f64; 3],
    /// Half extents along the local x, y, z axes, m.
    pub half_extents: [f64; 3],
    /// Rotation about z, rad.
    pub yaw: f64,
}

impl ConvexObstacle {
    /// A yawed box.
    pub fn cuboid(center: [f64; 3], half_extents: [f64; 3], yaw: f64) -> Self {
        Self {
            shape: PieceShape::Box,
            center,
            half_extents,
            yaw,
        }
    }

    /// Height of the roof above the ground, m.
    pub fn top(&self) -> f64 {
        self.center[2] + self.half_extents[2]
    }
}

/// A shill agent: the closest boundary point of one obstacle or wall, seen from an agent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shill {
    /// Signed horizontal distance r_is from the agent to the boundary, m (< 0 inside).
    pub distance: f64,
    /// Unit horizontal normal n_is from the obstacle toward the agent (into the arena for a
    /// wall; toward the nearest exit when inside).
    pub normal: Vector3<f64>,
}

#[derive(Debug, Clone)]
enum Query {
    Cuboid(Cuboid),
    Cylinder(Cylinder),
}

#[derive(Debug, Clone)]
struct Piece {
    obstacle: ConvexObstacle,
    query: Query,
    pose: Pose,
    /// Horizontal radius of a circle around the centre containing the footprint, m.
    reach: f64,
}

/// The airspace the flock flies in, as the law sees it (not the physics `Site`, which describes
/// the whole scene): convex pieces and optional rectangular walls `[x_min, y_min, x_max, y_max]`.
/// Pieces are kept sorted by the x of their centre so that a query only visits the window of
/// pieces that can be within range (a one-dimensional sweep).
#[derive(Debug, Clone, Default)]
pub struct Airspace {
    pieces: Vec<Piece>,
    bounds: Option<[f64; 4]>,
    max_reach: f64,
    /// Walls of the planner's region (replaced with every plan).
    region: Vec<RegionWall>,
}

impl Airspace {
    /// Open terrain without walls.
    pub fn open() -> Self {
        Self::default()
    }

    /// A site of `obstacles` inside optional walls.
    pub fn new(
        obstacles: &[ConvexObstacle],
        bounds: Option<[f64; 4]>,
    ) -> Result<Self, AirspaceError> {
        if let Some(b) = bounds {
            if !(b.iter().all(|v| v.is_finite()) && b[0] < b[2] && b[1] < b[3]) {
                return Err(AirspaceError::Bounds(b));
            }
        }
        let mut pieces = Vec::with_capacity(obstacles.len());
        for (index, o) in obstacles.iter().enumerate() {
            let bad = |field, value: f64| AirspaceError::Obstacle {
                index,
                field,
                value,
            };
            for (k, h) in o.half_extents.iter().enumerate() {
                if !(h.is_finite() && *h > 0.0) {
                    return Err(bad(
                        ["half_extents[0]", "half_extents[1]", "half_extents[2]"][k],
                        *h,
                    ));
                }
            }
            for c in o.center {
                if !c.is_finite() {
                    return Err(bad("center", c));
                }
            }
            if !o.yaw.is_finite() {
                return Err(bad("yaw", o.yaw));
            }
            let at = Vector::new(o.center[0], o.center[1], 0.0);
            let (query, pose, reach) = match o.shape {
                PieceShape::Box => (
                    Query::Cuboid(Cuboid::new(Vector::new(
                        o.half_extents[0],
                        o.half_extents[1],
                        TALL,
                    ))),
                    Pose::new(at, Vector::new(0.0, 0.0, o.yaw)),
                    o.half_extents[0].hypot(o.half_extents[1]),
                ),
                PieceShape::Cylinder => (
                    Query::Cylinder(Cylinder::new(TALL, o.half_extents[0])),
                    // parry's cylinder axis is y: stand it up.
                    Pose::new(at, Vector::new(std::f64::consts::FRAC_PI_2, 0.0, 0.0)),
                    o.half_extents[0],
                ),
            };
            pieces.push(Piece {
                obstacle: *o,
                query,
                pose,
                reach,
            });
        }
        pieces.sort_by(|a, b| a.obstacle.center[0].total_cmp(&b.obstacle.center[0]));
        let max_reach = pieces.iter().map(|p| p.reach).fold(0.0, f64::max);
        Ok(Self {
            pieces,
            bounds,
            max_reach,
            region: Vec::new(),
        })
    }

    /// The pieces whose centre x lies within `range + max_reach` of `x`.
    fn window(&self, x: f64, range: f64) -> &[Piece] {
        let (lo, hi) = (x - range - self.max_reach, x + range + self.max_reach);
        let a = self.pieces.partition_point(|p| p.obstacle.center[0] < lo);
        let b = self.pieces.partition_point(|p| p.obstacle.center[0] <= hi);
        &self.pieces[a..b.max(a)]
    }

    /// The obstacle pieces (sorted by centre x).
    pub fn obstacles(&self) -> impl Iterator<Item = &ConvexObstacle> {
        self.pieces.iter().map(|p| &p.obstacle)
    }

    /// The walls, if any.
    pub fn bounds(&self) -> Option<[f64; 4]> {
        self.bounds
    }

    /// Replaces the walls of the planner's region (none: no region).
    pub fn set_region_walls(&mut self, walls: Vec<RegionWall>) {
        self.region = walls;
    }

    /// The walls of the planner's region.
    pub fn region_walls(&self) -> &[RegionWall] {
        &self.region
    }

    /// Shills of every piece within horizontal distance `range` of `pos` and not below it by
    /// more than `above` (a piece of roof height H is ignored when z > H + above), then one per
    /// wall within `range`. Pieces come sorted by centre x, then the site walls (x_min, y_min,
    /// x_max, y_max), then the region's walls.
    pub fn shills(&self, pos: &Vector3<f64>, range: f64, above: f64, out: &mut Vec<Shill>) {
        out.clear();
        for p in self.window(pos.x, range) {
            if pos.z > p.obstacle.top() + above {
                continue;
            }
            let dc = (pos.xy() - Vector3::from(p.obstacle.center).xy()).norm();
            if dc - p.reach > range {
                continue;
            }
            if let Some(s) = p.shill(pos) {
                if s.distance <= range {
                    out.push(s);
                }
            }
        }
        if let Some(b) = self.bounds {
            let walls = [
                (pos.x - b[0], Vector3::new(1.0, 0.0, 0.0)),
                (pos.y - b[1], Vector3::new(0.0, 1.0, 0.0)),
                (b[2] - pos.x, Vector3::new(-1.0, 0.0, 0.0)),
                (b[3] - pos.y, Vector3::new(0.0, -1.0, 0.0)),
            ];
            for (distance, normal) in walls {
                if distance <= range {
                    out.push(Shill { distance, normal });
                }
            }
        }
        // The region's walls hold only a robot inside the region (one pass: a wall it is
        // beyond drops the ones pushed before).
        let start = out.len();
        for w in &self.region {
            let s = w.shill(pos);
            if s.distance < 0.0 {
                out.truncate(start);
                break;
            }
            if s.distance <= range {
                out.push(s);
            }
        }
    }

    /// Clearance c_i: the horizontal distance from `pos` to the nearest obstacle surface among
    /// pieces whose roof is above `pos` (negative inside; infinite when none).
    pub fn clearance(&self, pos: &Vector3<f64>) -> f64 {
        self.pieces
            .iter()
            .filter(|p| pos.z <= p.obstacle.top())
            .filter_map(|p| p.shill(pos).map(|s| s.distance))
            .fold(f64::INFINITY, f64::min)
    }

    /// d_out: how far `pos` is outside the walls horizontally (0 inside or without walls).
    pub fn outside(&self, pos: &Vector3<f64>) -> f64 {
        match self.bounds {
            Some(b) => {
                let dx = (b[0] - pos.x).max(pos.x - b[2]).max(0.0);
                let dy = (b[1] - pos.y).max(pos.y - b[3]).max(0.0);
                dx.hypot(dy)
            }
            None => 0.0,
        }
    }
}

impl Piece {
    fn shill(&self, pos: &Vector3<f64>) -> Option<Shill> {
        let pt = Vector::new(pos.x, pos.y, 0.0);
        let proj = match &self.query {
            Query::Cuboid(c) => c.project_point(&self.pose, pt, false),
            Query::Cylinder(c) => c.project_point(&self.pose, pt, false),
        };
        let d = Vector3::new(pt.x - proj.point.x, pt.y - proj.point.y, 0.0);
        let r = d.norm();
        if r < 1e-12 {
            // On the surface: the normal is undefined; take the direction from the centre.
            let c = Vector3::new(
                pos.x - self.obstacle.center[0],
                pos.y - self.obstacle.center[1],
                0.0,
            );
            let n = c.try_normalize(1e-12)?;
            return Some(Shill {
                distance: 0.0,
                normal: n,
            });
        }
        let (distance, normal) = if proj.is_inside {
            (-r, -d / r)
        } else {
            (r, d / r)
        };
        Some(Shill { distance, normal })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one_box(yaw: f64) -> Airspace {
        Airspace::new(
            &[ConvexObstacle::cuboid(
                [0.0, 0.0, 10.0],
                [5.0, 2.0, 10.0],
                yaw,
            )],
            None,
        )
        .unwrap()
    }

    #[test]
    fn closest_point_of_a_yawed_box_outside_and_inside() {
        let s = one_box(0.0);
        let mut out = Vec::new();
        s.shills(&Vector3::new(0.0, 5.0, 3.0), 100.0, 0.5, &mut out);
        assert_eq!(out.len(), 1);
        assert!((out[0].distance - 3.0).abs() < 1e-9);
        assert!((out[0].normal - Vector3::new(0.0, 1.0, 0.0)).norm() < 1e-9);
        // Inside, nearer the +x face: negative distance, normal toward the exit.
        s.shills(&Vector3::new(4.5, 0.0, 3.0), 100.0, 0.5, &mut out);
        assert!((out[0].distance + 0.5).abs() < 1e-9);
        assert!((out[0].normal - Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-9);
        // Rotated by 90°: the long side now runs along y.
        let r = one_box(std::f64::consts::FRAC_PI_2);
        r.shills(&Vector3::new(0.0, 8.0, 3.0), 100.0, 0.5, &mut out);
        assert!((out[0].distance - 3.0).abs() < 1e-9);
        assert!((r.clearance(&Vector3::new(4.0, 0.0, 3.0)) - 2.0).abs() < 1e-9);
    }

    #[test]
    fn ignores_far_pieces_and_flies_over_low_ones() {
        let s = one_box(0.0);
        let mut out = Vec::new();
        s.shills(&Vector3::new(0.0, 50.0, 3.0), 10.0, 0.5, &mut out);
        assert!(out.is_empty());
        s.shills(&Vector3::new(0.0, 3.0, 20.6), 10.0, 0.5, &mut out);
        assert!(out.is_empty(), "above the roof plus r0_sh");
        s.shills(&Vector3::new(0.0, 3.0, 20.4), 10.0, 0.5, &mut out);
        assert_eq!(out.len(), 1);
    }

    #[test]
    fn cylinders_and_walls() {
        let c = Airspace::new(
            &[ConvexObstacle {
                shape: PieceShape::Cylinder,
                center: [10.0, 0.0, 5.0],
                half_extents: [2.0, 2.0, 5.0],
                yaw: 0.0,
            }],
            Some([0.0, 0.0, 100.0, 50.0]),
        )
        .unwrap();
        let mut out = Vec::new();
        c.shills(&Vector3::new(10.0, 5.0, 3.0), 6.0, 0.5, &mut out);
        assert_eq!(out.len(), 2, "cylinder and the y_min wall");
        assert!((out[0].distance - 3.0).abs() < 1e-9);
        assert!((out[1].distance - 5.0).abs() < 1e-12);
        assert_eq!(out[1].normal, Vector3::new(0.0, 1.0, 0.0));
        assert_eq!(c.outside(&Vector3::new(103.0, 54.0, 0.0)), 5.0);
        assert_eq!(c.outside(&Vector3::new(3.0, 4.0, 0.0)), 0.0);
        assert!(Airspace::new(&[], Some([1.0, 0.0, 0.0, 1.0])).is_err());
        let bad = ConvexObstacle::cuboid([0.0; 3], [1.0, 0.0, 1.0], 0.0);
        assert!(matches!(
            Airspace::new(&[bad], None),
            Err(AirspaceError::Obstacle { index: 0, .. })
        ));
    }
}
