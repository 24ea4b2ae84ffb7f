//! The liveness rule: a run whose ticks stop (lockstep), or a stage whose readers receive only
//! invalid messages from it (both modes), is stopped, naming the stage, the topic and how many
//! invalid messages were dropped. Heartbeats alone cannot tell: every stage still beats while
//! it waits for a message that never comes valid.
//!
//! The bound is `2 × run.heartbeat_timeout_s` (10 s by default): a stage may stay silent for
//! `heartbeat_timeout_s` before it counts as hung, so a healthy tick never takes longer than
//! that, and twice that leaves room for the one slow stage of a tick (a plan) on top; a paced
//! run (a replay at `--speed 0.01`, say) gets at least three of its ticks.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use mpl_config::launch_file::Loaded;
use mpl_schema::{Topic, TOPIC_COUNT};

use crate::child::{Phase, Supervised};

/// Why the liveness rule stopped a run (written to `summary.json` as `stuck`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Stall {
    /// The message of the run's failure.
    pub why: String,
    /// `no_tick` (lockstep: no tick completed within the bound) or `only_invalid` (a topic's
    /// readers received only invalid messages for the bound).
    pub rule: &'static str,
    /// The stage that is stuck (the topic's publisher), when known.
    pub stage: Option<String>,
    /// The topic it is stuck on, when known.
    pub topic: Option<&'static str>,
    /// Invalid messages of that topic dropped, per reading service, during the run.
    pub invalid_dropped: BTreeMap<String, u64>,
    /// Physics' tick when the run was stopped.
    pub physics_tick: u64,
    /// The bound, seconds (`2 × run.heartbeat_timeout_s`).
    pub bound_s: f64,
}

/// A run of invalid messages on one (reader, topic): since when no valid one came, and when
/// the last invalid one was seen.
#[derive(Debug, Clone, Copy)]
struct Streak {
    valid: u64,
    invalid: u64,
    since: Option<Instant>,
    last_drop: Option<Instant>,
}

impl Streak {
    /// No streak: the counters of service `s` on topic `i` as they are now.
    fn fresh(s: &Supervised, i: usize) -> Self {
        Self {
            valid: s.received[i],
            invalid: s.invalid[i],
            since: None,
            last_drop: None,
        }
    }

    /// A streak that has lasted `bound` and still goes on (an invalid message within the last
    /// half of it: a reader that dropped one message and then heard nothing is not stuck on
    /// invalid ones).
    fn broken(&self, now: Instant, bound: Duration) -> bool {
        let lasted = self.since.is_some_and(|t| now.duration_since(t) >= bound);
        let recent = self
            .last_drop
            .is_some_and(|t| now.duration_since(t) < bound / 2);
        lasted && recent
    }
}

/// Watches the health counters of a run's services for the liveness rule.
pub struct Liveness {
    lockstep: bool,
    bound: Duration,
    physics_tick: Option<u64>,
    progress: Instant,
    /// Invalid messages per service (in the launch order) and topic when the last tick
    /// completed.
    invalid_at_progress: Vec<[u64; TOPIC_COUNT]>,
    /// The streak of invalid messages per service and topic.
    streaks: Vec<[Streak; TOPIC_COUNT]>,
}

/// `2 × run.heartbeat_timeout_s`: how long a run may go without a tick (lockstep), and a
/// topic's readers without a valid message while they drop invalid ones; at least three
/// ticks of a paced run (`run.tick_s / run.speed`, a slowed replay say).
pub fn bound(loaded: &Loaded) -> Duration {
    let r = &loaded.file.run;
    let paced_tick = *r.tick_s.get_ref() / *r.speed.get_ref();
    Duration::from_secs_f64((2.0 * *r.heartbeat_timeout_s.get_ref()).max(3.0 * paced_tick))
}

impl Liveness {
    /// The watch of a run about to start its first episode.
    pub fn new(loaded: &Loaded) -> Self {
        Self {
            lockstep: loaded.file.run.mode == mpl_config::launch_file::Mode::Lockstep,
            bound: bound(loaded),
            physics_tick: None,
            progress: Instant::now(),
            invalid_at_progress: Vec::new(),
            streaks: Vec::new(),
        }
    }

    /// Called every supervision round with the services' latest health: the stall, if the
    /// rule is broken.
    pub fn check(&mut self, loaded: &Loaded, services: &[Supervised]) -> Option<Stall> {
        let now = Instant::now();
        self.update_streaks(services, now);
        if let Some(stall) = self.only_invalid(loaded, services, now) {
            return Some(stall);
        }
        self.no_tick(loaded, services, now)
    }

    fn update_streaks(&mut self, services: &[Supervised], now: Instant) {
        if self.streaks.len() != services.len() {
            self.streaks = services
                .iter()
                .map(|s| std::array::from_fn(|i| Streak::fresh(s, i)))
                .collect();
        }
        for (s, streaks) in services.iter().zip(&mut self.streaks) {
            for (i, st) in streaks.iter_mut().enumerate() {
                let (valid, invalid) = (s.received[i], s.invalid[i]);
                let fresh = Streak::fresh(s, i);
                // A valid message (or a restarted process, whose counters start again) ends
                // the streak.
                if valid != st.valid || invalid < st.invalid || s.phase != Phase::Ready {
                    *st = fresh;
                } else if invalid > st.invalid {
                    st.since.get_or_insert(now);
                    st.last_drop = Some(now);
                    st.invalid = invalid;
                }
            }
        }
    }

    /// Physics' tick, for the messages.
    fn physics_tick(services: &[Supervised]) -> u64 {
        services
            .iter()
            .find(|s| s.name == "physics")
            .map_or(0, |p| p.ticks)
    }

    fn only_invalid(
        &self,
        loaded: &Loaded,
        services: &[Supervised],
        now: Instant,
    ) -> Option<Stall> {
        let (reader, i, streak) = services.iter().zip(&self.streaks).find_map(|(s, st)| {
            let i = st.iter().position(|t| t.broken(now, self.bound))?;
            Some((&s.name, i, st[i]))
        })?;
        let topic = Topic::from_index(i)?;
        let dropped = dropped_on(services, i);
        let stage = loaded.publisher_of(topic).map(str::to_string);
        let why = format!(
            "{} publishes only invalid messages on '{}': {reader} received none valid for {:.1} s \
             (bound {:.1} s: 2 x run.heartbeat_timeout_s, at least 3 paced ticks) and dropped {} invalid ({}); \
             the run is stopped at physics tick {}",
            stage.as_deref().unwrap_or("its publisher"),
            topic.name(),
            now.duration_since(streak.since.unwrap_or(now))
                .as_secs_f64(),
            self.bound.as_secs_f64(),
            dropped.values().sum::<u64>(),
            per_reader(&dropped),
            Self::physics_tick(services),
        );
        Some(Stall {
            why,
            rule: "only_invalid",
            stage,
            topic: Some(topic.name()),
            invalid_dropped: dropped,
            physics_tick: Self::physics_tick(services),
            bound_s: self.bound.as_secs_f64(),
        })
    }

    fn no_tick(&mut self, loaded: &Loaded, services: &[Supervised], now: Instant) -> Option<Stall> {
        let physics = services.iter().find(|s| s.name == "physics")?;
        // Between missions physics waits for the next episode; while a service (re)starts,
        // its restart is what the run waits for (bounded by run.ready_timeout_s).
        let between = physics.waiting == Some(Topic::Episode);
        // A person takes the time they need to answer (the console in lockstep).
        let person = services.iter().any(|s| s.waits_for_person);
        let restarting = services
            .iter()
            .any(|s| matches!(s.phase, Phase::Starting | Phase::Backoff(_)));
        if !self.lockstep
            || between
            || person
            || restarting
            || self.physics_tick != Some(physics.ticks)
        {
            self.physics_tick = Some(physics.ticks);
            self.progress = now;
            if self.lockstep {
                self.invalid_at_progress.clear();
                self.invalid_at_progress
                    .extend(services.iter().map(|s| s.invalid));
            }
            return None;
        }
        let stalled = now.duration_since(self.progress);
        if stalled < self.bound {
            return None;
        }
        // The topic on which invalid messages were dropped since the last tick is the stuck
        // one; without such drops, follow who waits on whom from physics.
        let fresh = (0..TOPIC_COUNT).find(|&i| {
            services.iter().enumerate().any(|(k, s)| {
                let before = self.invalid_at_progress.get(k).map_or(0, |b| b[i]);
                s.invalid[i] > before
            })
        });
        let head = format!(
            "no tick completed for {:.1} s (bound {:.1} s: 2 x run.heartbeat_timeout_s, at least 3 paced ticks) at \
             physics tick {}",
            stalled.as_secs_f64(),
            self.bound.as_secs_f64(),
            physics.ticks
        );
        let (stage, topic, dropped, cause) = match fresh.and_then(Topic::from_index) {
            Some(topic) => {
                let dropped = dropped_on(services, topic.index());
                let stage = loaded.publisher_of(topic).map(str::to_string);
                let cause = format!(
                    "{} is stuck on '{}': it publishes only invalid messages ({} dropped: {})",
                    stage.as_deref().unwrap_or("its publisher"),
                    topic.name(),
                    dropped.values().sum::<u64>(),
                    per_reader(&dropped)
                );
                (stage, Some(topic), dropped, cause)
            }
            None => {
                let (stage, topic, chain) = wait_chain(loaded, services);
                let dropped = topic
                    .map(|t| dropped_on(services, t.index()))
                    .unwrap_or_default();
                let cause = match &stage {
                    Some(st) => format!(
                        "{st} is stuck{} ({chain}; no invalid message dropped since the last tick)",
                        topic
                            .map(|t| format!(" on '{}'", t.name()))
                            .unwrap_or_default()
                    ),
                    None => format!("{chain}; no invalid message dropped since the last tick"),
                };
                (stage, topic, dropped, cause)
            }
        };
        Some(Stall {
            why: format!("{head}: {cause}"),
            rule: "no_tick",
            stage,
            topic: topic.map(Topic::name),
            invalid_dropped: dropped,
            physics_tick: physics.ticks,
            bound_s: self.bound.as_secs_f64(),
        })
    }
}

/// Invalid messages of topic `i` dropped per reading service (those that dropped any).
fn dropped_on(services: &[Supervised], i: usize) -> BTreeMap<String, u64> {
    services
        .iter()
        .filter(|s| s.invalid[i] > 0)
        .map(|s| (s.name.clone(), s.invalid[i]))
        .collect()
}

fn per_reader(dropped: &BTreeMap<String, u64>) -> String {
    let parts: Vec<String> = dropped.iter().map(|(k, v)| format!("{k}: {v}")).collect();
    match parts.is_empty() {
        true => "none".into(),
        false => parts.join(", "),
    }
}

/// Follows the waits from physics: physics waits on a topic, whose publisher waits on the
/// next, ... until a stage that is not waiting (it is busy: the stuck one) or one already
/// seen (a cycle: the last publisher waited on is named). Returns the stage, the topic it
/// should publish, and the chain as text.
fn wait_chain(loaded: &Loaded, services: &[Supervised]) -> (Option<String>, Option<Topic>, String) {
    let mut links = Vec::new();
    let mut seen: Vec<&str> = Vec::new();
    let mut at = "physics";
    let mut stuck: (Option<String>, Option<Topic>) = (None, None);
    while let Some(s) = services.iter().find(|s| s.name == at) {
        if seen.contains(&at) {
            break;
        }
        seen.push(at);
        let Some(topic) = s.waiting else {
            links.push(format!("{at} is busy, not waiting"));
            stuck.0 = Some(at.to_string());
            break;
        };
        let Some(next) = loaded.publisher_of(topic) else {
            links.push(format!(
                "{at} waits on '{}', which nobody publishes",
                topic.name()
            ));
            break;
        };
        links.push(format!("{at} waits on '{}' from {next}", topic.name()));
        stuck = (Some(next.to_string()), Some(topic));
        at = next;
    }
    (stuck.0, stuck.1, links.join(", "))
}
