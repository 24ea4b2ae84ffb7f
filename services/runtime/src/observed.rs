//! Lockstep back-pressure between the state's publisher and the observers (recorder, logger):
//! each observer acknowledges on `observed` the newest state it has taken, and the publisher
//! of `state` admits the state of sequence number `s` only once every observer acknowledged
//! `s - OBSERVER_WINDOW` or later ([`crate::settings::OBSERVER_WINDOW`]). In a series the
//! first state of a mission also waits until every observer has taken the mission's episode
//! notice, so an observer that keeps a file per mission finds everything of the mission before
//! in the queues it drains with that notice, and nothing of the new one. An observer that has
//! taken no state yet (a fresh or restarted one) says so every [`HELLO_EVERY`]: it takes the
//! states from the next one on, and nothing waits for what it never saw. In real time nobody
//! waits: the acknowledgements are only counted.

use std::time::{Duration, Instant};

use mpl_schema::{Header, Observed, SourceId, Topic, NONE_TAKEN};

use crate::pubsub::{Publisher, Subscriber};
use crate::service::{Runtime, WaitError};
use crate::settings::OBSERVER_WINDOW;
use crate::RuntimeError;

/// One observer the gate waits for.
#[derive(Debug, Clone, Copy)]
struct Watched {
    source: SourceId,
    /// Sequence number of the newest state it acknowledged (the latest notice, not the
    /// largest: a restarted state publisher counts from 0 again).
    acked: Option<u64>,
    /// Sequence number of the newest episode notice it acknowledged (`None`: none taken).
    episode: Option<u64>,
    /// The launcher dropped it: nobody waits for it any more.
    dropped: bool,
}

/// What the gate cost, for the report of the state's publisher.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct GateStats {
    /// States that had to wait for an observer.
    pub waits: u64,
    /// Time spent waiting, s.
    pub waited_s: f64,
    /// Observers dropped by the launcher during the run.
    pub dropped: u64,
}

/// The state publisher's side: waits until a state may go out.
pub struct ObserverGate {
    sub: Subscriber<Observed>,
    watched: Vec<Watched>,
    stats: GateStats,
    /// Sequence number of the next state to go out (the states before it are published).
    next: u64,
}

impl ObserverGate {
    /// A gate waiting for `observers` (the run's acknowledging observers; none: never waits).
    pub fn new(rt: &Runtime, observers: &[SourceId]) -> Result<Self, RuntimeError> {
        Ok(Self {
            sub: rt.subscriber::<Observed>(Topic::Observed)?,
            watched: observers
                .iter()
                .map(|&source| Watched {
                    source,
                    acked: None,
                    episode: None,
                    dropped: false,
                })
                .collect(),
            stats: GateStats::default(),
            next: 0,
        })
    }

    /// Waits until the state of sequence number `seq` may be published: every observer not
    /// dropped has acknowledged `seq - OBSERVER_WINDOW` or a later state. Heartbeats flow
    /// while it waits; false: a stop was requested meanwhile.
    pub fn admit(&mut self, rt: &mut Runtime, seq: u64) -> Result<bool, RuntimeError> {
        self.next = seq;
        self.wait(rt, |g| g.open(seq))
    }

    /// In a series, before the first state of the mission that the episode notice of
    /// sequence number `episode_seq` began: waits until every observer not dropped has taken
    /// that notice or a later one (a restarted observer gets the running episode announced
    /// again). False: a stop was requested meanwhile.
    pub fn admit_mission(
        &mut self,
        rt: &mut Runtime,
        episode_seq: u64,
    ) -> Result<bool, RuntimeError> {
        self.wait(rt, |g| {
            g.watched
                .iter()
                .all(|w| w.dropped || w.episode.is_some_and(|e| e >= episode_seq))
        })
    }

    /// Waits until `open`; false: a stop was requested first.
    fn wait(
        &mut self,
        rt: &mut Runtime,
        open: impl Fn(&Self) -> bool,
    ) -> Result<bool, RuntimeError> {
        self.take_notices()?;
        if open(self) {
            return Ok(true);
        }
        let start = Instant::now();
        self.stats.waits += 1;
        let result = loop {
            match rt.wait_for(&mut self.sub, Some(Duration::from_millis(100)), |_| true) {
                Ok(m) => self.note(&m),
                Err(WaitError::Timeout { .. }) => {}
                Err(WaitError::Shutdown) => break Ok(false),
                Err(WaitError::Runtime(e)) => break Err(e),
            }
            if let Err(e) = self.take_notices() {
                break Err(e);
            }
            if open(self) {
                break Ok(true);
            }
        };
        self.stats.waited_s += start.elapsed().as_secs_f64();
        result
    }

    /// What the gate cost so far.
    pub fn stats(&self) -> GateStats {
        self.stats
    }

    fn open(&self, seq: u64) -> bool {
        let Some(needed) = seq.checked_sub(OBSERVER_WINDOW) else {
            return true;
        };
        self.watched
            .iter()
            .all(|w| w.dropped || w.acked.is_some_and(|a| a >= needed))
    }

    fn take_notices(&mut self) -> Result<(), RuntimeError> {
        while let Some(m) = self.sub.try_recv()? {
            self.note(&m);
        }
        Ok(())
    }

    fn note(&mut self, m: &Observed) {
        let Some(w) = self
            .watched
            .iter_mut()
            .find(|w| w.source as u32 == m.observer)
        else {
            return;
        };
        if m.dropped == 1 {
            self.stats.dropped += u64::from(!w.dropped);
            w.dropped = true;
            return;
        }
        w.acked = if m.state_seq == NONE_TAKEN {
            // It has taken no state yet: it takes them from the next one on.
            self.next.checked_sub(1)
        } else {
            Some(m.state_seq)
        };
        w.episode = (m.episode_seq != NONE_TAKEN).then_some(m.episode_seq);
    }
}

/// How often an observer that has taken no state yet says so.
pub const HELLO_EVERY: Duration = Duration::from_millis(100);

/// An observer's side: acknowledges the newest state and episode notice it has taken.
pub struct Acknowledger {
    publisher: Publisher<Observed>,
    observer: SourceId,
    state: Option<Header>,
    episode: Option<u64>,
    /// Something was taken since the last acknowledgement.
    fresh: bool,
    sent: Option<Instant>,
}

impl Acknowledger {
    /// Acknowledgements of `observer` (its own source id).
    pub fn new(rt: &Runtime, observer: SourceId) -> Result<Self, RuntimeError> {
        Ok(Self {
            publisher: rt.publisher::<Observed>(Topic::Observed)?,
            observer,
            state: None,
            episode: None,
            fresh: false,
            sent: None,
        })
    }

    /// Notes the state `state` (its header) as taken.
    pub fn took_state(&mut self, state: &Header) {
        self.state = Some(*state);
        self.fresh = true;
    }

    /// Notes the episode notice of sequence number `seq` as taken.
    pub fn took_episode(&mut self, seq: u64) {
        self.episode = Some(seq);
        self.fresh = true;
    }

    /// After a pass over every queue: says what was taken (everything queued before the
    /// newest state and episode notice is in), if anything new was, or that nothing was yet
    /// (every [`HELLO_EVERY`]); `lost`: the messages this observer has lost so far.
    pub fn send(&mut self, lost: u64) -> Result<(), RuntimeError> {
        let hello = self.state.is_none() && self.sent.is_none_or(|t| t.elapsed() >= HELLO_EVERY);
        if !(self.fresh || hello) {
            return Ok(());
        }
        let observer = self.observer as u32;
        let (tick, origin, state_seq) = self
            .state
            .map_or((0, 0, NONE_TAKEN), |h| (h.tick, h.origin_ns, h.seq));
        let episode_seq = self.episode.unwrap_or(NONE_TAKEN);
        self.publisher.publish(tick, origin, |m| {
            m.observer = observer;
            m.dropped = 0;
            m.state_seq = state_seq;
            m.episode_seq = episode_seq;
            m.lost = lost;
        })?;
        self.fresh = false;
        self.sent = Some(Instant::now());
        Ok(())
    }
}

/// The launcher's notice that `observer` is gone for good: no gate waits for it any more.
pub fn publish_dropped(
    publisher: &mut Publisher<Observed>,
    observer: SourceId,
) -> Result<(), RuntimeError> {
    publisher.publish(0, 0, |m| {
        m.observer = observer as u32;
        m.dropped = 1;
        m.state_seq = NONE_TAKEN;
        m.episode_seq = NONE_TAKEN;
        m.lost = 0;
    })?;
    Ok(())
}
