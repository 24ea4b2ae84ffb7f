//! Typed zero-copy ports: publish by writing in place into a loaned sample, receive with
//! validation (an invalid message is counted and dropped, never handed to the caller).

use core::ops::Deref;
use core::time::Duration;
use std::sync::{Arc, Mutex};

use iceoryx2::node::Node;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use mpl_schema::{Header, Message, SourceId, Topic};

use crate::clock::monotonic_ns;
use crate::error::RuntimeError;
use crate::health::TopicCounts;
use crate::latency::TopicLatency;
use crate::run::Wakeup;
use crate::settings::settings;
use crate::trace::wake::{wake_of, Watch};
use crate::trace::SpanLog;

/// A process's span recorder, shared by its runtime and ports (one thread uses it at a time).
pub(crate) type Trace = Option<Arc<Mutex<SpanLog>>>;

/// Records into the process's span log, if it traces.
pub(crate) fn trace_with(trace: &Trace, f: impl FnOnce(&mut SpanLog)) {
    if let Some(t) = trace {
        if let Ok(mut log) = t.lock() {
            f(&mut log);
        }
    }
}

use crate::topic::open_periodic_event;
pub(crate) use crate::topic::open_topic;
pub use crate::topic::SCHEMA_ATTRIBUTE;

/// A typed publisher: stamps the header, writes in place, sends, and wakes subscribers.
pub struct Publisher<T: Message> {
    topic: Topic,
    inner: iceoryx2::port::publisher::Publisher<ipc::Service, T, ()>,
    notifier: Option<Notifier<ipc::Service>>,
    source: SourceId,
    seq: u64,
    /// Whether [`Publisher::keep_last`] asked for a copy of every message sent.
    keep: bool,
    /// The last message sent since then, with its tick and origin stamp.
    last: Option<(u64, u64, Box<T>)>,
    /// The second wakeup, for readers of one message in a period ([`Publisher::wake_every`]).
    periodic: Option<PeriodicWake>,
    /// The process's span log.
    trace: Trace,
    /// Test only: work added before each publish, to slow a stage on purpose.
    delay: Option<Duration>,
}

/// Notifies a topic's periodic event service on the ticks its readers need.
struct PeriodicWake {
    ticks: WakeTicks,
    notifier: Notifier<ipc::Service>,
}

/// Which ticks a periodic reader is woken for.
#[derive(Debug, Clone, Copy)]
struct WakeTicks {
    /// The period P, ticks: the notified ticks are k with k mod P = 0.
    period: u64,
    /// The tick of the last message sent.
    last_tick: Option<u64>,
}

impl WakeTicks {
    /// True when the message of `tick` is one a periodic reader may be waiting for: a multiple
    /// of the period, or any tick that does not follow the last one (a message sent again, a
    /// restart, a new mission), so a reader that joins late or restarts is not left asleep.
    fn due(&mut self, tick: u64) -> bool {
        let follows = self.last_tick.is_some_and(|l| tick == l.wrapping_add(1));
        self.last_tick = Some(tick);
        tick.is_multiple_of(self.period) || !follows
    }
}

impl<T: Message> Publisher<T> {
    pub(crate) fn open(
        node: &Node<ipc::Service>,
        topic: Topic,
        source: SourceId,
        wakeup: Wakeup,
    ) -> Result<Self, RuntimeError> {
        let (pubsub, event) = open_topic::<T>(node, topic)?;
        let inner = pubsub
            .publisher_builder()
            .max_loaned_samples(2)
            .create()
            .map_err(|e| RuntimeError::transport("create publisher", topic.name(), e))?;
        let notifier = match wakeup {
            Wakeup::Event => Some(
                event
                    .notifier_builder()
                    .create()
                    .map_err(|e| RuntimeError::transport("create notifier", topic.name(), e))?,
            ),
            Wakeup::BusyPoll => None,
        };
        Ok(Self {
            topic,
            inner,
            notifier,
            source,
            seq: 0,
            keep: false,
            last: None,
            periodic: None,
            trace: None,
            delay: None,
        })
    }

    /// Records each publish as a span in `trace`, after `delay` of extra work (test only).
    pub(crate) fn traced(mut self, trace: Trace, delay: Option<Duration>) -> Self {
        self.trace = trace;
        self.delay = delay;
        self
    }

    /// Also notifies the topic's periodic event service on every tick that is a multiple of
    /// `period` (and on any tick that does not follow the last one), for subscribers opened
    /// with [`crate::Runtime::subscriber_woken_every`] and the same period. Busy polling has
    /// no events: nothing changes there.
    pub(crate) fn wake_every(
        &mut self,
        node: &Node<ipc::Service>,
        period: u64,
        wakeup: Wakeup,
    ) -> Result<(), RuntimeError> {
        if wakeup != Wakeup::Event {
            return Ok(());
        }
        let period = period.max(1);
        let notifier = open_periodic_event(node, self.topic, period)?
            .notifier_builder()
            .create()
            .map_err(|e| RuntimeError::transport("create notifier", self.topic.name(), e))?;
        self.periodic = Some(PeriodicWake {
            ticks: WakeTicks {
                period,
                last_tick: None,
            },
            notifier,
        });
        Ok(())
    }

    /// Publishes one message for `tick`: `fill` writes the payload in place in shared memory,
    /// then the header is stamped (tick, sequence, publish time, `origin_ns`, source).
    ///
    /// The sample is not cleared first: `fill` must write every field it wants read.
    pub fn publish(
        &mut self,
        tick: u64,
        origin_ns: u64,
        fill: impl FnOnce(&mut T),
    ) -> Result<u64, RuntimeError> {
        if let Some(d) = self.delay {
            std::thread::sleep(d);
        }
        let start_ns = self.trace.as_ref().map(|_| monotonic_ns());
        let sample = self
            .inner
            .loan_uninit()
            .map_err(|e| RuntimeError::transport("loan", self.topic.name(), e))?;
        // SAFETY: the chunk lies in this publisher's shared-memory data segment, which the OS
        // created zero-filled and which only this publisher writes, always with complete
        // values of `T`. Every byte is therefore initialised, and `T: Message` guarantees that
        // any such bytes (all-zero included) form a valid `T`.
        let mut sample = unsafe { sample.assume_init() };
        fill(sample.payload_mut());
        if self.keep {
            let (t, o, kept) = self
                .last
                .get_or_insert_with(|| (tick, origin_ns, mpl_schema::zeroed_box::<T>()));
            (*t, *o) = (tick, origin_ns);
            **kept = *sample.payload();
        }
        let publish_ns = monotonic_ns();
        *sample.payload_mut().header_mut() = Header {
            tick,
            seq: self.seq,
            publish_ns,
            origin_ns: if origin_ns == 0 {
                publish_ns
            } else {
                origin_ns
            },
            source: self.source as u32,
            reserved: 0,
        };
        sample
            .send()
            .map_err(|e| RuntimeError::transport("send", self.topic.name(), e))?;
        let sent_ns = start_ns.map(|_| monotonic_ns());
        self.seq += 1;
        if let Some(n) = &self.notifier {
            n.notify()
                .map_err(|e| RuntimeError::transport("notify", self.topic.name(), e))?;
        }
        if let Some(p) = &mut self.periodic {
            if p.ticks.due(tick) {
                p.notifier
                    .notify()
                    .map_err(|e| RuntimeError::transport("notify", self.topic.name(), e))?;
            }
        }
        if let (Some(start), Some(sent)) = (start_ns, sent_ns) {
            let (topic, seq) = (self.topic, self.seq - 1);
            trace_with(&self.trace, |t| {
                t.published(topic, tick, seq, [start, sent, monotonic_ns()])
            });
        }
        Ok(publish_ns)
    }

    /// Publishes a complete value (copied into the loaned sample); the header is stamped.
    pub fn publish_value(
        &mut self,
        tick: u64,
        origin_ns: u64,
        value: &T,
    ) -> Result<u64, RuntimeError> {
        self.publish(tick, origin_ns, |m| *m = *value)
    }

    /// Keeps a copy of every message sent from now on, so [`Publisher::republish`] can send
    /// the last one again (a lockstep stage answers a state physics sends twice).
    pub fn keep_last(&mut self) {
        self.keep = true;
    }

    /// The tick of the last message sent since [`Publisher::keep_last`], if any.
    pub fn last_tick(&self) -> Option<u64> {
        self.last.as_ref().map(|l| l.0)
    }

    /// Sends the last message again, payload, tick and origin unchanged (new sequence number
    /// and publish stamp); false when there is none.
    pub fn republish(&mut self) -> Result<bool, RuntimeError> {
        let Some((tick, origin, kept)) = self.last.take() else {
            return Ok(false);
        };
        let sent = self.publish(tick, origin, |m| *m = *kept);
        // `publish` kept a copy again; the box is not needed twice.
        self.last.get_or_insert((tick, origin, kept));
        sent.map(|_| true)
    }

    /// Messages sent so far.
    pub fn sent(&self) -> u64 {
        self.seq
    }

    /// Connects subscribers that joined since the last publish and hands them the topic's
    /// history (iceoryx2 does this on every publish; a topic published once, like `scene`,
    /// calls this to serve late joiners).
    pub fn update_connections(&self) -> Result<(), RuntimeError> {
        use iceoryx2::port::update_connections::UpdateConnections;
        self.inner
            .update_connections()
            .map_err(|e| RuntimeError::transport("update connections", self.topic.name(), e))
    }
}

/// A received, validated message, still in shared memory (zero copy).
pub struct Received<T: Message> {
    sample: Sample<ipc::Service, T, ()>,
    /// CLOCK_MONOTONIC time at which it was taken from the queue, ns.
    pub receive_ns: u64,
}

impl<T: Message> Deref for Received<T> {
    type Target = T;
    fn deref(&self) -> &T {
        self.sample.payload()
    }
}

impl<T: Message> Received<T> {
    /// The raw bytes of the payload (for generic rendering in tools).
    pub fn bytes(&self) -> &[u8] {
        // SAFETY: a `T` is `size_of::<T>()` initialised bytes (see `Message`).
        unsafe {
            core::slice::from_raw_parts(
                self.sample.payload() as *const T as *const u8,
                core::mem::size_of::<T>(),
            )
        }
    }
}

/// Counters of one subscriber.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SubscriberStats {
    /// Valid messages handed out.
    pub received: u64,
    /// Messages that failed validation and were dropped.
    pub invalid: u64,
}

/// A typed subscriber: validates every message and drops invalid ones.
pub struct Subscriber<T: Message> {
    topic: Topic,
    inner: iceoryx2::port::subscriber::Subscriber<ipc::Service, T, ()>,
    pub(crate) listener: Option<Listener<ipc::Service>>,
    stats: SubscriberStats,
    latency: Option<Arc<Mutex<TopicLatency>>>,
    /// The process's per-topic counters, sent with its health notices.
    counts: Option<Arc<TopicCounts>>,
    /// How the receiver waits on this subscriber (for the transport / queue split).
    watch: core::cell::Cell<Watch>,
    /// The process's span log.
    trace: Trace,
}

impl<T: Message> Subscriber<T> {
    pub(crate) fn open(
        node: &Node<ipc::Service>,
        topic: Topic,
        wakeup: Wakeup,
        buffer: Option<usize>,
        wake_period: Option<u64>,
        latency: Option<Arc<Mutex<TopicLatency>>>,
        counts: Option<Arc<TopicCounts>>,
    ) -> Result<Self, RuntimeError> {
        let (pubsub, event) = open_topic::<T>(node, topic)?;
        let event = match wake_period {
            Some(period) => open_periodic_event(node, topic, period.max(1))?,
            None => event,
        };
        let s = settings(topic);
        let inner = pubsub
            .subscriber_builder()
            .buffer_size(buffer.unwrap_or(s.pipeline_buffer).min(s.max_buffer))
            .create()
            .map_err(|e| RuntimeError::transport("create subscriber", topic.name(), e))?;
        let listener = match wakeup {
            Wakeup::Event => Some(
                event
                    .listener_builder()
                    .create()
                    .map_err(|e| RuntimeError::transport("create listener", topic.name(), e))?,
            ),
            Wakeup::BusyPoll => None,
        };
        Ok(Self {
            topic,
            inner,
            listener,
            stats: SubscriberStats::default(),
            latency,
            counts,
            watch: Default::default(),
            trace: None,
        })
    }

    /// Records each message taken as a span in `trace`.
    pub(crate) fn traced(mut self, trace: Trace) -> Self {
        self.trace = trace;
        self
    }

    /// Notes that a busy-poll wait on this subscriber began at `since` (None: it ended).
    pub(crate) fn polling(&self, since: Option<u64>) {
        let mut w = self.watch.get();
        w.polling_since = since;
        self.watch.set(w);
    }

    /// The next valid message, if one is queued. Invalid ones are counted, logged and dropped.
    pub fn try_recv(&mut self) -> Result<Option<Received<T>>, RuntimeError> {
        loop {
            let Some(sample) = self
                .inner
                .receive()
                .map_err(|e| RuntimeError::transport("receive", self.topic.name(), e))?
            else {
                return Ok(None);
            };
            match sample.payload().validate() {
                Ok(()) => {
                    self.stats.received += 1;
                    if let Some(c) = &self.counts {
                        c.valid(self.topic);
                    }
                    let receive_ns = monotonic_ns();
                    let header = *sample.payload().header();
                    let wake = wake_of(self.watch.get(), header.publish_ns, receive_ns);
                    if let Some(l) = &self.latency {
                        // Only this subscriber records into it: the lock is never contended.
                        if let Ok(mut l) = l.lock() {
                            l.record(&header, receive_ns, wake);
                        }
                    }
                    let topic = self.topic;
                    trace_with(&self.trace, |t| {
                        t.received(topic, &header, wake.unwrap_or(receive_ns), receive_ns)
                    });
                    return Ok(Some(Received { sample, receive_ns }));
                }
                Err(e) => {
                    self.stats.invalid += 1;
                    if let Some(c) = &self.counts {
                        c.dropped(self.topic);
                    }
                    if self.stats.invalid <= 10 || self.stats.invalid.is_power_of_two() {
                        tracing::warn!(
                            topic = self.topic.name(),
                            dropped = self.stats.invalid,
                            "dropped an invalid message: {e}"
                        );
                    }
                }
            }
        }
    }

    /// The newest valid queued message, dropping older ones.
    pub fn latest(&mut self) -> Result<Option<Received<T>>, RuntimeError> {
        let mut last = None;
        while let Some(m) = self.try_recv()? {
            last = Some(m);
        }
        Ok(last)
    }

    /// Blocks until the publisher signals new data, at most `timeout` (event wakeup), or
    /// yields once (busy polling).
    pub fn wait_signal(&self, timeout: Duration) -> Result<(), RuntimeError> {
        match &self.listener {
            Some(l) => {
                let start = monotonic_ns();
                match l.timed_wait(|_| {}, timeout) {
                    // A signal (SIGTERM, SIGCHLD, ...) woke us: the caller re-checks its flags.
                    Ok(_) | Err(iceoryx2::port::listener::ListenerWaitError::InterruptSignal) => {}
                    Err(e) => return Err(RuntimeError::transport("wait", self.topic.name(), e)),
                }
                let mut w = self.watch.get();
                w.slept = Some((start, monotonic_ns()));
                self.watch.set(w);
            }
            None => core::hint::spin_loop(),
        }
        Ok(())
    }

    /// Takes the wakeups signalled to this subscriber since the last wait, without blocking:
    /// how many notifications were pending (always 0 with busy polling, which has none).
    pub fn take_wakeups(&self) -> Result<u64, RuntimeError> {
        match &self.listener {
            Some(l) => l
                .try_wait(|_| {})
                .map_err(|e| RuntimeError::transport("wait", self.topic.name(), e)),
            None => Ok(0),
        }
    }

    /// Counters so far.
    pub fn stats(&self) -> SubscriberStats {
        self.stats
    }

    /// The topic this subscriber reads.
    pub fn topic(&self) -> Topic {
        self.topic
    }
}

#[cfg(test)]
mod tests {
    use super::WakeTicks;

    #[test]
    fn the_periodic_wake_is_due_on_multiples_and_on_breaks_in_the_ticks() {
        let mut w = WakeTicks {
            period: 5,
            last_tick: None,
        };
        // A run joined mid-way (3), tick 7 sent again, a new mission from 0, a jump to 5.
        let ticks = [3, 4, 5, 6, 7, 7, 8, 9, 10, 11, 0, 1, 2, 5, 6];
        let due: Vec<u64> = ticks.into_iter().filter(|&t| w.due(t)).collect();
        assert_eq!(due, vec![3, 5, 7, 10, 0, 5]);
        let mut every = WakeTicks {
            period: 1,
            last_tick: None,
        };
        assert!(
            (0..10).all(|t| every.due(t)),
            "period 1 wakes on every tick"
        );
    }
}
