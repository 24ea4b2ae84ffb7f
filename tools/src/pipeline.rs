//! The per-tick computations the services perform, as plain functions, and the in-process
//! lockstep loop built from them (`mpl simulate`). The multi-process pipeline must give
//! exactly the same results; the tests compare the two bit for bit.

use mpl_flocking::{desired_velocities, HumanPreference, Neighbour, Params, Route};
use mpl_physics::{FlawPreset, World, WorldConfig};
use nalgebra::Vector3;

use crate::launch_file::Loaded;

/// The flocking computation of one tick from what the robots report (own measured position,
/// shared position): desired velocity per robot. The route advances as the centroid passes
/// its waypoints.
pub fn flocking_step(
    own_meas: &[[f64; 3]],
    shared: &[[f64; 3]],
    route: &mut Route,
    pref: &HumanPreference,
    params: &Params,
) -> Vec<[f64; 3]> {
    let own: Vec<Vector3<f64>> = own_meas.iter().map(|p| Vector3::from(*p)).collect();
    let shared: Vec<Neighbour> = shared
        .iter()
        .map(|p| Neighbour {
            pos: Vector3::from(*p),
        })
        .collect();
    let centroid = own.iter().sum::<Vector3<f64>>() / own.len().max(1) as f64;
    let waypoint = route.update(&centroid);
    desired_velocities(&own, &shared, waypoint, pref, params)
        .into_iter()
        .map(|v| [v.x, v.y, v.z])
        .collect()
}

/// The world a launch file describes.
pub fn world_config(loaded: &Loaded) -> WorldConfig {
    let f = &loaded.file;
    WorldConfig {
        robots: *f.scenario.robots.get_ref() as usize,
        start: f.scenario.start,
        spacing: *f.scenario.spacing.get_ref(),
        tick_s: *f.run.tick_s.get_ref(),
        flaws: FlawPreset::named(f.physics.preset),
        seed: f.seed,
    }
}

/// The fixed preference of a launch file.
pub fn fixed_preference(loaded: &Loaded) -> anyhow::Result<HumanPreference> {
    HumanPreference::physical(*loaded.file.preference.fixed.get_ref())
        .ok_or_else(|| anyhow::anyhow!("preference.fixed is not finite"))
}

/// Runs the launch file's lockstep episode in this process with the same libraries and
/// returns the final world.
pub fn simulate(loaded: &Loaded) -> anyhow::Result<World> {
    let mut world = World::new(world_config(loaded))?;
    let pref = fixed_preference(loaded)?;
    let params = Params::default();
    let mut route = Route::new(loaded.file.scenario.waypoints.clone());
    let commander = loaded.has("flocking");
    let mut v_d = vec![[0.0; 3]; world.len()];
    while world.tick() < *loaded.file.run.ticks.get_ref() {
        if commander {
            let snaps: Vec<_> = world.snapshots().collect();
            let own: Vec<[f64; 3]> = snaps.iter().map(|s| s.meas_pos).collect();
            let shared: Vec<[f64; 3]> = snaps.iter().map(|s| s.shared_pos).collect();
            v_d = flocking_step(&own, &shared, &mut route, &pref, &params);
        }
        world.advance(&v_d);
    }
    Ok(world)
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
