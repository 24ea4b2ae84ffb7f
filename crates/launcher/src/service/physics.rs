//! The physics process: owns the truth, publishes `state` every tick and advances with the
//! `command` of that tick (lockstep) or at wall-clock rate (real time).

use std::path::Path;
use std::time::{Duration, Instant};

use mpl_nodes::physics::{fill_scene, final_state_json, hold_command, mission_json, Horizon};
use mpl_oracle::PeriodClock;
use mpl_physics::World;
use mpl_runtime::{ObserverGate, Publisher, RunSpec, Runtime, Subscriber, WaitError};
use mpl_schema::{Command, Episode, EpisodeKind, Instruction, Scene, State, Topic, Truth};
use serde_json::json;

use mpl_config::launch_file::{Loaded, Mode};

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
    /// When the first state went out: the pipeline's rate counts from here, not from the
    /// start-up of the services.
    first_state: Option<Instant>,
    /// Lockstep with observers: a state goes out only once they have kept up.
    gate: Option<ObserverGate>,
    /// On several hosts: episode announcements after the start, each answered with the scene
    /// again (a service restarted on another host needs it, and the tunnel keeps no history
    /// for it), with the site to fill it from.
    rejoin: Option<(Subscriber<Episode>, std::sync::Arc<mpl_physics::Site>)>,
}

/// Lockstep: publishes the state of the tick once every observer has taken enough of the
/// earlier ones (back-pressure, so that they lose nothing). False: a stop was requested.
fn publish_state_admitted(
    rt: &mut Runtime,
    out: &mut Outputs,
    world: &World,
) -> anyhow::Result<bool> {
    if let Some(gate) = &mut out.gate {
        if !gate.admit(rt, out.state.sent())? {
            return Ok(false);
        }
    }
    publish_state(out, world)?;
    Ok(true)
}

fn publish_state(out: &mut Outputs, world: &World) -> anyhow::Result<u64> {
    // The scene was published once; subscribers that joined since get it as history now.
    if out.scene.update_connections().is_err() {
        out.scene_connection_errors += 1;
    }
    if let Some((episodes, site)) = &mut out.rejoin {
        let mut again = false;
        while let Some(e) = episodes.try_recv()? {
            again |= e.kind == EpisodeKind::Start as u32;
        }
        if again {
            out.scene
                .publish(world.tick(), 0, |s| fill_scene(site, s))?;
        }
    }
    let tick = world.tick();
    out.first_state.get_or_insert_with(Instant::now);
    let ns = out
        .state
        .publish(tick, 0, |s| mpl_nodes::physics::fill_state(world, s))?;
    Ok(ns)
}

/// Counters reported at exit.
#[derive(Default)]
struct Counters {
    commands: u64,
    resent: u64,
    deadline_misses: u64,
    /// Real time: ticks advanced without a new command (the last one held).
    held_ticks: u64,
    /// The tick a restarted physics resumed at (its journal replayed), if it was restarted.
    resumed_at: Option<u64>,
    finished: bool,
}

/// The held commands and the journal they go to before every advance (None: not kept).
struct Hold {
    v_d: Vec<[f64; 3]>,
    journal: Option<super::journal::Journal>,
    record: Vec<f64>,
}

impl Hold {
    /// Advances `world` one tick with the held commands, journalled first.
    fn advance(&mut self, world: &mut World) -> anyhow::Result<()> {
        if let Some(j) = &mut self.journal {
            self.record.clear();
            self.record.push(world.tick() as f64);
            self.record.extend(self.v_d.iter().flatten());
            j.append(&self.record)?;
        }
        world.advance(&self.v_d);
        Ok(())
    }
}

/// Opens the journal of a physics that may be restarted (not in a series: each mission starts
/// anew) and replays what a predecessor journalled, so `world` resumes at the tick it reached.
fn resume(
    loaded: &Loaded,
    run_dir: &Path,
    world: &mut World,
    c: &mut Counters,
) -> anyhow::Result<Hold> {
    let n = world.len();
    let mut hold = Hold {
        v_d: vec![[0.0; 3]; n],
        journal: None,
        record: Vec::with_capacity(1 + 3 * n),
    };
    if !super::journal::kept(loaded, "physics") {
        return Ok(hold);
    }
    let path = super::journal::path(run_dir, "physics");
    let (journal, records) = super::journal::Journal::open(&path, 1 + 3 * n)?;
    for r in &records {
        if r[0] != world.tick() as f64 {
            anyhow::bail!(
                "{}: record of tick {} where tick {} was expected; remove the file",
                path.display(),
                r[0],
                world.tick()
            );
        }
        for (dst, v) in hold.v_d.iter_mut().zip(r[1..].chunks_exact(3)) {
            *dst = [v[0], v[1], v[2]];
        }
        world.advance(&hold.v_d);
    }
    if !records.is_empty() {
        c.resumed_at = Some(world.tick());
        tracing::info!(
            tick = world.tick(),
            "resumed from the journal of a previous physics"
        );
    }
    hold.journal = Some(journal);
    Ok(hold)
}

/// Runs the episode, then writes the physics report.
pub fn run(loaded: &Loaded, spec: &RunSpec, run_dir: &Path) -> anyhow::Result<()> {
    let f = &loaded.file;
    let mut world = loaded.world()?;
    let mut rt = super::runtime(spec, "physics")?;
    // The site, once, before ready: the topic keeps it as history for late joiners. On
    // several hosts, once the episode starts instead: a tunnel relays a message only to the
    // subscribers that exist then (it keeps no history for later ones), and by then every
    // service of every host is subscribed.
    let mut scene = rt.publisher::<Scene>(Topic::Scene)?;
    let several_hosts = std::env::var_os(crate::hosts::HOST_VAR).is_some();
    if !several_hosts {
        scene.publish(world.tick(), 0, |s| fill_scene(&loaded.site, s))?;
    }
    let mut states = Outputs {
        state: super::state_publisher(&rt, loaded)?,
        scene,
        scene_connection_errors: 0,
        first_state: None,
        gate: match (f.run.mode, loaded.acknowledgers()) {
            (Mode::Lockstep, observers) if !observers.is_empty() => {
                Some(ObserverGate::new(&rt, &observers)?)
            }
            _ => None,
        },
        rejoin: match several_hosts && !*f.run.series.get_ref() {
            true => Some((
                rt.subscriber_unwoken::<Episode>(Topic::Episode)?,
                std::sync::Arc::clone(&loaded.site),
            )),
            false => None,
        },
    };
    let mut peers = LockstepPeers {
        commands: rt.subscriber::<Command>(Topic::Command)?,
        commander: loaded.publisher_of(Topic::Command).is_some(),
        truths: if loaded.publisher_of(Topic::Truth).is_some() {
            Some(rt.subscriber::<Truth>(Topic::Truth)?)
        } else {
            None
        },
        person: match loaded.publisher_of(Topic::Instruction) {
            Some("console") if f.run.mode == Mode::Lockstep => Some((
                rt.subscriber::<Instruction>(Topic::Instruction)?,
                PeriodClock::new(*f.oracle.period_ticks.get_ref()),
            )),
            _ => None,
        },
    };
    let mut episodes = rt.subscriber::<Episode>(Topic::Episode)?;
    let mut c = Counters::default();
    let mut hold = resume(loaded, run_dir, &mut world, &mut c)?;
    rt.ready()?;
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
                &mut hold,
                &mut c,
            );
        }
        // The launcher starts the episode once every service is ready.
        match rt.wait_for(&mut episodes, None, |e| e.kind == EpisodeKind::Start as u32) {
            Ok(_) => {}
            Err(WaitError::Shutdown) => return Ok(()),
            Err(e) => return Err(e.into()),
        }
        if several_hosts {
            states
                .scene
                .publish(world.tick(), 0, |s| fill_scene(&loaded.site, s))?;
            // Announcements from now on are for a service restarted elsewhere.
            if let Some((e, _)) = &mut states.rejoin {
                while e.try_recv()?.is_some() {}
            }
        }
        match f.run.mode {
            Mode::Lockstep => lockstep(
                &mut rt,
                &mut world,
                &mut states,
                &mut peers,
                loaded.horizon(),
                &mut hold,
                &mut c,
            ),
            Mode::Realtime => realtime(
                &mut rt,
                &mut world,
                &mut states,
                &mut peers.commands,
                loaded,
                &mut hold,
                &mut c,
            ),
        }
    })();
    let wall = started.elapsed().as_secs_f64();
    let flying = states.first_state.map(|t| t.elapsed().as_secs_f64());
    rt.missed_deadlines(c.deadline_misses);
    rt.write_latency(run_dir)?;
    let final_state = final_state_json(&world);
    mpl_config::run_dir::write_json(
        &mpl_config::run_dir::service_report(run_dir, "physics"),
        &json!({
            "service": "physics",
            "finished": c.finished,
            "ticks": world.tick(),
            "sim_time": world.sim_time(),
            "wall_s": wall,
            "flying_s": flying,
            "collision_events": world.collision_events(),
            "commands_received": c.commands,
            "command_invalid_dropped": peers.commands.stats().invalid,
            "states_resent": c.resent,
            "deadline_misses": c.deadline_misses,
            "held_command_ticks": c.held_ticks,
            "resumed_at_tick": c.resumed_at,
            "scene_connection_errors": states.scene_connection_errors,
            "observer_gate": states.gate.as_ref().map(|g| {
                let s = g.stats();
                json!({"waits": s.waits, "waited_s": s.waited_s, "dropped": s.dropped})
            }),
            "mission": mission_json(&world),
            "final_state": final_state,
        }),
    )?;
    result
}

/// Waits for the message of tick `k` on `sub`, publishing the state of `k` again whenever
/// `resend` passes without it (a restarted peer then picks it up; [`RESEND_AFTER`], longer for
/// a person's answer). `None`: stop.
fn await_tick<T: mpl_schema::Message>(
    rt: &mut Runtime,
    sub: &mut Subscriber<T>,
    k: u64,
    states: &mut Outputs,
    world: &World,
    c: &mut Counters,
    resend: Duration,
) -> anyhow::Result<Option<mpl_runtime::Received<T>>> {
    loop {
        match rt.wait_tick(sub, k, Some(resend)) {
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

/// The lockstep peers physics waits for every tick: flocking's command, the oracle's truth;
/// and at the end of every instruction period the console's instruction (a person's answer).
struct LockstepPeers {
    commands: Subscriber<Command>,
    commander: bool,
    truths: Option<Subscriber<Truth>>,
    /// The console's instructions and the period, when a person supervises.
    person: Option<(Subscriber<Instruction>, PeriodClock)>,
}

/// How often a state is sent again while a person answers (a restarted console picks it up).
const RESEND_TO_PERSON: Duration = Duration::from_secs(2);

/// What the lockstep peers answered to the state of a tick.
enum Answered {
    /// Both answered: flocking's command, if a commander runs.
    Tick(Option<mpl_runtime::Received<Command>>),
    /// A stop was requested while waiting.
    Stop,
}

/// Waits for the answers to the state of tick `k`: the oracle's truth first (it usually
/// comes last: the oracle journals before it answers, so physics then finds the command
/// queued and sleeps once per tick), then the command.
fn await_answers(
    rt: &mut Runtime,
    peers: &mut LockstepPeers,
    k: u64,
    states: &mut Outputs,
    world: &World,
    c: &mut Counters,
) -> anyhow::Result<Answered> {
    if let Some(truths) = &mut peers.truths {
        // The oracle must see every state: physics moves on only once it has.
        if await_tick(rt, truths, k, states, world, c, RESEND_AFTER)?.is_none() {
            return Ok(Answered::Stop);
        }
    }
    if let Some((instructions, clock)) = &mut peers.person {
        // The person's answer of a period that ends with this state, before the next one.
        if clock.is_last_tick(k)
            && await_tick(rt, instructions, k, states, world, c, RESEND_TO_PERSON)?.is_none()
        {
            return Ok(Answered::Stop);
        }
    }
    if !peers.commander {
        return Ok(Answered::Tick(None));
    }
    Ok(
        match await_tick(rt, &mut peers.commands, k, states, world, c, RESEND_AFTER)? {
            Some(cmd) => Answered::Tick(Some(cmd)),
            None => Answered::Stop,
        },
    )
}

fn lockstep(
    rt: &mut Runtime,
    world: &mut World,
    states: &mut Outputs,
    peers: &mut LockstepPeers,
    horizon: Horizon,
    hold: &mut Hold,
    c: &mut Counters,
) -> anyhow::Result<()> {
    while horizon.running(world) {
        let k = world.tick();
        if !publish_state_admitted(rt, states, world)? {
            return Ok(());
        }
        match await_answers(rt, peers, k, states, world, c)? {
            Answered::Stop => return Ok(()),
            Answered::Tick(Some(cmd)) => {
                c.commands += 1;
                hold_command(&mut hold.v_d, cmd.active());
            }
            Answered::Tick(None) => {}
        }
        hold.advance(world)?;
        rt.tick_done()?;
    }
    // The final state, so every subscriber sees where the run ended.
    if !publish_state_admitted(rt, states, world)? {
        return Ok(());
    }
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
    hold: &mut Hold,
    c: &mut Counters,
) -> anyhow::Result<()> {
    let horizon = loaded.horizon();
    let mut tracker = super::EpisodeTracker::default();
    let dir = mpl_config::run_dir::missions_dir(run_dir);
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
            *world = loaded.world()?;
            hold.v_d.iter_mut().for_each(|v| *v = [0.0; 3]);
        }
        let user = String::from_utf8_lossy(mpl_schema::trim_nul(&e.user_id)).into_owned();
        let (user_index, seed, method) = (e.user_index, e.seed, e.method);
        let notice = e.header.seq;
        drop(e);
        // The observers keep a file per mission: they first take the notice (and with it
        // everything of the mission before).
        if let Some(gate) = &mut states.gate {
            if !gate.admit_mission(rt, notice)? {
                return Ok(());
            }
        }
        lockstep(rt, world, states, peers, horizon, hold, c)?;
        if !c.finished {
            return Ok(());
        }
        c.finished = false;
        // Every stage answers the final state before the next mission may start.
        let k = world.tick();
        if let Answered::Stop = await_answers(rt, peers, k, states, world, c)? {
            return Ok(());
        }
        mpl_config::run_dir::write_json(
            &mpl_config::run_dir::mission_report(run_dir, n),
            &json!({
                "mission": n, "user": user, "user_index": user_index, "seed": seed,
                "method": method, "ticks": k, "sim_time": world.sim_time(),
                "outcome": mission_json(world),
                "final_state": final_state_json(world),
            }),
        )?;
    }
    Ok(())
}

/// Real time: `run.ticks` ticks at `run.tick_s / run.speed` of wall time each, with the newest
/// command of each tick.
fn realtime(
    rt: &mut Runtime,
    world: &mut World,
    states: &mut Outputs,
    commands: &mut Subscriber<Command>,
    loaded: &Loaded,
    hold: &mut Hold,
    c: &mut Counters,
) -> anyhow::Result<()> {
    let run = &loaded.file.run;
    let ticks = *run.ticks.get_ref();
    let period = Duration::from_secs_f64(*run.tick_s.get_ref() / *run.speed.get_ref());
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
        } else {
            // In slices, heartbeating: a slow run (long ticks, low speed) is not a hung one.
            rt.sleep_until(deadline)?;
        }
        // The newest command wins; without one the last is held (zero-order hold).
        match commands.latest()? {
            Some(cmd) => {
                c.commands += 1;
                hold_command(&mut hold.v_d, cmd.active());
            }
            None => c.held_ticks += 1,
        }
        hold.advance(world)?;
        rt.tick_done()?;
    }
    publish_state(states, world)?;
    c.finished = true;
    Ok(())
}
