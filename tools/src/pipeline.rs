//! The per-tick computations the services perform, as plain functions, and the in-process
//! lockstep loop built from them (`mpl simulate`). The multi-process pipeline must give
//! exactly the same results; the tests compare the two bit for bit.

use mpl_flocking::{desired_velocities, HumanPreference, Neighbour, Params, Route};
use mpl_learner::online::OnlineAdapter;
use mpl_oracle::Supervisor;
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

/// The world a launch file describes: its team over its site.
pub fn world(loaded: &Loaded) -> anyhow::Result<World> {
    Ok(World::on_site(world_config(loaded), &loaded.site)?)
}

/// The route the flock follows (the launch file's waypoints, or the site's targets nearest
/// first).
pub fn route(loaded: &Loaded) -> Route {
    Route::new(loaded.file.scenario.route(&loaded.site))
}

/// The configuration of the world a launch file describes.
pub fn world_config(loaded: &Loaded) -> WorldConfig {
    let f = &loaded.file;
    WorldConfig {
        robots: *f.scenario.robots.get_ref() as usize,
        start: f.scenario.start_of(&loaded.site),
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

/// The adapter a launch file describes, from its model file.
pub fn adapter(loaded: &Loaded) -> anyhow::Result<OnlineAdapter<f32>> {
    let l = &loaded.file.learner;
    let path = l.model_path(&loaded.base_dir);
    let model = mpl_learner::Model::load(&path, &mpl_learner::Mlp::paper())?;
    let alpha = l
        .alpha
        .as_ref()
        .map(|a| *a.get_ref())
        .or(model.alpha())
        .unwrap_or(0.5);
    Ok(OnlineAdapter::new(
        model.mlp,
        &model.params,
        alpha,
        *l.inner_steps.get_ref() as usize,
        *l.buffer.get_ref() as usize,
    ))
}

/// The normalised and physical Ĥ of a prediction.
pub fn preference_of(h: &[f64]) -> ([f64; 4], [f64; 4]) {
    let n = [h[0], h[1], h[2], h[3]].map(|v| v.clamp(0.0, 1.0));
    let p = mpl_flocking::HumanPreference::from_normalised(n).unwrap_or_default();
    (n, [p.inner, p.height, p.speed, p.safety])
}

/// The outcome of an in-process episode.
pub struct Simulated {
    /// The final world.
    pub world: World,
    /// The supervisor, when the launch file runs an oracle.
    pub supervisor: Option<Supervisor>,
}

/// Runs the launch file's lockstep episode in this process with the same libraries, in the
/// order the services compute: state k, then command k (flocking) and truth/instruction k
/// (oracle), then physics advances.
pub fn simulate(loaded: &Loaded) -> anyhow::Result<Simulated> {
    let mut world = world(loaded)?;
    let fixed = fixed_preference(loaded)?;
    let params = Params::default();
    let mut route = route(loaded);
    let commander = loaded.has("flocking");
    let mut supervisor = loaded
        .has("oracle")
        .then(|| Supervisor::new(loaded.file.oracle.supervisor(), loaded.user.clone()));
    let mut learner = if loaded.has("learner") {
        Some(adapter(loaded)?)
    } else {
        None
    };
    let mut pending: Option<(u64, [i32; 4], [f64; 20])> = None;
    let mut v_d = vec![[0.0; 3]; world.len()];
    while world.tick() < *loaded.file.run.ticks.get_ref() {
        let tick = world.tick();
        let (behaviour, features) = world.sensed();
        // Learner: the instruction of an earlier tick, then Ĥ of this state.
        let (pref, h_hat) = match &mut learner {
            Some(l) => {
                if let Some((_, ins, x)) = pending.take() {
                    l.instruct(&x, &ins);
                }
                let (h, _) = preference_of(&l.predict(&features));
                (HumanPreference::from_normalised(h).unwrap_or(fixed), h)
            }
            None => (fixed, fixed.normalised()),
        };
        if let Some(s) = &mut supervisor {
            let (_, report) = s.observe(tick, &behaviour, &features, Some(&h_hat));
            if let Some(r) = report.filter(|r| r.judgement.intervening()) {
                pending = Some((tick, r.judgement.ins, features));
            }
        }
        if commander {
            let snaps: Vec<_> = world.snapshots().collect();
            let own: Vec<[f64; 3]> = snaps.iter().map(|s| s.meas_pos).collect();
            let shared: Vec<[f64; 3]> = snaps.iter().map(|s| s.shared_pos).collect();
            v_d = flocking_step(&own, &shared, &mut route, &pref, &params);
        }
        world.advance(&v_d);
    }
    Ok(Simulated { world, supervisor })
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

/// The supervisor's report: the user, the counts and the intervention log (as the oracle
/// service writes it to `services/oracle.json`).
pub fn oracle_report(sup: &Supervisor) -> serde_json::Value {
    let log = sup.log();
    let (mean, sd) = log
        .duration_stats()
        .map(|(m, s)| (Some(m), Some(s)))
        .unwrap_or((None, None));
    serde_json::json!({
        "service": "oracle",
        "user": sup.user(),
        "periods": log.periods,
        "interventions": log.count(),
        "intervention_duration_mean": mean,
        "intervention_duration_sd": sd,
        "instruction_steps": log.instruction_steps,
        "qualified_periods": log.qualified_periods,
        "qualified_since_period": log.qualified_since,
        "intervention_log": log.all(),
    })
}
