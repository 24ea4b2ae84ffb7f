//! The team's acceptance flights: 5 robots in lockstep fly a hand-made route with each named
//! preference type through the multi-process pipeline (equal to the in-process run), and
//! around hand-made buildings (the physics crate's site is not used: these tests fly the
//! flocking library against the physics World with a known set of boxes) at safety distance
//! 0 and 3 m, through the streets of a generated site (the pipeline again) at 0 and 3 m, and
//! through 12 m and 8 m streets.

mod common;

use common::*;
use mpl_flocking::braking_curve::stopping_distance;
use mpl_flocking::{
    desired_velocities, Airspace, ConvexObstacle, Goal, HumanPreference, Kinematics, Params, Route,
    Search, Setpoints,
};
use mpl_physics::{FlawPreset, World, WorldConfig};
use nalgebra::Vector3;

fn scenario(fixed: &str) -> String {
    format!(
        "name = \"flock-scenario\"\nseed = 3\n[run]\nticks = 4400\n[scenario]\nsite = {{ open = true }}\nrobots = 5\n\
         start = [20.0, 20.0, 10.0]\nspacing = 3.5\n\
         waypoints = [[330.0, 20.0, 0.0], [330.0, 330.0, 0.0], [20.0, 330.0, 0.0]]\n\
         [physics]\npreset = \"airsim\"\n[preference]\nfixed = {fixed}\n\
         [services.physics]\n[services.flocking]\ndepends_on = [\"physics\"]\n"
    )
}

#[test]
fn each_named_type_flies_the_route_and_realises_its_preference() {
    for name in ["aggressive", "medium", "reserved"] {
        let dir = temp_dir(&format!("flock-{name}"));
        let file = write_launch(&dir, "launch.toml", &scenario(&format!("\"{name}\"")));
        let out = launch(&file, &dir.join("run"), &[]);
        assert_exit(&out, 0);
        // The service's own report (summary.json holds a re-serialised copy).
        let report = &json(&dir.join("run").join("services").join("flocking.json"));
        let order = &report["order"];
        assert_eq!(report["waypoint_index"], 2, "{name}: route not finished");
        assert!(order["mission_time"].is_number(), "{name}: {order}");
        assert_eq!(order["collision_events"], 0, "{name}");
        assert!(order["min_pair_distance"].as_f64().unwrap() > 1.0, "{name}");
        for (b, what) in ["inner distance", "height", "speed"].iter().enumerate() {
            let e = order["compliance"][b].as_f64().unwrap();
            assert!(e <= 0.05, "{name}: {what} error {e}");
        }
        // The in-process simulation of the same file computes the same order parameters.
        let sim = simulate(&file, &[]);
        assert_eq!(&sim["flocking"], order, "{name}");
    }
}

/// A hand-made route through the streets of generated site 0 (seed 0): from its start area
/// north into the 18 m street along y = 55, west to the 20 m street along x = 174, north to
/// the street along y = 116 and west along it, below the roofs (8 m) so that the buildings
/// on both sides are in range.
fn generated_site_route(pref: [f64; 4]) -> String {
    format!(
        "name = \"flock-streets\"\nseed = 5\n[run]\nticks = 4400\n[scenario]\nsite = {{ seed = 0 }}\n\
         robots = 5\nspacing = 3.5\n\
         waypoints = [[373.0, 55.0, 0.0], [174.0, 55.0, 0.0], [174.0, 116.0, 0.0], [60.0, 116.0, 0.0]]\n\
         [physics]\npreset = \"airsim\"\n[preference]\nfixed = {pref:?}\n\
         [services.physics]\n[services.flocking]\ndepends_on = [\"physics\"]\n"
    )
}

#[test]
fn named_types_fly_the_streets_of_a_generated_site_at_safety_0_and_3_m() {
    for (name, values) in mpl_tools_named() {
        for safety in [0.0, 3.0] {
            let pref = [values[0], 8.0, values[2], safety];
            let dir = temp_dir(&format!("streets-{name}-{safety}"));
            let file = write_launch(&dir, "launch.toml", &generated_site_route(pref));
            let out = launch(&file, &dir.join("run"), &[]);
            assert_exit(&out, 0);
            let services = dir.join("run").join("services");
            let report = json(&services.join("flocking.json"));
            let order = &report["order"];
            let what = format!("{name} h_s {safety}: {order}");
            assert_eq!(report["waypoint_index"], 3, "route not finished, {what}");
            assert!(order["mission_time"].is_number(), "{what}");
            let physics = json(&services.join("physics.json"));
            let contacts = &physics["mission"]["collisions"];
            assert_eq!(contacts["robot_robot"], 0, "{what}");
            assert_eq!(contacts["robot_obstacle"], 0, "{what}");
            assert!(order["min_clearance"].as_f64().unwrap() > 0.5, "{what}");
            assert!(order["min_pair_distance"].as_f64().unwrap() > 1.0, "{what}");
            // Spacing and height keep the open-terrain bound in the streets too. Speed does not
            // (0.04–0.16 at h_v 4.55–6.95 m/s): the walls damp motion along them (spec 3.5)
            // and the route turns three times. The clearance in an 18–20 m street is set by
            // the street, not pressed against a face: tests/flocking_calibration.rs holds
            // the clearance bound.
            for (b, behaviour) in ["inner distance", "height"].iter().enumerate() {
                let e = order["compliance"][b].as_f64().unwrap();
                assert!(e <= 0.05, "{behaviour} error {e}, {what}");
            }
            println!(
                "{name} h_s {safety}: compliance {} mission {} s",
                order["compliance"], order["mission_time"]
            );
        }
    }
}

/// Flies `pref` over `site` along `waypoints` (lockstep, AirSim-like flaws, 5 robots) for at
/// most `seconds`; returns (route finished, min clearance, min pair distance, time).
fn fly_route(
    pref: &HumanPreference,
    site: &Airspace,
    start: [f64; 3],
    waypoints: Vec<[f64; 3]>,
    seconds: f64,
) -> (bool, f64, f64, f64) {
    fly_route_watched(pref, site, start, waypoints, seconds, &mut |_| {})
}

/// [`fly_route`], showing `watch` the true positions of every tick.
fn fly_route_watched(
    pref: &HumanPreference,
    site: &Airspace,
    start: [f64; 3],
    waypoints: Vec<[f64; 3]>,
    seconds: f64,
    watch: &mut dyn FnMut(&[Vector3<f64>]),
) -> (bool, f64, f64, f64) {
    let tick_s = 0.05;
    let mut world = World::new(WorldConfig {
        robots: 5,
        start,
        spacing: pref.inner,
        tick_s,
        flaws: FlawPreset::airsim(),
        seed: 5,
    })
    .unwrap();
    let params = Params::default();
    let mut route = Route::new(waypoints);
    let (mut min_c, mut min_pair) = (f64::INFINITY, f64::INFINITY);
    let kin = |p: [f64; 3], v: [f64; 3]| Kinematics {
        pos: Vector3::from(p),
        vel: Vector3::from(v),
    };
    for tick in 0..(seconds / tick_s) as u64 {
        let snaps: Vec<_> = world.snapshots().collect();
        let own: Vec<Kinematics> = snaps.iter().map(|s| kin(s.meas_pos, s.meas_vel)).collect();
        let shared: Vec<Kinematics> = snaps
            .iter()
            .map(|s| kin(s.shared_pos, s.shared_vel))
            .collect();
        let truth: Vec<Vector3<f64>> = snaps.iter().map(|s| Vector3::from(s.pos)).collect();
        watch(&truth);
        for (i, p) in truth.iter().enumerate() {
            min_c = min_c.min(site.clearance(p));
            for q in &truth[i + 1..] {
                min_pair = min_pair.min((p - q).norm());
            }
        }
        let centroid = own.iter().map(|k| k.pos).sum::<Vector3<f64>>() / 5.0;
        let w = route.update(&centroid);
        if route.finished(&(truth.iter().sum::<Vector3<f64>>() / 5.0)) {
            return (true, min_c, min_pair, tick as f64 * tick_s);
        }
        let goal = w.map(|point| Goal {
            point,
            brake: route.at_last(),
        });
        let v = desired_velocities(&own, &shared, goal, pref, site, &params, Search::Grid);
        world.advance(&v.iter().map(|v| [v.x, v.y, v.z]).collect::<Vec<_>>());
    }
    (false, min_c, min_pair, seconds)
}

/// Two rows of 20 m high blocks along x with a street of `gap` metres between them
/// (y from −gap/2 to gap/2), from x = 100 to x = 220.
fn street(gap: f64) -> Airspace {
    let mut blocks = Vec::new();
    for k in 0..4 {
        let x = 115.0 + 30.0 * k as f64;
        for side in [-1.0, 1.0] {
            blocks.push(ConvexObstacle::cuboid(
                [x, side * (gap / 2.0 + 10.0), 10.0],
                [14.0, 10.0, 10.0],
                0.0,
            ));
        }
    }
    Airspace::new(&blocks, Some([-50.0, -200.0, 400.0, 200.0])).unwrap()
}

#[test]
fn named_types_round_buildings_at_safety_0_and_3_m_without_contact() {
    // A hand-made block of four yawed buildings between the start and the goal.
    let site = Airspace::new(
        &[
            ConvexObstacle::cuboid([100.0, 0.0, 15.0], [12.0, 25.0, 15.0], 0.3),
            ConvexObstacle::cuboid([140.0, 35.0, 10.0], [10.0, 10.0, 10.0], -0.5),
            ConvexObstacle::cuboid([150.0, -30.0, 12.0], [15.0, 8.0, 12.0], 0.9),
            ConvexObstacle {
                shape: mpl_flocking::PieceShape::Cylinder,
                center: [190.0, 5.0, 10.0],
                half_extents: [8.0, 8.0, 10.0],
                yaw: 0.0,
            },
        ],
        Some([-50.0, -150.0, 300.0, 150.0]),
    )
    .unwrap();
    for (name, values) in mpl_tools_named() {
        for safety in [0.0, 3.0] {
            let pref = HumanPreference {
                safety,
                // Below the roofs, so that the buildings are in the way.
                height: values[1].min(8.0),
                ..HumanPreference::physical(values).unwrap()
            };
            let (done, min_c, min_pair, t) = fly_route(
                &pref,
                &site,
                [0.0, 0.0, 5.0],
                vec![[250.0, 0.0, 0.0]],
                150.0,
            );
            assert!(done, "{name} h_s {safety}: not arrived in {t} s");
            assert!(
                min_c > 0.5,
                "{name} h_s {safety}: building contact, clearance {min_c}"
            );
            assert!(
                min_pair > 1.0,
                "{name} h_s {safety}: pair contact {min_pair}"
            );
        }
    }
}

/// The named types' values (launch_file/preference.rs), repeated here because the binary
/// crate has no library target.
fn mpl_tools_named() -> [(&'static str, [f64; 4]); 3] {
    [
        ("aggressive", [2.9, 21.3, 6.95, 0.57]),
        ("medium", [3.5, 16.5, 5.75, 1.05]),
        ("reserved", [4.1, 11.7, 4.55, 1.53]),
    ]
}

#[test]
fn a_12_m_street_is_passed_at_8_m_s() {
    let pref = HumanPreference {
        inner: 2.0,
        height: 10.0,
        speed: 8.0,
        safety: 1.0,
    };
    let (done, min_c, min_pair, t) = fly_route(
        &pref,
        &street(12.0),
        [0.0, 0.0, 10.0],
        vec![[320.0, 0.0, 0.0]],
        120.0,
    );
    assert!(done, "stuck in the 12 m street ({t} s)");
    assert!(
        min_c > 0.5 && min_pair > 1.0,
        "clearance {min_c}, pair {min_pair}"
    );
}

/// The plan's speed limit for a passage of width `gap`: the largest h_v whose shill radius
/// plus stopping distance fits in half the gap (spec/flocking.md section 3.5).
fn street_speed_limit(gap: f64, pref: &HumanPreference, p: &Params) -> f64 {
    let fits = |v: f64| {
        let s = Setpoints::of(&HumanPreference { speed: v, ..*pref }, p);
        s.r0_sh.largest() + stopping_distance(v, p.shill.a_sh, p.shill.p_sh) <= gap / 2.0
    };
    let mut v = 8.0;
    while v > 3.0 && !fits(v) {
        v -= 0.05;
    }
    v.max(3.0)
}

#[test]
fn an_8_m_street_is_passed_once_the_speed_limit_applies() {
    let p = Params::default();
    let pref = HumanPreference {
        inner: 2.0,
        height: 10.0,
        speed: 8.0,
        safety: 1.0,
    };
    let limit = street_speed_limit(8.0, &pref, &p);
    assert!(limit < 8.0, "the limit lowers the speed: {limit}");
    let limited = HumanPreference {
        speed: limit,
        ..pref
    };
    let (done, min_c, min_pair, t) = fly_route(
        &limited,
        &street(8.0),
        [0.0, 0.0, 10.0],
        vec![[320.0, 0.0, 0.0]],
        150.0,
    );
    assert!(done, "stuck in the 8 m street at {limit} m/s ({t} s)");
    assert!(
        min_c > 0.5 && min_pair > 1.0,
        "clearance {min_c}, pair {min_pair}"
    );
}

#[test]
fn an_unknown_preference_type_is_refused_with_the_allowed_values() {
    let dir = temp_dir("flock-bad-type");
    let file = write_launch(&dir, "launch.toml", &scenario("\"bold\""));
    let out = launch(&file, &dir.join("run"), &[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("launch.toml")
            && err.contains("preference.fixed")
            && err.contains("\"aggressive\", \"medium\", \"reserved\""),
        "{err}"
    );
    let file = write_launch(&dir, "range.toml", &scenario("[3.5, 10.0, 9.0, 1.0]"));
    let out = launch(&file, &dir.join("run2"), &[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("speed = 9 is out of range; allowed 3..=8"),
        "{err}"
    );
}

#[test]
fn the_faces_of_a_plans_region_hold_the_flock_like_walls() {
    // A corridor region |y| <= 10 m in open terrain; the goal lies beyond its y = 10 face.
    // Faces as the plan sends them: a·x <= b.
    let faces = [([0.0, 1.0, 0.0], 10.0), ([0.0, -1.0, 0.0], 10.0)];
    let walls: Vec<_> = faces
        .iter()
        .filter_map(|(a, b)| mpl_flocking::RegionWall::of_face(*a, *b))
        .collect();
    assert_eq!(walls.len(), 2);
    let pref = HumanPreference {
        inner: 3.0,
        height: 10.0,
        speed: 6.0,
        safety: 1.0,
    };
    let goal = vec![[200.0, 60.0, 0.0]];
    let fly = |site: &Airspace| {
        let mut max_y = f64::NEG_INFINITY;
        fly_route_watched(
            &pref,
            site,
            [0.0, 0.0, 10.0],
            goal.clone(),
            40.0,
            &mut |p| {
                max_y = p.iter().map(|p| p.y).fold(max_y, f64::max);
            },
        );
        max_y
    };
    let open = Airspace::open();
    let mut walled = Airspace::open();
    walled.set_region_walls(walls);
    let (free, held) = (fly(&open), fly(&walled));
    assert!(
        free > 30.0,
        "without walls the flock heads for the goal: y up to {free}"
    );
    assert!(
        held < 10.0,
        "the region's face holds every robot: y up to {held}"
    );
}
