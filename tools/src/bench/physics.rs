//! `mpl bench physics`: point-mass physics + sensing on a generated site, agent-steps per CPU
//! second (one agent advanced by one dt = 0.01 s) for N = 5, 100, 1000 on one thread, with the
//! grids (the physics as it runs) and with O(N²) brute-force sensing (the baseline) in the
//! same run.

use mpl_physics::{site, FlawPreset, World, WorldConfig};
use rand::{Rng, SeedableRng};

/// CPU time of the calling thread, s.
fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; the clock id is a constant Linux supports.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// One measured case.
struct Case {
    robots: usize,
    sensing: &'static str,
    ticks: u64,
    agent_steps: f64,
    cpu_s: f64,
    wall_s: f64,
    checksum: f64,
}

/// Flies `robots` point masses over the site for `ticks` control ticks, sensing R and I every
/// tick as the physics service does.
fn fly(site: &site::Site, robots: usize, ticks: u64, brute: bool) -> anyhow::Result<Case> {
    let cfg = WorldConfig {
        robots,
        start: site.start.center,
        spacing: match robots > 100 {
            true => super::pipeline::LARGE_TEAM_SPACING,
            false => 4.0,
        },
        tick_s: 0.05,
        flaws: FlawPreset::airsim(),
        seed: 1,
    };
    let substeps = cfg.flaws.substeps(cfg.tick_s) as f64;
    let mut world = World::on_site(cfg, site)?;
    world.use_brute_force(brute);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(robots as u64);
    // Each robot chases its own point on a 120 m circle about the site's centre (phases
    // jittered), so the team leaves the plaza and loops through the streets and buildings.
    let phase: Vec<f64> = (0..robots).map(|_| rng.random_range(-0.3..0.3)).collect();
    let omega = 3.0 / 120.0;
    let mut v_d = vec![[0.0; 3]; robots];
    let mut checksum = 0.0;
    let (cpu0, wall0) = (thread_cpu_s(), std::time::Instant::now());
    for _ in 0..ticks {
        let t = world.sim_time();
        for ((v, r), ph) in v_d.iter_mut().zip(world.robots()).zip(&phase) {
            let a = omega * t + ph;
            let goal = [200.0 + 120.0 * a.cos(), 200.0 + 120.0 * a.sin()];
            let (dx, dy) = (goal[0] - r.pos.x, goal[1] - r.pos.y);
            let k = 4.0 / dx.hypot(dy).max(4.0);
            *v = [dx * k, dy * k, 10.0 - r.pos.z];
        }
        world.advance(&v_d);
        let (r, f) = world.sensed();
        checksum += r[0] + f[11];
    }
    let (cpu, wall) = (thread_cpu_s() - cpu0, wall0.elapsed().as_secs_f64());
    Ok(Case {
        robots,
        sensing: if brute { "brute-force" } else { "grid" },
        ticks,
        agent_steps: robots as f64 * ticks as f64 * substeps,
        cpu_s: cpu,
        wall_s: wall,
        checksum,
    })
}

/// Runs the benchmark; `scale` multiplies the ticks of every case.
pub fn run(scale: f64, site_seed: u64) -> anyhow::Result<i32> {
    anyhow::ensure!(
        scale.is_finite() && scale > 0.0 && scale <= 100.0,
        "--scale {scale} is out of range; allowed (0, 100]"
    );
    let site = site::generate(site_seed);
    println!(
        "site seed {site_seed}: {} obstacle pieces, {} targets; one thread; dt = 0.01 s, 5 substeps per 0.05 s tick",
        site.boxes.len(),
        site.targets.len()
    );
    let mut rows = Vec::new();
    for (robots, ticks) in [(5usize, 20_000u64), (100, 2_000), (1000, 200)] {
        let ticks = ((ticks as f64 * scale).round() as u64).max(1);
        let grid = fly(&site, robots, ticks, false)?;
        let brute = fly(&site, robots, ticks, true)?;
        // Same flight, same figures: the baseline computes the same sensing.
        anyhow::ensure!(
            grid.checksum == brute.checksum,
            "grid and brute-force sensing disagree at N = {robots}"
        );
        for c in [grid, brute] {
            println!(
                "{}",
                serde_json::json!({
                    "robots": c.robots, "sensing": c.sensing, "ticks": c.ticks,
                    "agent_steps": c.agent_steps, "cpu_s": c.cpu_s, "wall_s": c.wall_s,
                    "agent_steps_per_cpu_s": c.agent_steps / c.cpu_s,
                })
            );
            rows.push(c);
        }
    }
    println!(
        "\n| N | sensing | ticks | agent-steps/CPU s | agent-steps/wall s | ratio to brute force |"
    );
    println!("|---|---|---|---|---|---|");
    for pair in rows.chunks(2) {
        let base = pair[1].agent_steps / pair[1].cpu_s;
        for c in pair {
            let rate = c.agent_steps / c.cpu_s;
            println!(
                "| {} | {} | {} | {:.3} M | {:.3} M | {:.2}x |",
                c.robots,
                c.sensing,
                c.ticks,
                rate / 1e6,
                c.agent_steps / c.wall_s / 1e6,
                rate / base
            );
        }
    }
    Ok(0)
}
