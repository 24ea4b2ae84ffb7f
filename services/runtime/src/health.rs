//! Health notices: ready once, a heartbeat every second, stopping at the end.

use std::time::{Duration, Instant};

use mpl_schema::{write_id, Health, HealthState};

use crate::error::RuntimeError;
use crate::pubsub::Publisher;

/// Interval between heartbeats.
pub const HEARTBEAT: Duration = Duration::from_secs(1);

/// The health publisher of one service.
pub struct HealthReporter {
    publisher: Publisher<Health>,
    name: String,
    last: Instant,
}

impl HealthReporter {
    pub(crate) fn new(publisher: Publisher<Health>, name: &str) -> Self {
        Self {
            publisher,
            name: name.to_string(),
            last: Instant::now(),
        }
    }

    /// Publishes one notice.
    pub fn send(&mut self, state: HealthState, ticks: u64) -> Result<(), RuntimeError> {
        let name = &self.name;
        self.publisher.publish(ticks, 0, |h| {
            h.state = state as u32;
            h.pid = std::process::id();
            h.ticks = ticks;
            write_id(&mut h.name, name);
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
