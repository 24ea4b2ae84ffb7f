//! One planning step: the tour over the remaining targets, then the shortcut waypoints to the
//! first target of the tour that can be reached, each segment with its clearance and free width
//! for narrow-passage speed limits.

use mpl_physics::mission::VISIT_RADIUS;

use crate::astar::{find_path, goal_cell, MovedStart, PathError};
use crate::occupancy::Occupancy;
use crate::passage::{passage, Passage};
use crate::shortcut::{horizontal_length, shortcut};
use crate::tour::tour;

/// One leg between consecutive points of a route.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// Where the leg starts `[x, y, z]`, m.
    pub from: [f64; 3],
    /// Where it ends (a waypoint), m.
    pub to: [f64; 3],
    /// Clearance and free width along it.
    pub passage: Passage,
}

/// The result of [`plan_route`].
#[derive(Debug, Clone, PartialEq)]
pub struct Route {
    /// Index (into `targets`) of the target the waypoints lead to (None: no targets given).
    pub target: Option<usize>,
    /// Where the waypoints end: the target, or the nearest free cell's centre when the target's
    /// own cell is blocked but that centre lies within the visit radius, m.
    pub aim: Option<[f64; 2]>,
    /// Waypoints `[x, y, altitude]` after the team's position, ending at `aim`.
    pub waypoints: Vec<[f64; 3]>,
    /// One per waypoint: `segments[i]` ends at `waypoints[i]` (the first starts at the team).
    pub segments: Vec<Segment>,
    /// Horizontal length from the team through every waypoint, m.
    pub length: f64,
    /// Visit order of every target (indices into `targets`), the chosen one among them.
    pub tour: Vec<usize>,
    /// Set when the team was inside the clearance margin: the route leaves from the nearest
    /// free cell (the first waypoint is its centre).
    pub moved_start: Option<MovedStart>,
    /// Targets earlier in the tour than the chosen one that cannot be reached, and why.
    pub skipped: Vec<(usize, PathError)>,
}

/// Where to aim for target `t`: its own cell when free, else the nearest free cell's centre
/// within [`VISIT_RADIUS`] (flying there visits it), else the error.
fn aim_for(g: &Occupancy, t: [f64; 3], altitude: f64) -> Result<[f64; 2], PathError> {
    let xy = [t[0], t[1]];
    match goal_cell(g, xy, altitude) {
        Ok(_) => Ok(xy),
        Err(PathError::GoalBlocked {
            nearest: Some(p), ..
        }) if (p[0] - xy[0]).hypot(p[1] - xy[1]) < VISIT_RADIUS => Ok(p),
        Err(e) => Err(e),
    }
}

/// Plans from the team's position `from` (its z is ignored) at `altitude`: the tour over
/// `targets` ([`tour`]), then the waypoints to the first target in tour order that a path
/// reaches. Errors only for a non-finite `from` or altitude, or when no target can be reached
/// (then the error of the first target in tour order); no targets gives an empty route.
pub fn plan_route(
    g: &Occupancy,
    from: [f64; 3],
    targets: &[[f64; 3]],
    altitude: f64,
) -> Result<Route, PathError> {
    if !(from.iter().all(|v| v.is_finite())) {
        return Err(PathError::NotFinite {
            what: "start",
            value: from.to_vec(),
        });
    }
    if !altitude.is_finite() {
        return Err(PathError::NotFinite {
            what: "altitude",
            value: vec![altitude],
        });
    }
    let order = tour(g, from, targets, altitude);
    let mut skipped = Vec::new();
    let here = [from[0], from[1]];
    for &t in &order {
        let found = aim_for(g, targets[t], altitude)
            .and_then(|aim| find_path(g, here, aim, altitude).map(|p| (aim, p)));
        let (aim, path) = match found {
            Ok(x) => x,
            Err(e) => {
                skipped.push((t, e));
                continue;
            }
        };
        let mut points = shortcut(g, &path);
        if path.moved_start.is_none() {
            // The first point is the team itself.
            points.remove(0);
        }
        let mut segments = Vec::with_capacity(points.len());
        let mut at = [from[0], from[1], altitude];
        for p in &points {
            segments.push(Segment {
                from: at,
                to: *p,
                passage: passage(g, [at[0], at[1]], [p[0], p[1]], altitude),
            });
            at = *p;
        }
        let mut all = vec![[from[0], from[1], altitude]];
        all.extend(&points);
        return Ok(Route {
            target: Some(t),
            aim: Some(aim),
            length: horizontal_length(&all),
            waypoints: points,
            segments,
            tour: order,
            moved_start: path.moved_start,
            skipped,
        });
    }
    match skipped.into_iter().next() {
        Some((_, e)) => Err(e),
        None => Ok(Route {
            target: None,
            aim: None,
            waypoints: Vec::new(),
            segments: Vec::new(),
            length: 0.0,
            tour: order,
            moved_start: None,
            skipped: Vec::new(),
        }),
    }
}
