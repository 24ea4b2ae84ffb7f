//! Several hosts: the services of one launch file on different machines. Each host runs its
//! own iceoryx2 system (its own run id, prefix and root) and one tunnel process that bridges
//! the run's topics to the other hosts through iceoryx2's own link tunnel over zenoh
//! (`iceoryx2-link-tunnel`, `iceoryx2-integrations-zenoh-link-carrier`): this crate configures
//! and drives that engine; it carries no bytes of its own.
//!
//! Beside the run's topics the tunnels exchange [`note::Note`]s (which host, which run, which
//! build: a host built with another schema is refused by name; and a clock echo, from which
//! [`clock`] estimates the round trip and the hosts' clock offset), and at the end of a run
//! each host hands its services' reports to the owner as [`note::FileChunk`]s ([`handover`]).
//!
//! Docs for users: docs/hosts.md.

pub mod bridge;
pub mod clock;
pub mod error;
pub mod handover;
pub mod lab;
pub mod note;
pub mod plan;
pub mod topics;

pub use bridge::Bridge;
pub use error::HostsError;
pub use plan::{HostPlan, Plan, Tls};
