//! The world's contacts and measures against brute-force geometry on random configurations,
//! the point-mass update law on a hand-computed case, and the exact delay of the shared
//! measurement.

use mpl_physics::neighbours::mean_nearest_brute;
use mpl_physics::point_mass::PointMass;
use mpl_physics::site::{generate, Site, SiteBox};
use mpl_physics::world::{flags, R_BODY};
use mpl_physics::{FlawPreset, World, WorldConfig};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};

fn cfg(robots: usize) -> WorldConfig {
    WorldConfig {
        robots,
        start: [50.0, 50.0, 10.0],
        spacing: 3.0,
        tick_s: 0.05,
        flaws: FlawPreset::airsim(),
        seed: 42,
    }
}

/// Exact signed distance from `p` to box `b` (local frame of the yawed box).
fn box_distance(b: &SiteBox, p: [f64; 3]) -> f64 {
    let (s, c) = b.yaw.sin_cos();
    let (dx, dy) = (p[0] - b.center[0], p[1] - b.center[1]);
    let l = [c * dx + s * dy, -s * dx + c * dy, p[2] - b.center[2]];
    let q: Vec<f64> = (0..3).map(|k| l[k].abs() - b.half_extents[k]).collect();
    let outside = q.iter().map(|v| v.max(0.0).powi(2)).sum::<f64>().sqrt();
    outside + q[0].max(q[1]).max(q[2]).min(0.0)
}

/// A team clustered around a few random centres: some pairs touch, some robots sit in or near
/// buildings, on the ground or outside the site.
fn random_team(rng: &mut impl Rng, site: &Site, n: usize) -> Vec<([f64; 3], [f64; 3])> {
    let centres: Vec<[f64; 3]> = (0..rng.random_range(1..5))
        .map(|_| {
            let b = site.boxes[rng.random_range(0..site.boxes.len())];
            [
                b.center[0] + rng.random_range(-25.0..25.0),
                b.center[1] + rng.random_range(-25.0..25.0),
                rng.random_range(0.0..20.0),
            ]
        })
        .collect();
    (0..n)
        .map(|_| {
            let c = centres[rng.random_range(0..centres.len())];
            let spread = rng.random_range(0.5..12.0);
            let mut p = [
                c[0] + rng.random_range(-spread..spread),
                c[1] + rng.random_range(-spread..spread),
                (c[2] + rng.random_range(-3.0..3.0)).max(0.0),
            ];
            if rng.random_bool(0.05) {
                p[0] = -5.0;
            }
            (p, [0.0; 3])
        })
        .collect()
}

#[test]
fn contacts_and_measures_agree_with_brute_force_on_random_configurations() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
    let mut checked_obstacle = 0;
    for case in 0..150 {
        let site = generate(case % 5);
        let n = rng.random_range(2..200);
        let team = random_team(&mut rng, &site, n);
        let w = World::resume(cfg(n), 0, &team, Some(&site)).unwrap();
        let r_coll = FlawPreset::airsim().r_coll;
        let snaps: Vec<_> = w.snapshots().collect();
        let (mut pairs, mut obstacle, mut ground) = (0u64, 0u64, 0u64);
        let mut clearance = f64::INFINITY;
        for (i, (p, _)) in team.iter().enumerate() {
            let touching = (0..n)
                .any(|j| j != i && (Vector3::from(*p) - Vector3::from(team[j].0)).norm() < r_coll);
            pairs += (i + 1..n)
                .filter(|j| (Vector3::from(*p) - Vector3::from(team[*j].0)).norm() < r_coll)
                .count() as u64;
            let d = site
                .boxes
                .iter()
                .map(|b| box_distance(b, *p))
                .fold(f64::INFINITY, f64::min);
            clearance = clearance.min(d - R_BODY);
            let f = snaps[i].flags;
            assert_eq!(
                f & flags::ROBOT_CONTACT != 0,
                touching,
                "case {case} robot {i}"
            );
            assert_eq!(
                f & flags::OBSTACLE_CONTACT != 0,
                d < R_BODY,
                "case {case} robot {i}: d {d}"
            );
            assert_eq!(
                f & flags::GROUND_CONTACT != 0,
                p[2] <= 0.0,
                "case {case} robot {i}"
            );
            assert_eq!(
                f & flags::OUTSIDE_SITE != 0,
                !site.domain.contains(*p),
                "case {case} robot {i}"
            );
            obstacle += u64::from(d < R_BODY);
            ground += u64::from(p[2] <= 0.0);
        }
        checked_obstacle += obstacle;
        let c = w.collisions();
        assert_eq!(
            (c.robot_robot, c.robot_obstacle, c.robot_ground),
            (pairs, obstacle, ground),
            "case {case}"
        );
        let m = w.measures();
        assert!(
            (m.clearance - clearance).abs() < 1e-9,
            "case {case}: {} vs {clearance}",
            m.clearance
        );
        let xy: Vec<[f64; 2]> = team.iter().map(|(p, _)| [p[0], p[1]]).collect();
        assert!(
            (m.spacing - mean_nearest_brute(&xy)).abs() < 1e-9,
            "case {case}"
        );
    }
    assert!(
        checked_obstacle > 20,
        "the random teams must touch buildings: {checked_obstacle}"
    );
}

#[test]
fn a_pair_entering_contact_counts_once_while_it_stays() {
    let site = Site::open(200.0, [50.0, 50.0, 10.0]);
    let team = [
        ([50.0, 50.0, 10.0], [0.0; 3]),
        ([53.0, 50.0, 10.0], [0.0; 3]),
    ];
    let mut w = World::resume(
        WorldConfig {
            flaws: FlawPreset {
                sigma_out: 0.0,
                gps_sigma: 0.0,
                ..FlawPreset::airsim()
            },
            ..cfg(2)
        },
        0,
        &team,
        Some(&site),
    )
    .unwrap();
    assert_eq!(w.collision_events(), 0);
    // Robot 1 flies into robot 0 at 1 m/s and on through it.
    for _ in 0..120 {
        w.advance(&[[0.0; 3], [-1.0, 0.0, 0.0]]);
    }
    assert_eq!(w.collisions().robot_robot, 1);
}

#[test]
fn the_point_mass_follows_the_update_law_on_a_hand_computed_case() {
    let p = FlawPreset {
        sigma_out: 0.0,
        ..FlawPreset::airsim()
    };
    assert_eq!((p.dt, p.tau, p.tau_z, p.a_max), (0.01, 0.3, 0.3, 6.0));
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let mut m = PointMass {
        pos: Vector3::new(1.0, 2.0, 10.0),
        vel: Vector3::new(1.0, 0.0, 0.0),
        acc: Vector3::zeros(),
    };
    // v_hat = v + gps_v = (1.5, 0, 0); a = (v_d - v_hat) / tau = ((2.1 - 1.5) / 0.3, 0.3 / 0.3,
    // 0) = (2, 1, 0), |a| < a_max; p += v dt (old velocity); v += a dt.
    m.step(
        &Vector3::new(2.1, 0.3, 0.0),
        &Vector3::new(0.5, 0.0, 0.0),
        &p,
        &mut rng,
    );
    let close = |a: Vector3<f64>, b: [f64; 3]| (a - Vector3::from(b)).norm() < 1e-12;
    assert!(close(m.pos, [1.01, 2.0, 10.0]), "{:?}", m.pos);
    assert!(close(m.acc, [2.0, 1.0, 0.0]), "{:?}", m.acc);
    assert!(close(m.vel, [1.02, 0.01, 0.0]), "{:?}", m.vel);
    // Over the limit: a = ((7.5 - 1.5) / 0.3, 0, (2.4 - 0) / 0.3) = (20, 0, 8), |a| = 21.54;
    // scaled to a_max = 6: (5.5709, 0, 2.2283).
    let mut m = PointMass::at(Vector3::new(0.0, 0.0, 10.0));
    m.vel.x = 1.5;
    m.step(
        &Vector3::new(7.5, 0.0, 2.4),
        &Vector3::zeros(),
        &p,
        &mut rng,
    );
    let norm = 20.0f64.hypot(8.0);
    assert!(
        close(m.acc, [20.0 * 6.0 / norm, 0.0, 8.0 * 6.0 / norm]),
        "{:?}",
        m.acc
    );
    assert!(close(
        m.vel,
        [1.5 + 0.01 * 120.0 / norm, 0.0, 0.01 * 48.0 / norm]
    ));
    assert!(close(m.pos, [0.015, 0.0, 10.0]));
}

#[test]
fn neighbours_receive_exactly_the_measurement_of_t_minus_t_del() {
    let c = cfg(4);
    let lag = (c.flaws.t_del / c.tick_s).round() as usize;
    assert_eq!(lag, 2);
    let mut w = World::new(c).unwrap();
    let mut history: Vec<Vec<([f64; 3], [f64; 3])>> = Vec::new();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    for k in 0..100 {
        let snaps: Vec<_> = w.snapshots().collect();
        history.push(snaps.iter().map(|s| (s.meas_pos, s.meas_vel)).collect());
        if k >= lag {
            for (i, s) in snaps.iter().enumerate() {
                assert_eq!(
                    (s.shared_pos, s.shared_vel),
                    history[k - lag][i],
                    "tick {k} robot {i}"
                );
            }
        }
        let cmd: Vec<[f64; 3]> = (0..4)
            .map(|_| {
                [
                    rng.random_range(-3.0..3.0),
                    rng.random_range(-3.0..3.0),
                    0.0,
                ]
            })
            .collect();
        w.advance(&cmd);
    }
}

#[test]
fn a_flight_with_brute_force_sensing_equals_the_grid_flight_bit_for_bit() {
    let site = generate(2);
    let c = WorldConfig {
        robots: 60,
        start: site.start.center,
        ..cfg(60)
    };
    let mut fast = World::on_site(c.clone(), &site).unwrap();
    let mut slow = World::on_site(c, &site).unwrap();
    slow.use_brute_force(true);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
    for k in 0..400 {
        // A drift toward the site's centre with per-robot jitter: the team spreads into the
        // streets and buildings.
        let cmd: Vec<[f64; 3]> = (0..60)
            .map(|_| {
                [
                    (200.0 - site.start.center[0]).signum() * 4.0 + rng.random_range(-2.0..2.0),
                    (200.0 - site.start.center[1]).signum() * 4.0 + rng.random_range(-2.0..2.0),
                    rng.random_range(-0.5..0.5),
                ]
            })
            .collect();
        fast.advance(&cmd);
        slow.advance(&cmd);
        assert_eq!(fast.sensed(), slow.sensed(), "tick {k}");
        assert_eq!(fast.measures(), slow.measures(), "tick {k}");
        assert_eq!(
            fast.snapshots().collect::<Vec<_>>(),
            slow.snapshots().collect::<Vec<_>>(),
            "tick {k}"
        );
    }
    assert_eq!(fast.collisions(), slow.collisions());
    assert!(
        fast.collisions().total() > 0,
        "the flight must touch something"
    );
}
