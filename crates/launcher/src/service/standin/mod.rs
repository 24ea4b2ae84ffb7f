//! The replayer that stands in for physics (`mpl service physics` when the launch file has a
//! `[replay]` section): publishes the recorded topics tick by tick and, in lockstep, waits for
//! the live services' outputs of each tick as physics does; compares what they publish with
//! the recording.

mod order;

use std::collections::{BTreeMap, HashMap};
use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::Context;
use mpl_runtime::{ObserverGate, Publisher, RunSpec, Runtime, Subscriber, WaitError};
use mpl_schema::{
    layout::fnv1a64, Command, Episode, EpisodeKind, Header, Instruction, Message, Plan, Preference,
    Scene, State, Topic, Truth,
};
use serde_json::json;

use mpl_config::launch_file::{Loaded, Mode};
use mpl_nodes::physics::fill_scene;
use mpl_record::Recording;
use order::TickOrder;

/// Bytes of the header that starts every message (stamps differ in a replay).
const HEADER: usize = core::mem::size_of::<Header>();

/// Publishes raw recorded payloads of one topic.
trait Out {
    fn send(&mut self, tick: u64, data: &[u8]) -> anyhow::Result<()>;
    /// Connects subscribers that joined since (a topic with history hands it to them).
    fn connect(&mut self) {}
}

impl<T: Message> Out for Publisher<T> {
    fn send(&mut self, tick: u64, data: &[u8]) -> anyhow::Result<()> {
        anyhow::ensure!(
            data.len() == core::mem::size_of::<T>(),
            "a recorded message of {} bytes is not a {}",
            data.len(),
            T::TYPE_NAME
        );
        self.publish(tick, 0, |m| {
            // SAFETY: `T: Message` is plain old data made of numbers only, for which every bit
            // pattern is a valid value, and `data` has exactly its size.
            unsafe {
                core::ptr::copy_nonoverlapping(
                    data.as_ptr(),
                    (m as *mut T).cast::<u8>(),
                    data.len(),
                );
            }
        })?;
        Ok(())
    }

    fn connect(&mut self) {
        let _ = self.update_connections();
    }
}

/// A live service's output topic: waited for (lockstep) and compared with the recording.
trait Live {
    /// Waits for the message of `tick`; returns the hash of its payload, `None` on stop.
    fn wait_tick(
        &mut self,
        rt: &mut Runtime,
        tick: u64,
        limit: Option<Duration>,
    ) -> anyhow::Result<Option<u64>>;
    /// Everything queued: (tick, payload hash).
    fn drain(&mut self) -> anyhow::Result<Vec<(u64, u64)>>;
}

fn payload_hash(bytes: &[u8]) -> u64 {
    fnv1a64(&bytes[HEADER.min(bytes.len())..])
}

impl<T: Message> Live for Subscriber<T> {
    fn wait_tick(
        &mut self,
        rt: &mut Runtime,
        tick: u64,
        limit: Option<Duration>,
    ) -> anyhow::Result<Option<u64>> {
        match rt.wait_tick(self, tick, limit) {
            Ok(m) => Ok(Some(payload_hash(m.bytes()))),
            Err(WaitError::Shutdown | WaitError::Timeout { .. }) => Ok(None),
            Err(e) => Err(e.into()),
        }
    }

    fn drain(&mut self) -> anyhow::Result<Vec<(u64, u64)>> {
        let mut out = Vec::new();
        while let Some(m) = self.try_recv()? {
            out.push((m.header().tick, payload_hash(m.bytes())));
        }
        Ok(out)
    }
}

fn publisher(rt: &Runtime, loaded: &Loaded, t: Topic) -> anyhow::Result<Box<dyn Out>> {
    Ok(match t {
        Topic::Scene => Box::new(rt.publisher::<Scene>(t)?),
        Topic::State => Box::new(super::state_publisher(rt, loaded)?),
        Topic::Plan => Box::new(rt.publisher::<Plan>(t)?),
        Topic::Command => Box::new(rt.publisher::<Command>(t)?),
        Topic::Instruction => Box::new(rt.publisher::<Instruction>(t)?),
        Topic::Preference => Box::new(rt.publisher::<Preference>(t)?),
        Topic::Truth => Box::new(rt.publisher::<Truth>(t)?),
        Topic::Episode | Topic::Health | Topic::Observed => {
            anyhow::bail!("{} is never replayed", t.name())
        }
    })
}

fn live(rt: &Runtime, t: Topic) -> anyhow::Result<Box<dyn Live>> {
    let depth = mpl_runtime::settings(t).max_buffer;
    Ok(match t {
        Topic::Plan => Box::new(rt.subscriber_with_buffer::<Plan>(t, depth)?),
        Topic::Command => Box::new(rt.subscriber_with_buffer::<Command>(t, depth)?),
        Topic::Instruction => Box::new(rt.subscriber_with_buffer::<Instruction>(t, depth)?),
        Topic::Preference => Box::new(rt.subscriber_with_buffer::<Preference>(t, depth)?),
        Topic::Truth => Box::new(rt.subscriber_with_buffer::<Truth>(t, depth)?),
        _ => anyhow::bail!("{} is not a live output", t.name()),
    })
}

/// Per topic: live messages that equal the recorded one of their tick, that differ, and that
/// have no recorded counterpart.
#[derive(Default)]
struct Comparison {
    expected: HashMap<(Topic, u64), u64>,
    equal: BTreeMap<Topic, u64>,
    differ: BTreeMap<Topic, u64>,
    unrecorded: BTreeMap<Topic, u64>,
}

impl Comparison {
    fn check(&mut self, topic: Topic, tick: u64, hash: u64) {
        let slot = match self.expected.remove(&(topic, tick)) {
            Some(h) if h == hash => &mut self.equal,
            Some(_) => &mut self.differ,
            None => &mut self.unrecorded,
        };
        *slot.entry(topic).or_default() += 1;
    }

    fn report(&self, live: &[Topic]) -> serde_json::Value {
        let per = |t: &Topic| {
            json!({
                "equal": self.equal.get(t).copied().unwrap_or(0),
                "differ": self.differ.get(t).copied().unwrap_or(0),
                "unrecorded": self.unrecorded.get(t).copied().unwrap_or(0),
                "missing": self.expected.keys().filter(|(x, _)| x == t).count(),
            })
        };
        serde_json::Value::Object(
            live.iter()
                .map(|t| (t.name().to_string(), per(t)))
                .collect(),
        )
    }
}

/// The last replayed state, decoded for the report.
fn final_state(bytes: &[u8]) -> Option<(serde_json::Value, f64, u32, u64)> {
    if bytes.len() != core::mem::size_of::<State>() {
        return None;
    }
    let mut st = Box::new(core::mem::MaybeUninit::<State>::uninit());
    // SAFETY: `State` is plain old data of numbers (every bit pattern is valid) and `bytes`
    // has exactly its size, so the copy initialises all of it.
    let st: Box<State> = unsafe {
        core::ptr::copy_nonoverlapping(bytes.as_ptr(), st.as_mut_ptr().cast::<u8>(), bytes.len());
        Box::from_raw(Box::into_raw(st).cast::<State>())
    };
    let robots = st
        .active()
        .iter()
        .map(|r| json!({"pos": r.pos, "vel": r.vel}))
        .collect();
    Some((robots, st.sim_time, st.collision_events, st.header.tick))
}

/// Replays the recording of `[replay]`, then writes the physics report (with a `replay` part).
pub fn run(loaded: &Loaded, spec: &RunSpec, run_dir: &Path) -> anyhow::Result<()> {
    let r = loaded.file.replay.as_ref().context("no [replay] section")?;
    let file = loaded.base_dir.join(r.file.get_ref());
    let rec = Recording::open(&file)?;
    let topics: Vec<Topic> = r
        .topics
        .iter()
        .filter_map(|t| Topic::from_name(t.get_ref()))
        .collect();
    // What the live services (all but the stand-in) publish.
    let live_topics: Vec<Topic> = loaded
        .order
        .iter()
        .filter(|s| *s != "physics")
        .flat_map(|s| loaded.outputs_of(s))
        .filter(|t| !topics.contains(t))
        .collect();
    let mut rt = super::runtime(spec, "physics")?;
    let mut outs: BTreeMap<Topic, Box<dyn Out>> = BTreeMap::new();
    for t in &topics {
        outs.insert(*t, publisher(&rt, loaded, *t)?);
    }
    let mut lives: BTreeMap<Topic, Box<dyn Live>> = BTreeMap::new();
    for t in &live_topics {
        lives.insert(*t, live(&rt, *t)?);
    }
    // Physics publishes the scene; when it is not replayed (`--only state`), the stand-in
    // publishes the launch file's site as physics does, once, kept as history.
    let scene_from_launch = !topics.contains(&Topic::Scene);
    let mut scene = None;
    if scene_from_launch {
        let mut p = rt.publisher::<Scene>(Topic::Scene)?;
        p.publish(0, 0, |s| fill_scene(&loaded.site, s))?;
        scene = Some(p);
    }
    let mut episodes = rt.subscriber::<Episode>(Topic::Episode)?;
    let f = &loaded.file;
    let lockstep = f.run.mode == Mode::Lockstep;
    // The replay's own observers lose nothing either: a state goes out once they kept up.
    let observers = loaded.acknowledgers();
    let mut gate = if lockstep && !observers.is_empty() {
        Some(ObserverGate::new(&rt, &observers)?)
    } else {
        None
    };
    rt.ready()?;
    let period =
        (r.speed > 0.0).then(|| Duration::from_secs_f64(*f.run.tick_s.get_ref() / r.speed));
    let mut cmp = Comparison::default();
    for m in rec.messages() {
        if live_topics.contains(&m.topic) {
            cmp.expected
                .insert((m.topic, m.tick), payload_hash(&m.data));
        }
    }
    let started = Instant::now();
    let mut last_state: Vec<u8> = Vec::new();
    let (mut states, mut gaps, mut commands) = (0u64, 0u64, 0u64);
    let mut prev_tick: Option<u64> = None;
    let result = (|| -> anyhow::Result<bool> {
        match rt.wait_for(&mut episodes, None, |e| e.kind == EpisodeKind::Start as u32) {
            Ok(_) => {}
            Err(WaitError::Shutdown) => return Ok(false),
            Err(e) => return Err(e.into()),
        }
        let mut pending_wait: Option<u64> = None;
        let mut deferred: Vec<mpl_record::Recorded> = Vec::new();
        let mut order = TickOrder::new(rec.messages().filter(|m| topics.contains(&m.topic)));
        let t0 = Instant::now();
        let mut first_tick = None;
        loop {
            let next = order.next();
            // A new state (or the end): first the live answers to the previous one.
            if let (Some(k), true) = (
                pending_wait,
                next.as_ref().is_none_or(|m| m.topic == Topic::State),
            ) {
                pending_wait = None;
                if lockstep && k < *f.run.ticks.get_ref() {
                    for t in [Topic::Command, Topic::Truth] {
                        if let Some(l) = lives.get_mut(&t) {
                            match l.wait_tick(&mut rt, k, None)? {
                                Some(h) => {
                                    cmp.check(t, k, h);
                                    commands += u64::from(t == Topic::Command);
                                }
                                None => return Ok(false),
                            }
                        }
                    }
                }
                for (t, l) in lives.iter_mut() {
                    for (tick, h) in l.drain()? {
                        cmp.check(*t, tick, h);
                        commands += u64::from(*t == Topic::Command);
                    }
                }
                // The supervisor's instruction of k came after the stages' answers to state k
                // (the learner took it before state k + 1, not with state k).
                for d in deferred.drain(..) {
                    if let Some(out) = outs.get_mut(&Topic::Instruction) {
                        out.send(d.tick, &d.data)?;
                    }
                }
            }
            let Some(m) = next else { break };
            if lockstep && m.topic == Topic::Instruction {
                deferred.push(m);
                continue;
            }
            if m.topic == Topic::State {
                if let Some(p) = prev_tick {
                    gaps += m.tick.saturating_sub(p + 1);
                }
                prev_tick = Some(m.tick);
                let k0 = *first_tick.get_or_insert(m.tick);
                if let Some(p) = period {
                    let due = t0 + p * u32::try_from(m.tick - k0).unwrap_or(u32::MAX);
                    // In slices, heartbeating: a slow replay is not a hung one.
                    rt.sleep_until(due)?;
                }
                if rt.stop_requested() {
                    return Ok(false);
                }
                // The state publisher's sequence numbers count the states sent.
                if let Some(g) = gate.as_mut() {
                    if !g.admit(&mut rt, states)? {
                        return Ok(false);
                    }
                }
                states += 1;
                pending_wait = Some(m.tick);
            }
            if m.topic == Topic::State {
                // Late subscribers (a restarted planner) get the scene as history.
                if let Some(p) = scene.as_mut() {
                    let _ = p.update_connections();
                }
                if let Some(out) = outs.get_mut(&Topic::Scene) {
                    out.connect();
                }
            }
            if let Some(out) = outs.get_mut(&m.topic) {
                out.send(m.tick, &m.data)?;
            }
            if m.topic == Topic::State {
                last_state = m.data;
                rt.tick_done()?;
            }
        }
        // The live services' answers to the final state (the original pipeline's too).
        let end = Instant::now() + Duration::from_millis(500);
        while Instant::now() < end && !cmp.expected.is_empty() {
            for (t, l) in lives.iter_mut() {
                for (tick, h) in l.drain()? {
                    cmp.check(*t, tick, h);
                }
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        Ok(true)
    })();
    let ended = *result.as_ref().unwrap_or(&false);
    let (robots, sim_time, collisions, tick) =
        final_state(&last_state).unwrap_or((json!([]), 0.0, 0, 0));
    let finished = ended && tick == *f.run.ticks.get_ref();
    let end = rec.end();
    let damage = end
        .damage
        .as_ref()
        .map(|d| json!({"kind": d.kind.name(), "detail": d.detail}));
    mpl_config::run_dir::write_json(
        &mpl_config::run_dir::service_report(run_dir, "physics"),
        &json!({
            "service": "physics",
            "finished": finished,
            "ticks": tick,
            "sim_time": sim_time,
            "wall_s": started.elapsed().as_secs_f64(),
            "collision_events": collisions,
            "commands_received": commands,
            "final_state": robots,
            "replay": {
                "file": file,
                "recorded_run": rec.run_id(),
                "topics": topics.iter().map(|t| t.name()).collect::<Vec<_>>(),
                "states": states,
                "state_gaps": gaps,
                "complete": gaps == 0 && finished && damage.is_none(),
                "scene": if scene_from_launch { "launch file" } else { "recording" },
                "recording_end": {
                    "last_state_tick": end.last_state_tick,
                    "states": end.states,
                    "damage": damage,
                },
                "live": cmp.report(&live_topics),
            },
            "observer_gate": gate.as_ref().map(|g| {
                let s = g.stats();
                json!({"waits": s.waits, "waited_s": s.waited_s, "dropped": s.dropped})
            }),
        }),
    )?;
    result.map(|_| ())
}
