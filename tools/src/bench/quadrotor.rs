//! `mpl bench quadrotor`: rigid-body quadrotor vehicle-steps/s at 1 kHz on one thread
//! (RK4 + geometric controller at 500 Hz + ground contact), beside the point-mass model's
//! agent-steps/s measured in the same run (its own step, dt = 0.01 s, AirSim-like flaws).

use std::hint::black_box;
use std::time::Instant;

use mpl_physics::point_mass::PointMass;
use mpl_physics::quadrotor::{QuadrotorFleet, QuadrotorParams};
use mpl_physics::FlawPreset;
use nalgebra::Vector3;
use rand::SeedableRng;
use serde_json::json;

/// Wall clock and this thread's CPU clock, s.
#[derive(Clone, Copy)]
struct Clocks {
    wall: Instant,
    cpu: f64,
}

fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec through a valid pointer.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc == 0 {
        ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
    } else {
        f64::NAN
    }
}

impl Clocks {
    fn start() -> Self {
        Self {
            wall: Instant::now(),
            cpu: thread_cpu_s(),
        }
    }

    /// Steps per wall second and per CPU second of this thread.
    fn rates(&self, steps: u64) -> Rate {
        Rate {
            wall: steps as f64 / self.wall.elapsed().as_secs_f64(),
            cpu: steps as f64 / (thread_cpu_s() - self.cpu),
        }
    }
}

/// A throughput per wall second and per thread-CPU second.
#[derive(Clone, Copy)]
struct Rate {
    wall: f64,
    cpu: f64,
}

/// RotorPy's figure quoted in issue #3 (not measured here), vehicle-steps/s.
const ROTORPY_ANCHOR: f64 = 300.0;

/// Control tick the World would use, s.
const TICK_S: f64 = 0.05;

fn starts(n: usize) -> Vec<[f64; 3]> {
    (0..n)
        .map(|i| [(i % 10) as f64 * 5.0, (i / 10) as f64 * 5.0, 20.0])
        .collect()
}

/// Desired velocities of tick `k`: a different smooth pattern per vehicle.
fn commands(k: usize, n: usize, out: &mut [[f64; 3]]) {
    for (i, c) in out.iter_mut().enumerate().take(n) {
        let t = k as f64 * TICK_S + i as f64;
        *c = [
            3.0 * (0.5 * t).sin(),
            3.0 * (0.3 * t).cos(),
            0.5 * (0.2 * t).sin(),
        ];
    }
}

/// Quadrotor vehicle-steps/s for `n` vehicles over about `budget` vehicle-steps.
fn quadrotor(n: usize, budget: u64) -> anyhow::Result<(Rate, f64)> {
    let p = QuadrotorParams::default();
    let mut fleet = QuadrotorFleet::new(&starts(n), &p)?;
    let mut cmd = vec![[0.0; 3]; n];
    let per_tick = (fleet.substeps(TICK_S) * n) as u64;
    let ticks = budget.div_ceil(per_tick).max(1) as usize;
    commands(0, n, &mut cmd);
    fleet.advance(&cmd, TICK_S); // warm-up
    let t0 = Clocks::start();
    for k in 1..=ticks {
        commands(k, n, &mut cmd);
        fleet.advance(black_box(&cmd), TICK_S);
    }
    let rate = t0.rates(ticks as u64 * per_tick);
    let check: f64 = fleet.positions().map(|p| p[0] + p[1] + p[2]).sum();
    Ok((rate, black_box(check)))
}

/// Point-mass agent-steps/s for `n` agents over about `budget` agent-steps.
fn point_mass(n: usize, budget: u64) -> (Rate, f64) {
    let p = FlawPreset::airsim();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let mut agents: Vec<PointMass> = starts(n)
        .iter()
        .map(|s| PointMass::at(Vector3::from(*s)))
        .collect();
    let mut cmd = vec![[0.0; 3]; n];
    let per_tick = (p.substeps(TICK_S) * n) as u64;
    let ticks = budget.div_ceil(per_tick).max(1) as usize;
    let err = Vector3::zeros();
    let t0 = Clocks::start();
    for k in 1..=ticks {
        commands(k, n, &mut cmd);
        for _ in 0..p.substeps(TICK_S) {
            for (a, c) in agents.iter_mut().zip(black_box(&cmd)) {
                a.step(&Vector3::from(*c), &err, &p, &mut rng);
            }
        }
    }
    let rate = t0.rates(ticks as u64 * per_tick);
    let check: f64 = agents.iter().map(|a| a.pos.sum()).sum();
    (rate, black_box(check))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn median_rate(v: &[Rate]) -> Rate {
    Rate {
        wall: median(v.iter().map(|r| r.wall).collect()),
        cpu: median(v.iter().map(|r| r.cpu).collect()),
    }
}

/// Runs the benchmark: `reps` repetitions of about `steps` vehicle-steps per case.
pub fn run(steps: u64, reps: usize) -> anyhow::Result<i32> {
    let reps = reps.max(1);
    let mut rows = Vec::new();
    for n in [1usize, 5, 100] {
        let mut q = Vec::new();
        let mut pm = Vec::new();
        for _ in 0..reps {
            q.push(quadrotor(n, steps)?.0);
            pm.push(point_mass(n, steps).0);
        }
        let (q, pm) = (median_rate(&q), median_rate(&pm));
        println!(
            "{}",
            json!({"event": "throughput", "n": n,
                   "quadrotor_vehicle_steps_per_s": q.wall, "quadrotor_vehicle_steps_per_cpu_s": q.cpu,
                   "point_mass_agent_steps_per_s": pm.wall, "point_mass_agent_steps_per_cpu_s": pm.cpu,
                   "physics_hz": 1000, "control_hz": 500, "reps": reps, "steps_per_rep": steps,
                   "threads": 1})
        );
        rows.push((n, q, pm));
    }
    println!(
        "\n| N | quadrotor steps/s (1 kHz RK4), wall / CPU | point-mass steps/s, wall / CPU | point-mass / quadrotor (CPU) | quadrotor (CPU) / RotorPy anchor 300 (quoted) |\n|---|---|---|---|---|"
    );
    for (n, q, pm) in rows {
        println!(
            "| {n} | {:.3e} / {:.3e} | {:.3e} / {:.3e} | {:.1}x | {:.0}x |",
            q.wall,
            q.cpu,
            pm.wall,
            pm.cpu,
            pm.cpu / q.cpu,
            q.cpu / ROTORPY_ANCHOR
        );
    }
    Ok(0)
}
