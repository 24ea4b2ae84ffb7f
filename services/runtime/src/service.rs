//! [`Runtime`]: one service's node, ports, lockstep waiting, health and shutdown.

use core::time::Duration;
use std::path::Path;
use std::sync::{Arc, Mutex};

use iceoryx2::node::{Node, NodeBuilder};
use iceoryx2::prelude::*;
use mpl_schema::{HealthState, Message, SourceId, Topic};
use thiserror::Error;

use crate::clock::monotonic_ns;
use crate::error::RuntimeError;
use crate::health::{HealthReporter, TopicCounts};
use crate::latency::file::{self as latency_file, ServiceLatency};
use crate::latency::TopicLatency;
use crate::pubsub::{trace_with, Publisher, Received, Subscriber, Trace};
use crate::run::{RunSpec, Wakeup};
use crate::shutdown;

/// Why a wait ended without the message.
#[derive(Debug, Error)]
pub enum WaitError {
    /// A stop signal arrived (SIGINT, SIGTERM, SIGHUP, SIGQUIT; or a stop was requested).
    #[error("stop requested")]
    Shutdown,
    /// The wait took longer than its limit.
    #[error("no matching message on '{topic}' within {waited:?}")]
    Timeout {
        /// Topic waited on.
        topic: &'static str,
        /// How long.
        waited: Duration,
    },
    /// The transport failed.
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
}

/// How long an event wait sleeps before it re-checks for a stop request and heartbeats.
const POLL_SLICE: Duration = Duration::from_millis(50);

/// How long a busy-polling wait spins before it starts yielding (a running peer answers
/// within a few µs).
const SPIN_ONLY: Duration = Duration::from_micros(20);

/// Then it gives up the core (sched_yield) every this many empty polls.
const SPINS_PER_YIELD: u32 = 64;

/// One service process's connection to a run.
pub struct Runtime {
    node: Node<ipc::Service>,
    spec: RunSpec,
    source: SourceId,
    health: Option<HealthReporter>,
    ticks: u64,
    instance: String,
    latency: Mutex<Vec<Arc<Mutex<TopicLatency>>>>,
    deadline_misses: u64,
    counts: Arc<TopicCounts>,
    /// The span log, when the run traces.
    trace: Trace,
    /// Test only: extra work before each publish ([`TEST_DELAY_VAR`]).
    delay: Option<Duration>,
}

/// Test only: `SERVICE=MILLISECONDS` slows that service's every publish by that much, so a
/// test can check that the trace and the latency table name a slow stage.
pub const TEST_DELAY_VAR: &str = "MPL_TEST_PUBLISH_DELAY_MS";

/// The delay [`TEST_DELAY_VAR`] asks of `instance`, if any.
fn test_delay(instance: &str) -> Option<Duration> {
    let v = std::env::var(TEST_DELAY_VAR).ok()?;
    let (name, ms) = v.split_once('=')?;
    let ms: f64 = ms.trim().parse().ok()?;
    (name.trim() == instance && ms > 0.0).then(|| Duration::from_secs_f64(ms / 1e3))
}

impl Runtime {
    /// Joins the run: installs the stop handlers, creates the node (cleaning up resources of
    /// dead nodes of the run) and opens the health publisher.
    pub fn new(spec: &RunSpec, source: SourceId, instance: &str) -> Result<Self, RuntimeError> {
        shutdown::install();
        let config = spec.iceoryx_config()?;
        spec.claim_root()?;
        crate::private::create_node_counter(&config)?;
        crate::private::check_segments(&spec.prefix())?;
        let node_err = |e: &dyn core::fmt::Debug| RuntimeError::Node {
            name: instance.to_string(),
            detail: format!("{e:?}"),
        };
        let node_name: NodeName = instance.try_into().map_err(|e| node_err(&e))?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&config)
            // Our own handler (shutdown.rs) owns the stop signals.
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| node_err(&e))?;
        let cleaned = node.try_cleanup_dead_nodes();
        if cleaned.cleanups > 0 || cleaned.failed_cleanups > 0 {
            tracing::info!(
                cleaned = cleaned.cleanups,
                failed = cleaned.failed_cleanups,
                "removed resources of dead nodes"
            );
        }
        let health_pub = Publisher::open(&node, Topic::Health, source, spec.wakeup)?;
        let counts = Arc::new(TopicCounts::default());
        let trace = match (&spec.trace_dir, source) {
            (Some(dir), s) if s != SourceId::Tool => Some(Arc::new(Mutex::new(
                crate::trace::SpanLog::new(dir, instance),
            ))),
            _ => None,
        };
        Ok(Self {
            node,
            spec: spec.clone(),
            source,
            health: Some(HealthReporter::new(
                health_pub,
                instance,
                Arc::clone(&counts),
            )),
            ticks: 0,
            instance: instance.to_string(),
            latency: Mutex::new(Vec::new()),
            deadline_misses: 0,
            counts,
            trace,
            delay: test_delay(instance),
        })
    }

    /// Joins the run as an observer (tools): no health notices, no stop handler override
    /// beyond the flag.
    pub fn observer(spec: &RunSpec, instance: &str) -> Result<Self, RuntimeError> {
        let mut rt = Self::new(spec, SourceId::Tool, instance)?;
        rt.health = None;
        rt.trace = None;
        Ok(rt)
    }

    /// Publishers and subscribers connected to `topic`; `None` when no process of the run has
    /// opened it.
    pub fn topic_ports<T: Message>(
        &self,
        topic: Topic,
    ) -> Result<Option<(usize, usize)>, RuntimeError> {
        let name: ServiceName = topic
            .service_name()
            .as_str()
            .try_into()
            .map_err(|e| RuntimeError::transport("name", topic.name(), e))?;
        let exists = ipc::Service::does_exist(
            &name,
            self.node.config(),
            MessagingPattern::PublishSubscribe,
        )
        .map_err(|e| RuntimeError::transport("look up", topic.name(), e))?;
        if !exists {
            return Ok(None);
        }
        let (pubsub, _) = crate::pubsub::open_topic::<T>(&self.node, topic)?;
        let d = pubsub.dynamic_config();
        Ok(Some((d.number_of_publishers(), d.number_of_subscribers())))
    }

    /// This process's iceoryx2 node in the run.
    pub fn node(&self) -> &Node<ipc::Service> {
        &self.node
    }

    /// Holds `topic`'s services open without a port ([`crate::topic::Held`]); `period` also
    /// holds its periodic event service of that period.
    pub fn hold_topic<T: Message + 'static>(
        &self,
        topic: Topic,
        period: Option<u64>,
    ) -> Result<crate::topic::Held, RuntimeError> {
        crate::topic::Held::open::<T>(&self.node, topic, period)
    }

    /// A publisher on `topic`, stamped with this service's source id.
    pub fn publisher<T: Message>(&self, topic: Topic) -> Result<Publisher<T>, RuntimeError> {
        Ok(
            Publisher::open(&self.node, topic, self.source, self.spec.wakeup)?
                .traced(self.trace.clone(), self.delay),
        )
    }

    /// A pipeline subscriber on `topic` (small buffer, the run's wakeup mode).
    pub fn subscriber<T: Message>(&self, topic: Topic) -> Result<Subscriber<T>, RuntimeError> {
        self.open_subscriber(topic, None, None)
    }

    /// A pipeline subscriber on `topic` that its publishers do not wake: for a reader that
    /// only ever sleeps on another subscriber's wakeups ([`Self::wait_for_woken_by`]), so that
    /// a publish signals no listener nobody waits on. Waiting on it alone polls.
    pub fn subscriber_unwoken<T: Message>(
        &self,
        topic: Topic,
    ) -> Result<Subscriber<T>, RuntimeError> {
        Ok(Subscriber::open(
            &self.node,
            topic,
            Wakeup::BusyPoll,
            None,
            None,
            self.recorder(topic),
            Some(Arc::clone(&self.counts)),
        )?
        .traced(self.trace.clone()))
    }

    /// A subscriber in this run's wakeup mode, with its latency recorder.
    fn open_subscriber<T: Message>(
        &self,
        topic: Topic,
        buffer: Option<usize>,
        wake_period: Option<u64>,
    ) -> Result<Subscriber<T>, RuntimeError> {
        Ok(Subscriber::open(
            &self.node,
            topic,
            self.spec.wakeup,
            buffer,
            wake_period,
            self.recorder(topic),
            Some(Arc::clone(&self.counts)),
        )?
        .traced(self.trace.clone()))
    }

    /// A latency recorder for a new subscriber on `topic`, kept for [`Self::write_latency`].
    fn recorder(&self, topic: Topic) -> Option<Arc<Mutex<TopicLatency>>> {
        let r = Arc::new(Mutex::new(TopicLatency::new(topic)));
        self.latency.lock().ok()?.push(Arc::clone(&r));
        Some(r)
    }

    /// Counts `n` ticks whose deadline this service missed (a state it skipped, a period it
    /// overran); written with the latency histograms.
    pub fn missed_deadlines(&mut self, n: u64) {
        self.deadline_misses += n;
    }

    /// What this process measured so far: every subscriber's histograms, its CPU affinity and
    /// its deadline misses.
    pub fn latency(&self) -> ServiceLatency {
        let mut s = ServiceLatency {
            service: self.instance.clone(),
            pids: vec![std::process::id()],
            wakeup: self.spec.wakeup.name().to_string(),
            cpu_affinity: latency_file::cpu_affinity(),
            deadline_misses: self.deadline_misses,
            hops: Vec::new(),
        };
        if let Ok(recorders) = self.latency.lock() {
            let guards: Vec<_> = recorders.iter().filter_map(|r| r.lock().ok()).collect();
            s.add_topics(guards.iter().map(|g| &**g));
        }
        s
    }

    /// Writes [`Self::latency`] to `<run_dir>/latency/<service>.json` (atomically, adding to
    /// what an earlier process of this service wrote there). Call once, at exit.
    pub fn write_latency(&self, run_dir: &Path) -> Result<(), RuntimeError> {
        trace_with(&self.trace, |t| t.flush());
        let path = latency_file::path(run_dir, &self.instance);
        self.latency()
            .write_merged(&path)
            .map_err(|cause| RuntimeError::LatencyFile { path, cause })
    }

    /// A subscriber with a chosen buffer depth (logger, tools).
    pub fn subscriber_with_buffer<T: Message>(
        &self,
        topic: Topic,
        buffer: usize,
    ) -> Result<Subscriber<T>, RuntimeError> {
        self.open_subscriber(topic, Some(buffer), None)
    }

    /// A subscriber with a chosen buffer depth that is woken only on the ticks that are
    /// multiples of `period` (and on repeated or out-of-order ticks), for a reader that uses
    /// one message in `period`, such as the planner's states. The topic's publisher must call
    /// [`Self::publisher_waking_every`] with the same period; the other messages are still
    /// queued (and found when it wakes).
    pub fn subscriber_woken_every<T: Message>(
        &self,
        topic: Topic,
        buffer: usize,
        period: u64,
    ) -> Result<Subscriber<T>, RuntimeError> {
        self.open_subscriber(topic, Some(buffer), Some(period))
    }

    /// A publisher on `topic` that, beside waking every subscriber, also wakes those of
    /// [`Self::subscriber_woken_every`] with `period` on their ticks.
    pub fn publisher_waking_every<T: Message>(
        &self,
        topic: Topic,
        period: u64,
    ) -> Result<Publisher<T>, RuntimeError> {
        let mut p = self.publisher(topic)?;
        p.wake_every(&self.node, period, self.spec.wakeup)?;
        Ok(p)
    }

    /// Announces that every port is open.
    pub fn ready(&mut self) -> Result<(), RuntimeError> {
        match &mut self.health {
            Some(h) => h.send(HealthState::Ready, self.ticks),
            None => Ok(()),
        }
    }

    /// Records that one more tick was processed; sends a heartbeat when due.
    pub fn tick_done(&mut self) -> Result<(), RuntimeError> {
        self.ticks += 1;
        if self.trace.is_some() {
            let now = monotonic_ns();
            trace_with(&self.trace, |t| t.tick_done(now));
        }
        self.beat()
    }

    /// Sleeps until `deadline` (a timer, not a message), in slices that keep the heartbeats
    /// flowing and end early on a stop request; traced as a sleep span.
    pub fn sleep_until(&mut self, deadline: std::time::Instant) -> Result<(), RuntimeError> {
        let start = monotonic_ns();
        while let Some(left) = deadline.checked_duration_since(std::time::Instant::now()) {
            if left.is_zero() || self.stop_requested() {
                break;
            }
            std::thread::sleep(left.min(Duration::from_millis(250)));
            self.beat()?;
        }
        if self.trace.is_some() {
            let end = monotonic_ns();
            trace_with(&self.trace, |t| t.slept(start, end));
        }
        Ok(())
    }

    /// Sends a heartbeat if one is due (for loops that neither wait nor finish ticks; the
    /// launcher kills a service that stays silent for `run.heartbeat_timeout_s`).
    pub fn heartbeat(&mut self) -> Result<(), RuntimeError> {
        self.beat()
    }

    fn beat(&mut self) -> Result<(), RuntimeError> {
        match &mut self.health {
            Some(h) => h.beat_if_due(self.ticks),
            None => Ok(()),
        }
    }

    /// Notes in the health notices that this service waits for a person's answer (`on`), or
    /// no longer does: the launcher does not count that wait as a stuck run.
    pub fn waiting_for_person(&mut self, on: bool) {
        self.counts.set_waiting_for_person(on);
    }

    /// Ticks processed so far.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// True once a stop was requested.
    pub fn stop_requested(&self) -> bool {
        shutdown::requested()
    }

    /// The run this service belongs to.
    pub fn spec(&self) -> &RunSpec {
        &self.spec
    }

    /// Waits for the first valid message on `sub` for which `wanted` holds, discarding the
    /// others; heartbeats keep flowing while waiting. `limit` bounds the wait (None: forever).
    pub fn wait_for<T: Message>(
        &mut self,
        sub: &mut Subscriber<T>,
        limit: Option<Duration>,
        wanted: impl FnMut(&T) -> bool,
    ) -> Result<Received<T>, WaitError> {
        self.wait_woken_by(sub, None::<&Subscriber<T>>, limit, wanted)
    }

    /// [`Self::wait_for`], but asleep on `waker`'s wakeups instead of `sub`'s: for a message
    /// that is always queued before the one `waker` receives (lockstep: the learner answers
    /// every state, so its Ĥ of tick k means state k is queued). The process then wakes once
    /// for both instead of twice; `waker`'s messages stay queued. The wait still looks at
    /// `sub` every [`POLL_SLICE`], so a message without its companion is found all the same.
    pub fn wait_for_woken_by<T: Message, U: Message>(
        &mut self,
        sub: &mut Subscriber<T>,
        waker: &Subscriber<U>,
        limit: Option<Duration>,
        wanted: impl FnMut(&T) -> bool,
    ) -> Result<Received<T>, WaitError> {
        self.wait_woken_by(sub, Some(waker), limit, wanted)
    }

    /// The wait of [`Self::wait_for_woken_by`], noted in the health notices as a wait on
    /// `sub`'s topic while it lasts.
    fn wait_woken_by<T: Message, U: Message>(
        &mut self,
        sub: &mut Subscriber<T>,
        waker: Option<&Subscriber<U>>,
        limit: Option<Duration>,
        wanted: impl FnMut(&T) -> bool,
    ) -> Result<Received<T>, WaitError> {
        self.counts.set_waiting(Some(sub.topic()));
        let start = monotonic_ns();
        trace_with(&self.trace, |t| t.wait_begins(start));
        let busy = self.spec.wakeup == Wakeup::BusyPoll;
        if busy {
            sub.polling(Some(start));
        }
        let got = self.wait_loop(sub, waker, limit, wanted);
        if busy {
            sub.polling(None);
        }
        if let Ok(m) = &got {
            let (topic, header) = (sub.topic(), *m.header());
            trace_with(&self.trace, |t| {
                t.waited(topic, start, m.receive_ns, &header)
            });
        }
        self.counts.set_waiting(None);
        got
    }

    fn wait_loop<T: Message, U: Message>(
        &mut self,
        sub: &mut Subscriber<T>,
        waker: Option<&Subscriber<U>>,
        limit: Option<Duration>,
        mut wanted: impl FnMut(&T) -> bool,
    ) -> Result<Received<T>, WaitError> {
        let start = std::time::Instant::now();
        let mut spins: u32 = 0;
        loop {
            while let Some(m) = sub.try_recv()? {
                if wanted(&m) {
                    return Ok(m);
                }
            }
            if shutdown::requested() {
                return Err(WaitError::Shutdown);
            }
            match self.spec.wakeup {
                Wakeup::Event => {
                    match waker {
                        Some(w) => w.wait_signal(POLL_SLICE)?,
                        None => sub.wait_signal(POLL_SLICE)?,
                    }
                    self.beat()?;
                }
                Wakeup::BusyPoll => {
                    core::hint::spin_loop();
                    spins = spins.wrapping_add(1);
                    if spins.is_multiple_of(SPINS_PER_YIELD) && start.elapsed() >= SPIN_ONLY {
                        // With more spinning services than cores, the one we wait for may
                        // need this core; with a core to spare this returns at once.
                        std::thread::yield_now();
                    }
                    if spins.is_multiple_of(4096) {
                        self.beat()?;
                    }
                }
            }
            if let Some(limit) = limit {
                if start.elapsed() >= limit {
                    return Err(WaitError::Timeout {
                        topic: sub.topic().name(),
                        waited: limit,
                    });
                }
            }
        }
    }

    /// Lockstep wait: the message of exactly `tick` (older ones are dropped).
    pub fn wait_tick<T: Message>(
        &mut self,
        sub: &mut Subscriber<T>,
        tick: u64,
        limit: Option<Duration>,
    ) -> Result<Received<T>, WaitError> {
        self.wait_for(sub, limit, |m| m.header().tick == tick)
    }
}

impl Drop for Runtime {
    fn drop(&mut self) {
        if let Some(h) = &mut self.health {
            let _ = h.send(HealthState::Stopping, self.ticks);
        }
    }
}
