//! Helpers shared by the planner's integration tests: hand-made sites.
#![allow(dead_code)]

use mpl_physics::site::{Site, SiteBox};
use mpl_planner::occupancy::OccupancyConfig;

/// A grid of `cell` m cells and `margin` m clearance.
pub fn cfg(cell: f64, margin: f64) -> OccupancyConfig {
    OccupancyConfig { cell, margin }
}

/// A piece standing on the ground.
pub fn block(center: [f64; 2], half: [f64; 2], height: f64, yaw: f64) -> SiteBox {
    SiteBox {
        center: [center[0], center[1], height / 2.0],
        half_extents: [half[0], half[1], height / 2.0],
        yaw,
    }
}

/// A 60 m site with a square wall ring around (45, 45) (inner side 10 m, no gap).
pub fn walled_in() -> Site {
    let mut site = Site::open(60.0, [5.0, 5.0, 5.0]);
    for (c, h) in [
        ([45.0, 39.0], [7.0, 1.0]),
        ([45.0, 51.0], [7.0, 1.0]),
        ([39.0, 45.0], [1.0, 7.0]),
        ([51.0, 45.0], [1.0, 7.0]),
    ] {
        site.boxes.push(block(c, h, 20.0, 0.0));
    }
    site
}
