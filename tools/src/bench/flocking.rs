//! `mpl bench flocking`: one control update of the whole law (all terms, 200 buildings, site
//! walls) for N = 5, 100, 1000, with the neighbour grid and with the brute-force search that
//! the tests use as the oracle (the baseline), on one core.

use std::time::Instant;

use mpl_flocking::{
    desired_velocities, Airspace, ConvexObstacle, Goal, HumanPreference, Kinematics, Params, Search,
};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// 200 yawed boxes over the 400 m × 400 m site, seeded.
fn site(rng: &mut ChaCha8Rng) -> anyhow::Result<Airspace> {
    let pieces: Vec<ConvexObstacle> = (0..200)
        .map(|_| {
            ConvexObstacle::cuboid(
                [
                    rng.random_range(0.0..400.0),
                    rng.random_range(0.0..400.0),
                    10.0,
                ],
                [
                    rng.random_range(3.0..12.0),
                    rng.random_range(3.0..12.0),
                    10.0,
                ],
                rng.random_range(0.0..std::f64::consts::PI),
            )
        })
        .collect();
    Ok(Airspace::new(&pieces, Some([0.0, 0.0, 400.0, 400.0]))?)
}

/// N agents on a square grid of 3.5 m around the site centre, flying at ~5 m/s.
fn team(n: usize, rng: &mut ChaCha8Rng) -> Vec<Kinematics> {
    let side = (n as f64).sqrt().ceil() as usize;
    (0..n)
        .map(|i| Kinematics {
            pos: Vector3::new(
                200.0 + 3.5 * (i % side) as f64 - 1.75 * side as f64 + rng.random_range(-0.3..0.3),
                200.0 + 3.5 * (i / side) as f64 - 1.75 * side as f64 + rng.random_range(-0.3..0.3),
                10.0,
            ),
            vel: Vector3::new(
                5.0 + rng.random_range(-0.5..0.5),
                rng.random_range(-0.5..0.5),
                0.0,
            ),
        })
        .collect()
}

fn time_update(
    own: &[Kinematics],
    site: &Airspace,
    search: Search,
    reps: usize,
) -> (f64, Vec<Vector3<f64>>) {
    let pref = HumanPreference::default();
    let params = Params::default();
    let goal = Some(Goal::stop_at(Vector3::new(390.0, 390.0, 10.0)));
    let mut best = f64::INFINITY;
    let mut out = Vec::new();
    for _ in 0..reps {
        let t = Instant::now();
        out = desired_velocities(own, own, goal, &pref, site, &params, search);
        best = best.min(t.elapsed().as_secs_f64());
    }
    (best, out)
}

/// Runs the benchmark and prints one JSON line per N.
pub fn run(reps: usize) -> anyhow::Result<i32> {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let site = site(&mut rng)?;
    for n in [5usize, 100, 1000] {
        let own = team(n, &mut rng);
        let (grid, a) = time_update(&own, &site, Search::Grid, reps);
        let brute_reps = if n >= 1000 { reps.min(20) } else { reps };
        let (brute, b) = time_update(&own, &site, Search::BruteForce, brute_reps);
        anyhow::ensure!(a == b, "grid and brute force disagree at N = {n}");
        println!(
            "{}",
            serde_json::json!({
                "n": n,
                "buildings": 200,
                "grid_update_ms": grid * 1e3,
                "grid_agent_updates_per_s": n as f64 / grid,
                "brute_force_update_ms": brute * 1e3,
                "brute_force_agent_updates_per_s": n as f64 / brute,
                "speedup": brute / grid,
                "reps": reps,
                "statistic": "fastest of reps, wall clock, one thread",
            })
        );
    }
    Ok(0)
}
