//! Line-of-sight shortcutting of a grid path: from each waypoint, jump to the farthest later
//! point of the path that it sees through free cells only (greedy farthest visible), so every
//! kept segment passes the grid's conservative segment test.

use crate::astar::Path;
use crate::occupancy::Occupancy;

/// The points the shortcut chooses from: the start (the requested one, or the free start
/// cell's centre when the start moved), every cell centre, then the goal.
fn polyline(g: &Occupancy, path: &Path) -> Vec<[f64; 2]> {
    let mut pts = Vec::with_capacity(path.cells.len() + 2);
    match path.moved_start {
        Some(m) => pts.push(g.center_of(m.cell)),
        None => pts.push(path.from),
    }
    pts.extend(path.cells.iter().map(|c| g.center_of(*c)));
    pts.push(path.to);
    pts.dedup();
    pts
}

/// The waypoints `[x, y, altitude]` of `path` after greedy farthest-visible shortcutting,
/// starting with the start point and ending with the goal. Every segment between consecutive
/// waypoints is [`Occupancy::segment_free`] at the path's altitude.
pub fn shortcut(g: &Occupancy, path: &Path) -> Vec<[f64; 3]> {
    let pts = polyline(g, path);
    let z = path.altitude;
    let mut out = vec![[pts[0][0], pts[0][1], z]];
    let mut i = 0;
    while i + 1 < pts.len() {
        // Consecutive points are always visible (same or 8-adjacent cells with free sides);
        // fall back to the next point should rounding ever say otherwise.
        let j = (i + 2..pts.len())
            .rev()
            .find(|&j| g.segment_free(pts[i], pts[j], z))
            .unwrap_or(i + 1);
        out.push([pts[j][0], pts[j][1], z]);
        i = j;
    }
    out
}

/// Length of a polyline in the horizontal plane, m.
pub fn horizontal_length(points: &[[f64; 3]]) -> f64 {
    points
        .windows(2)
        .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
        .sum()
}
