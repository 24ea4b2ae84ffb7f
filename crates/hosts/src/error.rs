//! Errors of the hosts' tunnel.

use thiserror::Error;

/// What can go wrong between hosts.
#[derive(Debug, Error)]
pub enum HostsError {
    /// zenoh refused the configuration made from the launch file.
    #[error("zenoh configuration: {key} = {value}: {detail}")]
    Config {
        /// The zenoh key.
        key: String,
        /// The value given.
        value: String,
        /// zenoh's reason.
        detail: String,
    },
    /// The zenoh session or the tunnel could not be created (an endpoint cannot be bound,
    /// a certificate cannot be read).
    #[error("the tunnel cannot start: {0}")]
    Start(String),
    /// An iceoryx2 call of the tunnel failed.
    #[error("{what}: {detail}")]
    Transport {
        /// What was being done.
        what: &'static str,
        /// iceoryx2's reason.
        detail: String,
    },
}

impl HostsError {
    pub(crate) fn transport(what: &'static str, e: impl core::fmt::Debug) -> Self {
        Self::Transport {
            what,
            detail: format!("{e:?}"),
        }
    }
}
