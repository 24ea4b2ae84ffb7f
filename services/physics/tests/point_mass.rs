//! The point-mass agent model against spec/flocking.md section 4 on hand-computed cases,
//! and the delay line returning exactly the state of t − t_del.

use mpl_physics::delay::DelayLine;
use mpl_physics::point_mass::PointMass;
use mpl_physics::{FlawPreset, World, WorldConfig};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

fn quiet() -> FlawPreset {
    FlawPreset {
        sigma_out: 0.0,
        ..FlawPreset::airsim()
    }
}

fn close(a: Vector3<f64>, b: [f64; 3]) -> bool {
    (a - Vector3::from(b)).norm() < 1e-12
}

#[test]
fn one_step_matches_the_update_law_by_hand() {
    // dt = 0.01, τ = τ_z = 0.3, a_max = 6.
    // p = (1, 2, 10), v = (1, 0, 0), v_d = (2, 1, 0.3), GPS velocity error (0.1, −0.2, 0):
    // p ← p + v dt = (1.01, 2, 10); v̂ = (1.1, −0.2, 0); a = (v_d − v̂)/τ = (3, 4, 1),
    // |a| = 5.10 < 6; v ← v + a dt = (1.03, 0.04, 0.01).
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut m = PointMass {
        pos: Vector3::new(1.0, 2.0, 10.0),
        vel: Vector3::new(1.0, 0.0, 0.0),
        acc: Vector3::zeros(),
    };
    m.step(
        &Vector3::new(2.0, 1.0, 0.3),
        &Vector3::new(0.1, -0.2, 0.0),
        &quiet(),
        &mut rng,
    );
    assert!(close(m.pos, [1.01, 2.0, 10.0]), "{}", m.pos);
    assert!(close(m.acc, [3.0, 4.0, 1.0]), "{}", m.acc);
    assert!(close(m.vel, [1.03, 0.04, 0.01]), "{}", m.vel);
}

#[test]
fn the_acceleration_limit_keeps_the_direction() {
    // From rest, v_d = (1.8, 2.4, 0): a = (6, 8, 0), |a| = 10 > 6 → a = (3.6, 4.8, 0);
    // v ← (0.036, 0.048, 0); p unchanged (old velocity was zero).
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut m = PointMass::at(Vector3::new(0.0, 0.0, 5.0));
    m.step(
        &Vector3::new(1.8, 2.4, 0.0),
        &Vector3::zeros(),
        &quiet(),
        &mut rng,
    );
    assert!(close(m.acc, [3.6, 4.8, 0.0]), "{}", m.acc);
    assert!(close(m.vel, [0.036, 0.048, 0.0]), "{}", m.vel);
    assert_eq!(m.pos, Vector3::new(0.0, 0.0, 5.0));
}

#[test]
fn outer_noise_is_sqrt_2_sigma_dt_times_a_normal_draw_in_xy_only() {
    // σ_out = 0.05, dt = 0.01: kick = sqrt(2 · 0.05 · 0.01) = sqrt(0.001) per axis; the same
    // seed reproduces the draws (x first, then y).
    let p = FlawPreset::airsim();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut twin = ChaCha8Rng::seed_from_u64(11);
    let mut m = PointMass::at(Vector3::new(0.0, 0.0, 5.0));
    m.vel = Vector3::new(1.0, 0.0, 0.0);
    m.step(
        &Vector3::new(1.0, 0.0, 0.0),
        &Vector3::zeros(),
        &p,
        &mut rng,
    );
    let (nx, ny): (f64, f64) = (twin.sample(StandardNormal), twin.sample(StandardNormal));
    let kick = 0.001f64.sqrt();
    assert!((m.vel.x - (1.0 + kick * nx)).abs() < 1e-15, "{}", m.vel);
    assert!((m.vel.y - kick * ny).abs() < 1e-15, "{}", m.vel);
    assert_eq!(m.vel.z, 0.0);
    assert_eq!(m.pos, Vector3::new(0.01, 0.0, 5.0));
}

#[test]
fn the_ground_clamps_position_and_downward_velocity() {
    // p_z = 0.005, v_z = −1: p_z ← −0.005 → 0; v_z ← −1 + (1/0.3)(0.01) < 0 → 0.
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut m = PointMass::at(Vector3::new(0.0, 0.0, 0.005));
    m.vel.z = -1.0;
    m.step(&Vector3::zeros(), &Vector3::zeros(), &quiet(), &mut rng);
    assert_eq!(m.pos.z, 0.0);
    assert_eq!(m.vel.z, 0.0);
}

#[test]
fn the_delay_line_returns_exactly_the_state_of_t_minus_t_del() {
    for preset in [FlawPreset::airsim(), FlawPreset::paper()] {
        let tick = preset.t_upd;
        let delay = (preset.t_del / tick).round() as usize;
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut m = PointMass::at(Vector3::new(0.0, 0.0, 10.0));
        let mut history = vec![m];
        let mut line = DelayLine::new(delay, m);
        for k in 1..200usize {
            let v_d = Vector3::new((k as f64 * 0.1).sin(), 1.0, 0.0);
            for _ in 0..preset.substeps(tick) {
                m.step(&v_d, &Vector3::zeros(), &preset, &mut rng);
            }
            history.push(m);
            let old = *line.push(m);
            // Before the line has filled it holds the initial state.
            let expected = history[k.saturating_sub(delay)];
            assert_eq!(old, expected, "k {k}, delay {delay} ticks");
            assert_eq!(*line.oldest(), expected);
        }
    }
}

#[test]
fn neighbours_receive_exactly_the_true_state_t_del_ago_without_gps_error() {
    let cfg = WorldConfig {
        robots: 3,
        start: [50.0, 50.0, 10.0],
        spacing: 5.0,
        tick_s: 0.05,
        flaws: FlawPreset {
            gps_sigma: 0.0,
            ..FlawPreset::airsim()
        },
        seed: 9,
    };
    let delay = (cfg.flaws.t_del / cfg.tick_s).round() as usize;
    let mut w = World::new(cfg).unwrap();
    let mut history = vec![w.snapshots().map(|s| (s.pos, s.vel)).collect::<Vec<_>>()];
    for k in 1..100usize {
        let v_d = [[1.0, (k as f64 * 0.2).cos(), 0.0]; 3];
        w.advance(&v_d);
        history.push(w.snapshots().map(|s| (s.pos, s.vel)).collect());
        let then = &history[k.saturating_sub(delay)];
        for (i, s) in w.snapshots().enumerate() {
            assert_eq!((s.shared_pos, s.shared_vel), then[i], "tick {k}, robot {i}");
        }
    }
}
