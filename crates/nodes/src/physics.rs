//! The physics core: the world (`mpl_physics::World`) advanced with the commands of each tick,
//! how long a mission flies, and the `scene` and `state` messages it publishes.

use mpl_physics::{Site, TargetKind, World};
use mpl_schema::{Obstacle, ObstacleShape, RobotState, Scene, State};

// Every site the physics accepts fits the `scene` message.
const _: () = assert!(mpl_physics::site::MAX_BOXES <= mpl_schema::MAX_OBSTACLES);
const _: () = assert!(mpl_physics::site::MAX_TARGETS <= mpl_schema::MAX_TARGETS);

/// How long a lockstep mission flies: `ticks`, or less with `until_done` once every target
/// has been visited.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Horizon {
    /// The most ticks.
    pub ticks: u64,
    /// End when the last target is visited.
    pub until_done: bool,
}

impl Horizon {
    /// True while the mission goes on.
    pub fn running(&self, world: &World) -> bool {
        world.tick() < self.ticks && !(self.until_done && world.mission().completed_at().is_some())
    }
}

/// Fills the `scene` message from the site (unused slots zeroed).
pub fn fill_scene(site: &Site, s: &mut Scene) {
    let d = &site.domain;
    s.bounds = [d.lower[0], d.lower[1], d.upper[0], d.upper[1]];
    s.start = site.start.center;
    s.n_obstacles = site.boxes.len() as u32;
    s.n_targets = site.targets.len() as u32;
    s.obstacles.fill(Obstacle::default());
    for (dst, b) in s.obstacles.iter_mut().zip(&site.boxes) {
        *dst = Obstacle {
            center: b.center,
            half_extents: b.half_extents,
            yaw: b.yaw,
            shape: ObstacleShape::Box as u32,
            reserved: 0,
        };
    }
    s.targets.fill(mpl_schema::Target::default());
    for (dst, t) in s.targets.iter_mut().zip(&site.targets) {
        *dst = mpl_schema::Target {
            pos: t.pos,
            kind: match t.kind {
                TargetKind::Victim => mpl_schema::TargetKind::Victim as u32,
                TargetKind::Fire => mpl_schema::TargetKind::Fire as u32,
            },
            reserved: 0,
        };
    }
}

/// The `scene` message of a site, boxed (it is large).
pub fn scene_of(site: &Site) -> Box<Scene> {
    let mut scene = mpl_schema::zeroed_box::<Scene>();
    fill_scene(site, &mut scene);
    scene
}

/// Fills the `state` message (everything but the header) from the world.
pub fn fill_state(world: &World, s: &mut State) {
    s.sim_time = world.sim_time();
    s.n_robots = world.len() as u32;
    s.collision_events = world.collision_events().min(u64::from(u32::MAX)) as u32;
    s.targets_visited = world.mission().visited_mask();
    for (dst, r) in s.robots.iter_mut().zip(world.snapshots()) {
        *dst = RobotState {
            pos: r.pos,
            vel: r.vel,
            meas_pos: r.meas_pos,
            meas_vel: r.meas_vel,
            shared_pos: r.shared_pos,
            shared_vel: r.shared_vel,
            flags: r.flags,
            reserved: 0,
        };
    }
    (s.behaviour, s.features) = world.sensed();
}

/// Copies a command's desired velocities into the held set (robots it does not mention keep
/// their last command: the zero-order hold between commands).
pub fn hold_command(v_d: &mut [[f64; 3]], command: &[[f64; 3]]) {
    for (dst, src) in v_d.iter_mut().zip(command) {
        *dst = *src;
    }
}

/// The final state as the physics report writes it.
pub fn final_state_json(world: &World) -> serde_json::Value {
    serde_json::Value::Array(
        world
            .snapshots()
            .map(|r| serde_json::json!({"pos": r.pos, "vel": r.vel}))
            .collect(),
    )
}

/// Mission bookkeeping as the physics report and `summary.json` write it: targets visited
/// (with the time of each visit), contact events by kind, mission time.
pub fn mission_json(world: &World) -> serde_json::Value {
    let m = world.mission();
    serde_json::json!({
        "targets_total": m.targets.len(),
        "targets_visited": m.visited(),
        "targets": m.targets,
        "collisions": world.collisions(),
        "collision_events": world.collision_events(),
        "completed_at_s": m.completed_at(),
        "mission_time_s": m.completed_at().unwrap_or(world.sim_time()),
    })
}
