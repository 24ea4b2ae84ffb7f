//! The rigid-body quadrotor (spec/flocking.md section 5): hover, velocity step response,
//! free fall, ground contact, long random runs, unit quaternion, RK4 convergence order.

use mpl_physics::quadrotor::rigid_body::{self, RigidBodyState};
use mpl_physics::quadrotor::{
    Airframe, QuadrotorFleet, QuadrotorParams, GRAVITY, STEP_RESPONSE_T63_XY, STEP_RESPONSE_T63_Z,
};
use nalgebra::{Vector3, Vector4};
use rand::{Rng, SeedableRng};
use std::hint::black_box;

const TICK: f64 = 0.01;

fn one_at(z: f64) -> QuadrotorFleet {
    QuadrotorFleet::new(&[[10.0, -5.0, z]], &QuadrotorParams::default()).unwrap()
}

fn no_drag() -> QuadrotorParams {
    QuadrotorParams {
        drag_coeff: [0.0; 3],
        rotor_drag_xy: 0.0,
        rotor_drag_z: 0.0,
        ..Default::default()
    }
}

/// Time at which the velocity component `axis` first reaches 63 % of a 1 m/s step in v_d,
/// from hover, interpolated between physics steps; also the velocity after 3 s.
fn step_response(axis: usize) -> (f64, f64) {
    let p = QuadrotorParams::default();
    let mut f = QuadrotorFleet::new(&[[0.0, 0.0, 50.0]], &p).unwrap();
    let mut cmd = [0.0; 3];
    cmd[axis] = 1.0;
    let h = p.step_s();
    let target = 1.0 - (-1.0f64).exp();
    let (mut t, mut prev, mut t63) = (0.0, 0.0, None);
    while t < 3.0 {
        f.advance(&[cmd], h);
        t += h;
        let v = f.velocities().next().unwrap()[axis];
        if t63.is_none() && v >= target {
            t63 = Some(t - h * (v - target) / (v - prev));
        }
        prev = v;
    }
    (t63.expect("never reached 63 %"), prev)
}

#[test]
fn hover_holds_within_a_centimetre_for_ten_seconds() {
    let mut f = one_at(20.0);
    let p0 = f.positions().next().unwrap();
    let mut worst = 0.0f64;
    for _ in 0..(10.0 / TICK) as usize {
        f.advance(&[[0.0; 3]], TICK);
        let p = f.positions().next().unwrap();
        worst = worst.max((Vector3::from(p) - Vector3::from(p0)).norm());
    }
    assert!(worst < 0.01, "drifted {worst} m");
    assert_eq!(f.steps(), 10_000);
    assert!(!f.ground_contacts().next().unwrap());
}

#[test]
fn hover_recovers_from_a_tilted_start_and_stays_near() {
    // A 10° roll disturbance at hover thrust: the controller levels the vehicle; the
    // velocity loop (no position loop) brings it back to rest within a few centimetres.
    let q = nalgebra::UnitQuaternion::from_euler_angles(10f64.to_radians(), 0.0, 0.0);
    let mut s = one_at(20.0).vehicles()[0].state;
    s.att = *q.quaternion();
    let mut f = QuadrotorFleet::from_states(&[s], &QuadrotorParams::default()).unwrap();
    for _ in 0..(10.0 / TICK) as usize {
        f.advance(&[[0.0; 3]], TICK);
    }
    let p = Vector3::from(f.positions().next().unwrap());
    let v = Vector3::from(f.velocities().next().unwrap());
    let tilt = f.attitudes().next().unwrap().angle();
    assert!(v.norm() < 1e-3, "still moving {v}");
    assert!(tilt < 1e-3, "still tilted {tilt}");
    assert!(
        (p - Vector3::new(10.0, -5.0, 20.0)).norm() < 0.1,
        "ended at {p}"
    );
}

#[test]
fn velocity_step_settles_with_the_documented_time_constant() {
    for (axis, documented) in [
        (0, STEP_RESPONSE_T63_XY),
        (1, STEP_RESPONSE_T63_XY),
        (2, STEP_RESPONSE_T63_Z),
    ] {
        let (t63, after_3s) = step_response(axis);
        assert!(
            (t63 - documented).abs() < 0.05 * documented,
            "axis {axis}: measured t63 {t63} s, documented {documented} s"
        );
        assert!(
            (after_3s - 1.0).abs() < 0.01,
            "axis {axis}: settled at {after_3s} m/s"
        );
    }
}

#[test]
fn rotors_off_it_falls_as_g_until_the_ground() {
    let z0 = 20.0;
    let mut f = QuadrotorFleet::new(&[[0.0, 0.0, z0]], &no_drag()).unwrap();
    f.stop_rotors();
    let t_ground = (2.0 * z0 / GRAVITY).sqrt();
    let mut t = 0.0;
    let mut landed_at = None;
    while t < t_ground + 1.0 {
        f.advance_open_loop(&[], TICK);
        t += TICK;
        let z = f.positions().next().unwrap()[2];
        if t < t_ground - TICK {
            let exact = z0 - 0.5 * GRAVITY * t * t;
            assert!((z - exact).abs() < 1e-9, "t {t}: z {z}, exact {exact}");
            let a = f.accelerations().next().unwrap();
            assert!((a[2] + GRAVITY).abs() < 1e-9, "{a:?}");
            assert!(!f.ground_contacts().next().unwrap());
        }
        if landed_at.is_none() && f.ground_contacts().next().unwrap() {
            landed_at = Some(t);
        }
        assert!(z >= 0.0);
    }
    let landed_at = landed_at.expect("never touched the ground");
    assert!(
        (landed_at - t_ground).abs() <= TICK + 1e-9,
        "{landed_at} vs {t_ground}"
    );
    assert_eq!(f.positions().next().unwrap()[2], 0.0);
    assert_eq!(f.velocities().next().unwrap()[2], 0.0);
    assert_eq!(f.ground_events(), 1);
}

#[test]
fn with_drag_a_falling_quadrotor_loses_mechanical_energy() {
    let mut f = one_at(200.0);
    f.stop_rotors();
    f.set_wind([0.0; 3]);
    let energy = |f: &QuadrotorFleet| {
        let p = f.positions().next().unwrap();
        let v = Vector3::from(f.velocities().next().unwrap());
        GRAVITY * p[2] + 0.5 * v.norm_squared()
    };
    let mut e = energy(&f);
    for _ in 0..500 {
        f.advance_open_loop(&[], TICK);
        let now = energy(&f);
        assert!(now <= e + 1e-9, "energy rose from {e} to {now}");
        e = now;
    }
    // Parasitic drag gives a terminal speed sqrt(m g / c_D,z) = 8.1 m/s.
    let vz = f.velocities().next().unwrap()[2];
    assert!((vz + (GRAVITY / 0.15).sqrt()).abs() < 0.05, "vz {vz}");
}

#[test]
fn told_nothing_with_zero_rotor_commands_it_falls() {
    let mut f = one_at(10.0);
    for _ in 0..100 {
        f.advance_open_loop(&[[0.0; 4]], TICK);
    }
    let p = f.positions().next().unwrap();
    assert!(p[2] < 10.0 - 3.0, "z {}", p[2]);
}

#[test]
fn ground_holds_a_vehicle_commanded_down() {
    let mut f = one_at(1.0);
    for _ in 0..300 {
        f.advance(&[[0.0, 0.0, -3.0]], TICK);
        assert!(f.positions().next().unwrap()[2] >= 0.0);
    }
    assert_eq!(f.positions().next().unwrap()[2], 0.0);
    assert!(f.ground_contacts().next().unwrap());
    assert_eq!(f.ground_events(), 1);
    // And it can take off again.
    for _ in 0..300 {
        f.advance(&[[0.0, 0.0, 1.0]], TICK);
    }
    assert!(f.positions().next().unwrap()[2] > 2.0);
    assert!(!f.ground_contacts().next().unwrap());
}

#[test]
fn ten_minutes_of_random_commands_stay_finite_with_unit_quaternions() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let starts = [[0.0, 0.0, 5.0], [5.0, 0.0, 0.0], [0.0, 5.0, 30.0]];
    let mut f = QuadrotorFleet::new(&starts, &QuadrotorParams::default()).unwrap();
    f.set_wind([3.0, -1.0, 0.0]);
    let tick = 0.05;
    let mut cmd = [[0.0; 3]; 3];
    for k in 0..(600.0 / tick) as usize {
        if k % 4 == 0 {
            for c in &mut cmd {
                *c = [
                    rng.random_range(-12.0..12.0),
                    rng.random_range(-12.0..12.0),
                    rng.random_range(-4.0..4.0),
                ];
            }
        }
        f.advance(&cmd, tick);
        for v in f.vehicles() {
            let s = &v.state;
            let all = s
                .pos
                .iter()
                .chain(&s.vel)
                .chain(&s.rate)
                .chain(&s.rotors)
                .chain(s.att.coords.iter());
            assert!(all.copied().all(f64::is_finite), "tick {k}: {s:?}");
            assert!(
                (s.att.norm() - 1.0).abs() < 1e-12,
                "tick {k}: |q| = {}",
                s.att.norm()
            );
            assert!(s.pos.z >= 0.0);
        }
    }
    // Bounded too: nothing spun up or flew away.
    for v in f.vehicles() {
        assert!(
            v.state.vel.norm() < 30.0 && v.state.rate.norm() < 50.0,
            "{v:?}"
        );
    }
}

/// Error of rigid_body::step at step h over 1 s on a smooth tumbling flight (constant
/// unequal rotor commands, drag on, moving through wind), against a step h/16 reference.
fn tumbling(h: f64) -> RigidBodyState {
    let af = Airframe::new(&QuadrotorParams::default()).unwrap();
    let mut s = RigidBodyState::at_rest(Vector3::new(0.0, 0.0, 50.0), 480.0);
    s.vel = Vector3::new(2.0, -1.0, 0.5);
    s.rate = Vector3::new(0.3, -0.2, 0.5);
    let cmd = Vector4::new(520.0, 470.0, 505.0, 490.0);
    let wind = Vector3::new(1.0, 0.5, 0.0);
    for _ in 0..(1.0 / h).round() as usize {
        s = rigid_body::step(&s, h, &af, &cmd, &wind);
    }
    s
}

fn distance(a: &RigidBodyState, b: &RigidBodyState) -> f64 {
    (a.pos - b.pos).norm()
        + (a.vel - b.vel).norm()
        + (a.att.coords - b.att.coords).norm()
        + (a.rate - b.rate).norm()
        + (a.rotors - b.rotors).norm() * 1e-3
}

#[test]
fn rk4_error_falls_sixteenfold_when_the_step_halves() {
    let reference = tumbling(1.0 / 8000.0);
    let errors: Vec<f64> = [250.0, 500.0, 1000.0]
        .iter()
        .map(|hz| distance(&tumbling(1.0 / hz), &reference))
        .collect();
    for w in errors.windows(2) {
        let ratio = w[0] / w[1];
        assert!(
            (ratio - 16.0).abs() < 2.0,
            "errors {errors:?}, ratio {ratio}"
        );
    }
    assert!(errors[2] < 1e-8, "{errors:?}");
}

#[test]
fn bad_parameters_are_refused_with_the_field_named() {
    let p = QuadrotorParams {
        physics_hz: 100,
        ..Default::default()
    };
    let e = QuadrotorFleet::new(&[[0.0; 3]], &p).unwrap_err();
    assert_eq!(
        e.to_string(),
        "quadrotor.physics_hz = 100: allowed 500..=1000"
    );
}

#[test]
fn params_deserialise_with_defaults_for_missing_keys_and_refuse_unknown_ones() {
    use serde::de::value::{Error, MapDeserializer};
    use serde::Deserialize;
    let p = QuadrotorParams::deserialize(MapDeserializer::<_, Error>::new(
        [("mass", 1.5), ("tau_m", 0.03)].into_iter(),
    ))
    .unwrap();
    assert_eq!(p.mass, 1.5);
    assert_eq!(p.tau_m, 0.03);
    assert_eq!(p.arm_length, QuadrotorParams::default().arm_length);
    let e = QuadrotorParams::deserialize(MapDeserializer::<_, Error>::new(
        [("masss", 1.5)].into_iter(),
    ))
    .unwrap_err();
    assert!(e.to_string().contains("masss"), "{e}");
}

#[test]
fn many_vehicles_advance_independently_and_deterministically() {
    let starts: Vec<[f64; 3]> = (0..5).map(|i| [i as f64 * 3.0, 0.0, 10.0]).collect();
    let p = QuadrotorParams::default();
    let mut a = QuadrotorFleet::new(&starts, &p).unwrap();
    let mut b = QuadrotorFleet::new(&starts, &p).unwrap();
    let cmd: Vec<[f64; 3]> = (0..5).map(|i| [i as f64 - 2.0, 1.0, 0.0]).collect();
    for _ in 0..100 {
        a.advance(&cmd, 0.05);
        b.advance(&cmd, 0.05);
    }
    assert_eq!(a.vehicles(), b.vehicles());
    let v: Vec<[f64; 3]> = a.velocities().collect();
    for (i, vi) in v.iter().enumerate() {
        assert!(
            (vi[0] - (i as f64 - 2.0)).abs() < 0.01 && (vi[1] - 1.0).abs() < 0.01,
            "{vi:?}"
        );
    }
}

/// Counts heap allocations made by the current thread (other tests run on other threads).
struct CountingAlloc;

thread_local! {
    static ALLOCATIONS: std::cell::Cell<u64> = const { std::cell::Cell::new(0) };
}

// SAFETY: forwards to the system allocator; the counter is a const-initialised thread local.
unsafe impl std::alloc::GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        unsafe { std::alloc::System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
        unsafe { std::alloc::System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

#[test]
fn advancing_allocates_nothing_on_the_heap() {
    let starts: Vec<[f64; 3]> = (0..20).map(|i| [i as f64 * 3.0, 0.0, 10.0]).collect();
    let mut f = QuadrotorFleet::new(&starts, &QuadrotorParams::default()).unwrap();
    let cmd = vec![[1.0, -0.5, 0.2]; 20];
    f.advance(&cmd, 0.05);
    let before = ALLOCATIONS.with(|c| c.get());
    for _ in 0..100 {
        f.advance(&cmd, 0.05);
        f.advance_open_loop(&[[400.0; 4]; 20], 0.05);
    }
    let after = ALLOCATIONS.with(|c| c.get());
    assert_eq!(
        after - before,
        0,
        "{} allocations in 200 ticks",
        after - before
    );
    // The counter does count: one Vec is one allocation.
    let v = black_box(vec![0u8; 16]);
    assert_eq!(ALLOCATIONS.with(|c| c.get()) - after, 1, "{v:?}");
}

#[test]
fn a_velocity_measurement_error_biases_what_the_controller_tracks() {
    // The controller sees v + e: it settles near v + e = v_d, as the point mass with v̂ (a
    // little above, since its drag feed-forward is computed at the measured velocity too).
    let mut f = one_at(20.0);
    for _ in 0..300 {
        f.advance_measured(&[[1.0, 0.0, 0.0]], &[[0.2, 0.0, -0.1]], TICK);
    }
    let v = f.velocities().next().unwrap();
    assert!(
        (v[0] - 0.8).abs() < 0.03 && (v[2] - 0.1).abs() < 0.03,
        "{v:?}"
    );
    let pm = f.point_masses().next().unwrap();
    assert_eq!(pm.vel, Vector3::from(v));
    assert_eq!(pm.acc, Vector3::from(f.accelerations().next().unwrap()));
}

#[test]
fn non_finite_commands_read_as_zero() {
    let mut f = one_at(20.0);
    f.advance(&[[f64::NAN, f64::INFINITY, 0.0]], TICK);
    f.advance_open_loop(&[[f64::NAN; 4]], TICK);
    assert!(f.positions().next().unwrap().iter().all(|x| x.is_finite()));
}

#[test]
fn the_step_response_is_stable_at_every_allowed_rate_pair() {
    for (physics_hz, control_hz) in [(500, 100), (500, 250), (500, 500), (1000, 100), (1000, 500)] {
        let p = QuadrotorParams {
            physics_hz,
            control_hz,
            ..Default::default()
        };
        let mut f = QuadrotorFleet::new(&[[0.0, 0.0, 50.0]], &p).unwrap();
        let mut peak = 0.0f64;
        for _ in 0..300 {
            f.advance(&[[2.0, 0.0, 0.0]], TICK);
            peak = peak.max(f.velocities().next().unwrap()[0]);
        }
        let v = f.velocities().next().unwrap();
        let rate = f.vehicles()[0].state.rate.norm();
        assert!(
            (v[0] - 2.0).abs() < 0.02 && v[2].abs() < 0.01 && rate < 1e-3,
            "{physics_hz}/{control_hz} Hz: v {v:?}, body rate {rate}"
        );
        assert!(
            peak < 2.0 * 1.1,
            "{physics_hz}/{control_hz} Hz: overshoot to {peak}"
        );
    }
}
