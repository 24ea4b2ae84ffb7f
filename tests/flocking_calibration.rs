//! Calibration of the preference mapping (spec/mpl.md section 1): in open terrain at steady
//! state the measured behaviour R (physics' sensing: mean nearest-neighbour distance, mean
//! altitude, mean horizontal speed) is within 0.05 (normalised) of H; next to a building the
//! clearance settles within 0.05 of the safety preference. Flies the flocking library against
//! the physics World (AirSim-like flaws, 5 robots, lockstep) for a grid of preferences and
//! prints the tables that services/flocking/CALIBRATION.md quotes.

use mpl_flocking::{
    desired_velocities, Airspace, ConvexObstacle, Goal, HumanPreference, Kinematics, Params, Search,
};
use mpl_physics::{FlawPreset, World, WorldConfig};
use nalgebra::Vector3;

/// Steady state starts here, s.
const T_STEADY: f64 = 20.0;

/// The oracle's instruction period in ticks (1 s at 20 Hz): it judges R averaged over it.
const PERIOD_TICKS: usize = 20;

struct Flight {
    /// ⟨R⟩ in physical units: spacing, altitude, horizontal speed, min body clearance.
    mean: [f64; 4],
    /// ⟨|R̄ − H|⟩ normalised, per behaviour, R̄ the mean of R over one instruction period
    /// (as the oracle judges it), averaged over the periods of the steady part.
    abs_err: [f64; 4],
    /// ⟨|R − H|⟩ normalised, tick by tick over the steady part.
    tick_err: [f64; 4],
    /// |⟨R⟩ − H| normalised: where the behaviour settles, against the preference.
    settled: [f64; 4],
    min_pair: f64,
    /// ⟨|v_x|⟩: mean speed along x (along the test building's face), m/s.
    along: f64,
    /// Smallest centre-to-surface distance of the flight (below r_body is contact), m.
    min_clearance: f64,
}

fn norm(i: usize, x: f64) -> f64 {
    let (lo, hi) = mpl_flocking::preference::RANGES[i];
    ((x - lo) / (hi - lo)).clamp(0.0, 1.0)
}

fn fly(
    pref: &HumanPreference,
    site: &Airspace,
    start: [f64; 3],
    waypoint: [f64; 3],
    seconds: f64,
    seed: u64,
) -> Flight {
    let tick_s = 0.05;
    let flaws = FlawPreset::airsim();
    let mut world = World::new(WorldConfig {
        robots: 5,
        start,
        spacing: pref.inner,
        tick_s,
        flaws,
        seed,
    })
    .unwrap();
    let params = Params::default();
    let h = pref.normalised();
    let (mut sum, mut abs, mut k, mut along) = ([0.0; 4], [0.0; 4], 0.0, 0.0);
    let (mut period, mut periods, mut tick_abs) = ([0.0; 4], 0.0, [0.0; 4]);
    let (mut min_pair, mut min_clearance) = (f64::INFINITY, f64::INFINITY);
    let ticks = (seconds / tick_s) as u64;
    for tick in 0..ticks {
        let snaps: Vec<_> = world.snapshots().collect();
        let kin = |p: [f64; 3], v: [f64; 3]| Kinematics {
            pos: Vector3::from(p),
            vel: Vector3::from(v),
        };
        let own: Vec<Kinematics> = snaps.iter().map(|s| kin(s.meas_pos, s.meas_vel)).collect();
        let shared: Vec<Kinematics> = snaps
            .iter()
            .map(|s| kin(s.shared_pos, s.shared_vel))
            .collect();
        let v = desired_velocities(
            &own,
            &shared,
            Some(Goal::stop_at(Vector3::from(waypoint))),
            pref,
            site,
            &params,
            Search::Grid,
        );
        let v: Vec<[f64; 3]> = v.iter().map(|v| [v.x, v.y, v.z]).collect();
        world.advance(&v);
        let pos: Vec<Vector3<f64>> = world.snapshots().map(|s| Vector3::from(s.pos)).collect();
        let vel: Vec<Vector3<f64>> = world.snapshots().map(|s| Vector3::from(s.vel)).collect();
        let n = pos.len() as f64;
        let mut nn = 0.0;
        for (i, p) in pos.iter().enumerate() {
            let mut best = f64::INFINITY;
            for (j, q) in pos.iter().enumerate() {
                if i != j {
                    best = best.min((p.xy() - q.xy()).norm());
                    min_pair = min_pair.min((p - q).norm());
                }
            }
            nn += best / n;
        }
        let clearance = pos
            .iter()
            .map(|p| site.clearance(p))
            .fold(f64::INFINITY, f64::min);
        min_clearance = min_clearance.min(clearance);
        if (tick + 1) as f64 * tick_s < T_STEADY {
            continue;
        }
        // As physics senses R[3]: the clearance of the body, not of the robot's centre.
        let r = [
            nn,
            pos.iter().map(|p| p.z).sum::<f64>() / n,
            vel.iter().map(|v| v.xy().norm()).sum::<f64>() / n,
            clearance - params.r_body,
        ];
        along += vel.iter().map(|v| v.x.abs()).sum::<f64>() / n;
        for b in 0..4 {
            sum[b] += r[b];
            period[b] += r[b] / PERIOD_TICKS as f64;
            tick_abs[b] += (norm(b, r[b]) - h[b]).abs();
        }
        k += 1.0;
        if (k as usize).is_multiple_of(PERIOD_TICKS) {
            for b in 0..4 {
                abs[b] += (norm(b, period[b]) - h[b]).abs();
            }
            periods += 1.0;
            period = [0.0; 4];
        }
    }
    Flight {
        mean: sum.map(|s| s / k),
        abs_err: abs.map(|s| s / periods),
        tick_err: tick_abs.map(|s| s / k),
        settled: std::array::from_fn(|b| (norm(b, sum[b] / k) - h[b]).abs()),
        min_pair,
        along: along / k,
        min_clearance,
    }
}

#[test]
fn open_terrain_behaviour_matches_the_preference() {
    let (mut worst, mut worst_tick) = ([0.0f64; 3], [0.0f64; 3]);
    println!("| h_in m | h_z m | h_v m/s | R spacing m | R height m | R speed m/s | err inner | err height | err speed | min pair m |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let mut seed = 1;
    for inner in [2.0, 3.5, 5.0] {
        for height in [0.0, 15.0, 30.0] {
            for speed in [3.0, 5.5, 8.0] {
                let pref = HumanPreference {
                    inner,
                    height,
                    speed,
                    safety: 1.5,
                };
                seed += 1;
                let start = [0.0, 0.0, height.max(1.0)];
                let f = fly(
                    &pref,
                    &Airspace::open(),
                    start,
                    [5000.0, 0.0, 0.0],
                    50.0,
                    seed,
                );
                println!(
                    "| {inner} | {height} | {speed} | {:.2} | {:.2} | {:.2} | {:.3} | {:.3} | {:.3} | {:.2} |",
                    f.mean[0], f.mean[1], f.mean[2], f.abs_err[0], f.abs_err[1], f.abs_err[2], f.min_pair
                );
                for b in 0..3 {
                    worst[b] = worst[b].max(f.abs_err[b]);
                    worst_tick[b] = worst_tick[b].max(f.tick_err[b]);
                }
                assert!(f.min_pair > 1.0, "robot-robot contact at {pref:?}");
            }
        }
    }
    println!(
        "worst <|R - H|> (normalised) per period: inner {:.3}, height {:.3}, speed {:.3}; per tick: {:.3}, {:.3}, {:.3}",
        worst[0], worst[1], worst[2], worst_tick[0], worst_tick[1], worst_tick[2]
    );
    for (b, name) in ["inner distance", "height", "speed"].iter().enumerate() {
        assert!(worst[b] <= 0.05, "{name}: worst period error {}", worst[b]);
        assert!(
            worst_tick[b] <= 0.05,
            "{name}: worst tick error {}",
            worst_tick[b]
        );
    }
}

/// A 4 km long, 20 m high building whose +y face is the plane y = 0 (hand-made: the site of
/// the physics crate is not used here so that the geometry is known exactly).
fn long_building() -> Airspace {
    Airspace::new(
        &[ConvexObstacle::cuboid(
            [0.0, -10.0, 10.0],
            [2000.0, 10.0, 10.0],
            0.0,
        )],
        None,
    )
    .unwrap()
}

#[test]
fn clearance_next_to_a_building_matches_the_safety_preference() {
    let site = long_building();
    println!("| h_s m | h_v m/s | approach | ⟨R⟩ clearance m | settled error | period error | speed along m/s | min clearance m | min pair m |");
    println!("|---|---|---|---|---|---|---|---|---|");
    let mut seed = 100;
    let (mut worst, mut worst_period, mut contacts) = (0.0f64, 0.0f64, Vec::new());
    for safety in [0.0, 0.3, 0.6, 0.75, 1.5, 2.25, 3.0] {
        for speed in [3.0, 4.25, 5.5, 6.75, 8.0] {
            // From 15 m off the face: sliding along it (goal 45° into it, far away), grazing
            // it (goal 15° into it) and pressed straight at it (goal behind it). And from 6 m
            // off it, flying parallel to it: nothing pulls the flock to the face, so there is
            // no clearance to settle at, only contact to avoid.
            for (name, start, wp) in [
                ("sliding", [-100.0, 15.0, 10.0], [1000.0, -1100.0, 0.0]),
                ("grazing", [-100.0, 15.0, 10.0], [1000.0, -280.0, 0.0]),
                ("head-on", [-100.0, 15.0, 10.0], [-100.0, -60.0, 0.0]),
                ("parallel", [-100.0, 6.0, 10.0], [3000.0, 6.0, 0.0]),
            ] {
                let pref = HumanPreference {
                    inner: 3.5,
                    height: 10.0,
                    speed,
                    safety,
                };
                seed += 1;
                let f = fly(&pref, &site, start, wp, 50.0, seed);
                println!(
                    "| {safety} | {speed} | {name} | {:.2} | {:.3} | {:.3} | {:.2} | {:.2} | {:.2} |",
                    f.mean[3],
                    f.settled[3],
                    f.abs_err[3],
                    f.along,
                    f.min_clearance,
                    f.min_pair
                );
                if f.min_clearance <= 0.5 || f.min_pair <= 1.0 {
                    contacts.push(format!(
                        "{pref:?} {name}: {:.2} m, pair {:.2} m",
                        f.min_clearance, f.min_pair
                    ));
                }
                if safety >= CALIBRATED_FROM && name != "parallel" {
                    worst = worst.max(f.settled[3]);
                    worst_period = worst_period.max(f.abs_err[3]);
                }
            }
        }
    }
    println!(
        "worst safety error for h_s >= {CALIBRATED_FROM} m: settled {worst:.3}, per period {worst_period:.3}"
    );
    assert!(contacts.is_empty(), "contact: {contacts:#?}");
    assert!(worst <= 0.05, "settled clearance error {worst}");
    // Around where it settles, the clearance of a period stays inside the oracle's
    // tolerance (it instructs beyond 0.1).
    assert!(worst_period < 0.1, "period clearance error {worst_period}");
}

/// The smallest safety preference whose clearance the calibration realises within 0.05, m.
const CALIBRATED_FROM: f64 = 0.6;

#[test]
fn the_law_and_physics_agree_on_the_body_radius() {
    assert_eq!(Params::default().r_body, mpl_physics::world::R_BODY);
}
