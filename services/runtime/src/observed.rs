//! Lockstep back-pressure between the state's publisher and the observers (recorder, logger):
//! each observer acknowledges on `observed` the newest state it has taken, and the publisher
//! of `state` admits the state of sequence number `s` only once every observer acknowledged
//! `s - OBSERVER_WINDOW` or later ([`crate::settings::OBSERVER_WINDOW`]). In real time nobody
//! waits: the acknowledgements are only counted.

use std::time::{Duration, Instant};

use mpl_schema::{Header, Observed, SourceId, Topic};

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
                    dropped: false,
                })
                .collect(),
            stats: GateStats::default(),
        })
    }

    /// Waits until the state of sequence number `seq` may be published: every observer not
    /// dropped has acknowledged `seq - OBSERVER_WINDOW` or a later state. Heartbeats flow
    /// while it waits; a stop request ends the wait with [`WaitError::Shutdown`].
    pub fn admit(&mut self, rt: &mut Runtime, seq: u64) -> Result<(), WaitError> {
        self.take_notices()?;
        if self.open(seq) {
            return Ok(());
        }
        let start = Instant::now();
        self.stats.waits += 1;
        let result = loop {
            match rt.wait_for(&mut self.sub, Some(Duration::from_millis(100)), |_| true) {
                Ok(m) => self.note(&m),
                Err(WaitError::Timeout { .. }) => {}
                Err(e) => break Err(e),
            }
            self.take_notices()?;
            if self.open(seq) {
                break Ok(());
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
        } else {
            w.acked = Some(m.state_seq);
        }
    }
}

/// An observer's side: acknowledges the newest state it has taken.
pub struct Acknowledger {
    publisher: Publisher<Observed>,
    observer: SourceId,
}

impl Acknowledger {
    /// Acknowledgements of `observer` (its own source id).
    pub fn new(rt: &Runtime, observer: SourceId) -> Result<Self, RuntimeError> {
        Ok(Self {
            publisher: rt.publisher::<Observed>(Topic::Observed)?,
            observer,
        })
    }

    /// Says that every message queued before the state `state` (its header) has been taken,
    /// and how many this observer has lost so far.
    pub fn taken(&mut self, state: &Header, lost: u64) -> Result<(), RuntimeError> {
        let observer = self.observer as u32;
        self.publisher.publish(state.tick, state.origin_ns, |m| {
            m.observer = observer;
            m.dropped = 0;
            m.state_seq = state.seq;
            m.lost = lost;
        })?;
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
        m.state_seq = 0;
        m.lost = 0;
    })?;
    Ok(())
}
