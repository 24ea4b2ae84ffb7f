//! Walls from the planner's IRIS region: the faces {x : a·x ≤ b} of the convex free region
//! around the team become straight walls for the shill term (spec/flocking.md 3.5), so the
//! flock stays in the free corridor the planner proved, while the faces the route leaves
//! through stay open.

use nalgebra::Vector3;

use crate::airspace::Shill;

/// Faces whose normal is steeper than this (|a_z| / |a|) bound the altitude, not the street:
/// height keeping handles them.
const MAX_VERTICAL: f64 = 0.5;

/// One wall: the vertical plane n·x = offset; the free side is n·x > offset.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegionWall {
    /// Unit horizontal normal, pointing into the region.
    pub normal: Vector3<f64>,
    /// Offset of the plane along `normal`, m.
    pub offset: f64,
}

impl RegionWall {
    /// The wall of face `a·x ≤ b`, or `None` for a face that bounds the altitude or is not
    /// finite.
    pub fn of_face(a: [f64; 3], b: f64) -> Option<Self> {
        let h = a[0].hypot(a[1]);
        let norm = h.hypot(a[2]);
        if !(norm.is_finite() && b.is_finite()) || norm == 0.0 || a[2].abs() / norm > MAX_VERTICAL {
            return None;
        }
        // a_xy·x ≤ b  ⇔  (−a_xy/h)·x ≥ −b/h.
        Some(Self {
            normal: Vector3::new(-a[0] / h, -a[1] / h, 0.0),
            offset: -b / h,
        })
    }

    /// Signed horizontal distance from `pos` to the wall, m (< 0 outside the region).
    pub fn distance(&self, pos: &Vector3<f64>) -> f64 {
        self.normal.x * pos.x + self.normal.y * pos.y - self.offset
    }

    /// The shill agent of this wall seen from `pos`.
    pub fn shill(&self, pos: &Vector3<f64>) -> Shill {
        Shill {
            distance: self.distance(pos),
            normal: self.normal,
        }
    }
}

/// The walls of a region's faces `(a, b)` except those the route `waypoints` leaves the
/// region through: the faces that its first waypoint outside the region lies beyond stay
/// open (a segment between two waypoints inside stays inside: the region is convex).
pub fn walls_along(faces: &[([f64; 3], f64)], waypoints: &[[f64; 3]]) -> Vec<RegionWall> {
    let walls: Vec<RegionWall> = faces
        .iter()
        .filter_map(|(a, b)| RegionWall::of_face(*a, *b))
        .collect();
    let exit = waypoints
        .iter()
        .map(|p| Vector3::from(*p))
        .find(|p| walls.iter().any(|w| w.distance(p) < 0.0));
    match exit {
        Some(p) => walls
            .into_iter()
            .filter(|w| w.distance(&p) >= 0.0)
            .collect(),
        None => walls,
    }
}

/// True when `pos` is on the free side of every wall (an agent outside the region, through
/// its exit or pushed out, is not held by the walls).
pub fn inside(walls: &[RegionWall], pos: &Vector3<f64>) -> bool {
    walls.iter().all(|w| w.distance(pos) >= 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_face_becomes_a_wall_facing_into_the_region() {
        // x ≤ 10: the wall at x = 10, free side toward −x.
        let w = RegionWall::of_face([2.0, 0.0, 0.0], 20.0).unwrap();
        assert!((w.distance(&Vector3::new(4.0, 7.0, 3.0)) - 6.0).abs() < 1e-12);
        assert!(w.distance(&Vector3::new(12.0, 0.0, 0.0)) < 0.0);
        assert_eq!(
            w.shill(&Vector3::zeros()).normal,
            Vector3::new(-1.0, 0.0, 0.0)
        );
        // A tilted face keeps its horizontal trace.
        let t = RegionWall::of_face([1.0, 1.0, 0.5], 2.0).unwrap();
        let on = Vector3::new(1.0, 1.0, 0.0);
        assert!(t.distance(&on).abs() < 1e-12);
    }

    #[test]
    fn altitude_faces_and_bad_numbers_are_no_walls() {
        assert!(RegionWall::of_face([0.0, 0.0, 1.0], 30.0).is_none());
        assert!(RegionWall::of_face([0.1, 0.0, -1.0], 0.0).is_none());
        assert!(RegionWall::of_face([0.0, 0.0, 0.0], 1.0).is_none());
        assert!(RegionWall::of_face([f64::NAN, 1.0, 0.0], 1.0).is_none());
        assert!(RegionWall::of_face([1.0, 0.0, 0.0], f64::INFINITY).is_none());
    }

    #[test]
    fn faces_the_route_leaves_through_stay_open() {
        // The square 0 ≤ x, y ≤ 10; the route leaves through x = 10.
        let faces = [
            ([1.0, 0.0, 0.0], 10.0),
            ([-1.0, 0.0, 0.0], 0.0),
            ([0.0, 1.0, 0.0], 10.0),
            ([0.0, -1.0, 0.0], 0.0),
            ([0.0, 0.0, 1.0], 30.0),
        ];
        let walls = walls_along(
            &faces,
            &[[5.0, 5.0, 10.0], [20.0, 5.0, 10.0], [20.0, -50.0, 0.0]],
        );
        assert_eq!(
            walls.len(),
            3,
            "only the exit x = 10 is open: later waypoints do not count"
        );
        assert!(walls.iter().all(|w| w.normal.x >= 0.0));
        assert!(inside(&walls, &Vector3::new(5.0, 5.0, 0.0)));
        assert!(
            inside(&walls, &Vector3::new(15.0, 5.0, 0.0)),
            "through the exit"
        );
        assert!(!inside(&walls, &Vector3::new(15.0, -1.0, 0.0)));
        // A route inside the region: every face is a wall.
        assert_eq!(walls_along(&faces, &[[5.0, 5.0, 0.0]]).len(), 4);
    }
}
