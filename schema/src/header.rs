//! The header that starts every message.

use iceoryx2::prelude::ZeroCopySend;

use crate::validate::{Validate, ValidationError};

/// Common header of every message: which tick, which publisher, and the stamps that latency
/// profiling is computed from.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("mpl::Header")]
#[repr(C)]
pub struct Header {
    /// Control tick k this message belongs to.
    pub tick: u64,
    /// Per-publisher sequence number, starting at 0.
    pub seq: u64,
    /// CLOCK_MONOTONIC time of publication, nanoseconds.
    pub publish_ns: u64,
    /// Publish stamp of the `state` that caused this message (end-to-end latency).
    pub origin_ns: u64,
    /// Publishing service, a [`SourceId`] value.
    pub source: u32,
    /// Explicit padding, always 0.
    pub reserved: u32,
}

crate::describe!(Header as "mpl::Header" { tick, seq, publish_ns, origin_ns, source, reserved });

impl Validate for Header {
    fn validate(&self) -> Result<(), ValidationError> {
        if SourceId::from_u32(self.source).is_none() {
            return Err(ValidationError::new(
                "Header",
                "source",
                format!(
                    "unknown source id {} (allowed 1..={})",
                    self.source,
                    SourceId::ALL.len()
                ),
            ));
        }
        Ok(())
    }
}

/// Who published a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u32)]
pub enum SourceId {
    /// The physics process (owns the truth).
    Physics = 1,
    /// The planner process (A*, IRIS).
    Planner = 2,
    /// The flocking process (desired velocities).
    Flocking = 3,
    /// The learner process (preference model).
    Learner = 4,
    /// The oracle process (simulated supervisor).
    Oracle = 5,
    /// The launcher (`mpl launch`).
    Launcher = 6,
    /// A command-line tool or test harness.
    Tool = 7,
    /// The logger sidecar.
    Logger = 8,
    /// A user's own node (a launch file's `[services.NAME] command = [...]`).
    User = 9,
    /// The recorder (MCAP).
    Recorder = 10,
    /// The supervisor's console (a person's instructions).
    Console = 11,
    /// A host's tunnel to the other hosts of the run (crates/hosts).
    Tunnel = 12,
}

impl SourceId {
    /// Every source, in id order.
    pub const ALL: [SourceId; 12] = [
        SourceId::Physics,
        SourceId::Planner,
        SourceId::Flocking,
        SourceId::Learner,
        SourceId::Oracle,
        SourceId::Launcher,
        SourceId::Tool,
        SourceId::Logger,
        SourceId::User,
        SourceId::Recorder,
        SourceId::Console,
        SourceId::Tunnel,
    ];

    /// The source with this wire value, if any.
    pub fn from_u32(v: u32) -> Option<Self> {
        // Ids are 1..=N in ALL's order.
        v.checked_sub(1)
            .and_then(|i| Self::ALL.get(i as usize))
            .copied()
    }

    /// Lower-case name, as used in launch.toml and logs.
    pub fn name(self) -> &'static str {
        match self {
            SourceId::Physics => "physics",
            SourceId::Planner => "planner",
            SourceId::Flocking => "flocking",
            SourceId::Learner => "learner",
            SourceId::Oracle => "oracle",
            SourceId::Launcher => "launcher",
            SourceId::Tool => "tool",
            SourceId::Logger => "logger",
            SourceId::User => "user",
            SourceId::Recorder => "recorder",
            SourceId::Console => "console",
            SourceId::Tunnel => "tunnel",
        }
    }

    /// The source with this lower-case name, if any.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|s| s.name() == name)
    }
}
