//! Health notices: ready once, a heartbeat every second, stopping at the end; each carries
//! what the process's subscribers counted per topic and the topic it waits on.

use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use mpl_schema::{write_id, Health, HealthState, Topic, TOPIC_COUNT};

use crate::error::RuntimeError;
use crate::pubsub::Publisher;

/// Interval between heartbeats.
pub const HEARTBEAT: Duration = Duration::from_secs(1);

/// What one process's subscribers counted per topic (valid messages received, invalid ones
/// dropped) and the topic it waits on now; sent with every health notice, so the launcher
/// sees a stage that receives only invalid messages.
#[derive(Debug, Default)]
pub struct TopicCounts {
    received: [AtomicU64; TOPIC_COUNT],
    invalid: [AtomicU64; TOPIC_COUNT],
    waiting: AtomicU32,
}

impl TopicCounts {
    /// Counts one valid message received on `topic`.
    pub fn valid(&self, topic: Topic) {
        self.received[topic.index()].fetch_add(1, Ordering::Relaxed);
    }

    /// Counts one invalid message dropped on `topic`.
    pub fn dropped(&self, topic: Topic) {
        self.invalid[topic.index()].fetch_add(1, Ordering::Relaxed);
    }

    /// Notes the topic waited on now (None: not waiting).
    pub fn set_waiting(&self, topic: Option<Topic>) {
        let code = topic.map_or(0, |t| t.index() as u32 + 1);
        self.waiting.store(code, Ordering::Relaxed);
    }

    /// Notes that the service waits for a person's answer (or no longer does).
    pub fn set_waiting_for_person(&self, on: bool) {
        let code = if on {
            mpl_schema::WAITING_FOR_PERSON
        } else {
            0
        };
        self.waiting.store(code, Ordering::Relaxed);
    }

    /// Copies the counters into a health notice.
    fn fill(&self, h: &mut Health) {
        for i in 0..TOPIC_COUNT {
            h.received[i] = self.received[i].load(Ordering::Relaxed);
            h.invalid[i] = self.invalid[i].load(Ordering::Relaxed);
        }
        h.waiting = self.waiting.load(Ordering::Relaxed);
        h.reserved = 0;
    }
}

/// The health publisher of one service.
pub struct HealthReporter {
    publisher: Publisher<Health>,
    name: String,
    last: Instant,
    counts: Arc<TopicCounts>,
}

impl HealthReporter {
    pub(crate) fn new(publisher: Publisher<Health>, name: &str, counts: Arc<TopicCounts>) -> Self {
        Self {
            publisher,
            name: name.to_string(),
            last: Instant::now(),
            counts,
        }
    }

    /// Publishes one notice.
    pub fn send(&mut self, state: HealthState, ticks: u64) -> Result<(), RuntimeError> {
        let name = &self.name;
        let counts = &self.counts;
        self.publisher.publish(ticks, 0, |h| {
            h.state = state as u32;
            h.pid = std::process::id();
            h.ticks = ticks;
            write_id(&mut h.name, name);
            counts.fill(h);
        })?;
        self.last = Instant::now();
        Ok(())
    }

    /// Sends a heartbeat if one is due.
    pub fn beat_if_due(&mut self, ticks: u64) -> Result<(), RuntimeError> {
        if self.last.elapsed() >= HEARTBEAT {
            self.send(HealthState::Heartbeat, ticks)?;
        }
        Ok(())
    }
}
