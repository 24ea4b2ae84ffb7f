//! The physics process: owns the truth, publishes `state` every tick and advances with the
//! `command` of that tick (lockstep) or at wall-clock rate (real time).

use std::path::Path;
use std::time::{Duration, Instant};

use mpl_physics::World;
use mpl_physics::{Site, TargetKind};
use mpl_runtime::{Publisher, RunSpec, Runtime, Subscriber, WaitError};
use mpl_schema::{
    Command, Episode, EpisodeKind, Obstacle, ObstacleShape, RobotState, Scene, SourceId, State,
    Topic, Truth,
};
use serde_json::json;

use crate::launch_file::{Loaded, Mode};

/// How long physics waits for the command of a tick before it publishes the state again (a
/// restarted commander then picks it up).
const RESEND_AFTER: Duration = Duration::from_millis(250);

/// What physics publishes: `state` every tick, `scene` once (kept as history).
struct Outputs {
    state: Publisher<State>,
    scene: Publisher<Scene>,
    /// Ticks on which connecting a new `scene` subscriber failed (reported, not fatal: the
    /// next tick tries again).
    scene_connection_errors: u64,
}

fn publish_state(out: &mut Outputs, world: &World) -> anyhow::Result<u64> {
    // The scene was published once; subscribers that joined since get it as history now.
    if out.scene.update_connections().is_err() {
        out.scene_connection_errors += 1;
    }
    let tick = world.tick();
    let ns = out.state.publish(tick, 0, |s| {
        s.sim_time = world.sim_time();
        s.n_robots = world.len() as u32;
        s.collision_events = world.collision_events().min(u64::from(u32::MAX)) as u32;
        s.targets_visited = world.mission().visited_mask();
        for (dst, r) in s.robots.iter_mut().zip(world.snapshots()) {
            *dst = RobotState {
                pos: r.pos,
                vel: r.vel,
                meas_pos: r.meas_pos,
                meas_vel: r.meas_vel,
                shared_pos: r.shared_pos,
                shared_vel: r.shared_vel,
                flags: r.flags,
                reserved: 0,
            };
        }
        (s.behaviour, s.features) = world.sensed();
    })?;
    Ok(ns)
}

// Every site the physics accepts fits the `scene` message.
const _: () = assert!(mpl_physics::site::MAX_BOXES <= mpl_schema::MAX_OBSTACLES);
const _: () = assert!(mpl_physics::site::MAX_TARGETS <= mpl_schema::MAX_TARGETS);

/// Fills the `scene` message from the site (unused slots zeroed).
pub fn fill_scene(site: &Site, s: &mut Scene) {
    let d = &site.domain;
    s.bounds = [d.lower[0], d.lower[1], d.upper[0], d.upper[1]];
    s.start = site.start.center;
    s.n_obstacles = site.boxes.len() as u32;
    s.n_targets = site.targets.len() as u32;
    s.obstacles.fill(Obstacle::default());
    for (dst, b) in s.obstacles.iter_mut().zip(&site.boxes) {
        *dst = Obstacle {
            center: b.center,
            half_extents: b.half_extents,
            yaw: b.yaw,
            shape: ObstacleShape::Box as u32,
            reserved: 0,
        };
    }
    s.targets.fill(mpl_schema::Target::default());
    for (dst, t) in s.targets.iter_mut().zip(&site.targets) {
        *dst = mpl_schema::Target {
            pos: t.pos,
            kind: match t.kind {
                TargetKind::Victim => mpl_schema::TargetKind::Victim as u32,
                TargetKind::Fire => mpl_schema::TargetKind::Fire as u32,
            },
            reserved: 0,
        };
    }
}

/// Copies a command's desired velocities into the held set (robots it does not mention keep
/// their last command).
fn hold(v_d: &mut [[f64; 3]], command: &[[f64; 3]]) {
    for (dst, src) in v_d.iter_mut().zip(command) {
        *dst = *src;
    }
}

/// Counters reported at exit.
#[derive(Default)]
struct Counters {
    commands: u64,
    resent: u64,
    deadline_misses: u64,
    finished: bool,
}

/// Runs the episode, then writes the physics report.
pub fn run(loaded: &Loaded, spec: &RunSpec, run_dir: &Path) -> anyhow::Result<()> {
    let f = &loaded.file;
    let mut world = crate::pipeline::world(loaded)?;
    let ticks = *f.run.ticks.get_ref();
    let mut rt = Runtime::new(spec, SourceId::Physics, "physics")?;
    // The site, once, before ready: the topic keeps it as history for late joiners.
    let mut scene = rt.publisher::<Scene>(Topic::Scene)?;
    scene.publish(world.tick(), 0, |s| fill_scene(&loaded.site, s))?;
    let mut states = Outputs {
        state: rt.publisher::<State>(Topic::State)?,
        scene,
        scene_connection_errors: 0,
    };
    let mut peers = LockstepPeers {
        commands: rt.subscriber::<Command>(Topic::Command)?,
        commander: loaded.has("flocking"),
        truths: if loaded.has("oracle") {
            Some(rt.subscriber::<Truth>(Topic::Truth)?)
        } else {
            None
        },
    };
    let mut episodes = rt.subscriber::<Episode>(Topic::Episode)?;
    rt.ready()?;
    let mut c = Counters::default();
    let started = Instant::now();
    let result = (|| -> anyhow::Result<()> {
        if *f.run.series.get_ref() {
            return series(
                loaded,
                run_dir,
                &mut rt,
                &mut world,
                &mut states,
                &mut peers,
                &mut episodes,
                &mut c,
            );
        }
        // The launcher starts the episode once every service is ready.
        match rt.wait_for(&mut episodes, None, |e| e.kind == EpisodeKind::Start as u32) {
            Ok(_) => {}
            Err(WaitError::Shutdown) => return Ok(()),
            Err(e) => return Err(e.into()),
        }
        match f.run.mode {
            Mode::Lockstep => lockstep(
                &mut rt,
                &mut world,
                &mut states,
                &mut peers,
                crate::pipeline::Horizon::of(loaded),
                &mut c,
            ),
            Mode::Realtime => realtime(
                &mut rt,
                &mut world,
                &mut states,
                &mut peers.commands,
                ticks,
                *f.run.tick_s.get_ref() / *f.run.speed.get_ref(),
                &mut c,
            ),
        }
    })();
    let wall = started.elapsed().as_secs_f64();
    rt.missed_deadlines(c.deadline_misses);
    rt.write_latency(run_dir)?;
    let final_state = crate::pipeline::final_state_json(&world);
    crate::run_dir::write_json(
        &crate::run_dir::service_report(run_dir, "physics"),
        &json!({
            "service": "physics",
            "finished": c.finished,
            "ticks": world.tick(),
            "sim_time": world.sim_time(),
            "wall_s": wall,
            "collision_events": world.collision_events(),
            "commands_received": c.commands,
            "command_invalid_dropped": peers.commands.stats().invalid,
            "states_resent": c.resent,
            "deadline_misses": c.deadline_misses,
            "scene_connection_errors": states.scene_connection_errors,
            "mission": crate::pipeline::mission_json(&world),
            "final_state": final_state,
        }),
    )?;
    result
}

/// Waits for the message of tick `k` on `sub`, publishing the state of `k` again whenever
/// `RESEND_AFTER` passes without it (a restarted peer then picks it up). `None`: stop.
fn await_tick<T: mpl_schema::Message>(
    rt: &mut Runtime,
    sub: &mut Subscriber<T>,
    k: u64,
    states: &mut Outputs,
    world: &World,
    c: &mut Counters,
) -> anyhow::Result<Option<mpl_runtime::Received<T>>> {
    loop {
        match rt.wait_tick(sub, k, Some(RESEND_AFTER)) {
            Ok(m) => return Ok(Some(m)),
            Err(WaitError::Timeout { .. }) => {
                publish_state(states, world)?;
                c.resent += 1;
            }
            Err(WaitError::Shutdown) => return Ok(None),
            Err(e) => return Err(e.into()),
        }
    }
}

/// The lockstep peers physics waits for every tick: flocking's command, the oracle's truth.
struct LockstepPeers {
    commands: Subscriber<Command>,
    commander: bool,
    truths: Option<Subscriber<Truth>>,
}

fn lockstep(
    rt: &mut Runtime,
    world: &mut World,
    states: &mut Outputs,
    peers: &mut LockstepPeers,
    horizon: crate::pipeline::Horizon,
    c: &mut Counters,
) -> anyhow::Result<()> {
    let mut v_d = vec![[0.0; 3]; world.len()];
    while horizon.running(world) {
        let k = world.tick();
        publish_state(states, world)?;
        if peers.commander {
            let Some(cmd) = await_tick(rt, &mut peers.commands, k, states, world, c)? else {
                return Ok(());
            };
            c.commands += 1;
            hold(&mut v_d, cmd.active());
        }
        if let Some(truths) = &mut peers.truths {
            // The oracle must see every state: physics moves on only once it has.
            if await_tick(rt, truths, k, states, world, c)?.is_none() {
                return Ok(());
            }
        }
        world.advance(&v_d);
        rt.tick_done()?;
    }
    // The final state, so every subscriber sees where the run ended.
    publish_state(states, world)?;
    c.finished = true;
    Ok(())
}

/// A series of missions (`run.series`, `mpl eval`): every new episode start flies `ticks`
/// ticks from the launch file's initial conditions; after the final state has been answered
/// the mission's report goes to `services/missions/<n>.json` (the director waits for it); an
/// episode stop ends the series.
#[allow(clippy::too_many_arguments)]
fn series(
    loaded: &Loaded,
    run_dir: &Path,
    rt: &mut Runtime,
    world: &mut World,
    states: &mut Outputs,
    peers: &mut LockstepPeers,
    episodes: &mut Subscriber<Episode>,
    c: &mut Counters,
) -> anyhow::Result<()> {
    let horizon = crate::pipeline::Horizon::of(loaded);
    let mut tracker = super::EpisodeTracker::default();
    let dir = crate::run_dir::missions_dir(run_dir);
    std::fs::create_dir_all(&dir)?;
    for n in 0.. {
        let e = match rt.wait_for(episodes, None, |e| {
            e.kind == EpisodeKind::Stop as u32 || tracker.is_new_start(e)
        }) {
            Ok(e) => e,
            Err(WaitError::Shutdown) => return Ok(()),
            Err(e) => return Err(e.into()),
        };
        if e.kind == EpisodeKind::Stop as u32 {
            c.finished = true;
            return Ok(());
        }
        if n > 0 {
            *world = crate::pipeline::world(loaded)?;
        }
        let user = String::from_utf8_lossy(mpl_schema::trim_nul(&e.user_id)).into_owned();
        let (user_index, seed, method) = (e.user_index, e.seed, e.method);
        drop(e);
        lockstep(rt, world, states, peers, horizon, c)?;
        if !c.finished {
            return Ok(());
        }
        c.finished = false;
        // Every stage answers the final state before the next mission may start.
        let k = world.tick();
        if peers.commander && await_tick(rt, &mut peers.commands, k, states, world, c)?.is_none() {
            return Ok(());
        }
        if let Some(truths) = &mut peers.truths {
            if await_tick(rt, truths, k, states, world, c)?.is_none() {
                return Ok(());
            }
        }
        crate::run_dir::write_json(
            &crate::run_dir::mission_report(run_dir, n),
            &json!({
                "mission": n, "user": user, "user_index": user_index, "seed": seed,
                "method": method, "ticks": k, "sim_time": world.sim_time(),
                "outcome": crate::pipeline::mission_json(world),
                "final_state": crate::pipeline::final_state_json(world),
            }),
        )?;
    }
    Ok(())
}

fn realtime(
    rt: &mut Runtime,
    world: &mut World,
    states: &mut Outputs,
    commands: &mut Subscriber<Command>,
    ticks: u64,
    period_s: f64,
    c: &mut Counters,
) -> anyhow::Result<()> {
    let period = Duration::from_secs_f64(period_s);
    let mut v_d = vec![[0.0; 3]; world.len()];
    let mut deadline = Instant::now();
    while world.tick() < ticks {
        if rt.stop_requested() {
            return Ok(());
        }
        publish_state(states, world)?;
        deadline += period;
        let now = Instant::now();
        if now > deadline + period / 2 {
            // More than half a period late: count it and do not try to catch up in a burst.
            c.deadline_misses += 1;
            deadline = now;
        } else if deadline > now {
            std::thread::sleep(deadline - now);
        }
        // The newest command wins; without one the last is held (zero-order hold).
        if let Some(cmd) = commands.latest()? {
            c.commands += 1;
            hold(&mut v_d, cmd.active());
        }
        world.advance(&v_d);
        rt.tick_done()?;
    }
    publish_state(states, world)?;
    c.finished = true;
    Ok(())
}
