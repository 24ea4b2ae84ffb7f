//! What every MPL service shares: the run's own iceoryx2 configuration, one table of topic
//! settings, typed zero-copy publish and receive with validation, lockstep waiting, health
//! notices and clean shutdown.
//!
//! Algorithms never depend on this crate; service shells (in `tools`) do.

pub mod clock;
pub mod error;
pub mod health;
pub mod latency;
pub mod observed;
pub mod private;
pub mod pubsub;
pub mod run;
pub mod service;
pub mod settings;
pub mod shutdown;
pub mod sweep;
pub mod topic;
pub mod trace;

pub use clock::monotonic_ns;
pub use error::RuntimeError;
pub use observed::{Acknowledger, GateStats, ObserverGate};
pub use pubsub::{Publisher, Received, Subscriber};
pub use run::{RunSpec, Wakeup};
pub use service::{Runtime, WaitError};
pub use settings::{settings, TopicSettings, OBSERVER_WINDOW};
