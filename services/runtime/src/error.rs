//! Errors of the runtime.

use thiserror::Error;

/// Everything that can go wrong opening or using a port.
#[derive(Debug, Error)]
pub enum RuntimeError {
    /// The run id cannot be turned into iceoryx2 names.
    #[error("invalid run id {run_id:?}: {reason}")]
    InvalidRunId {
        /// The offending run id.
        run_id: String,
        /// Why.
        reason: String,
    },
    /// A peer built from another schema created the topic.
    #[error(
        "topic '{topic}' was created by a process built from schema {theirs}, but this process is \
         built from schema {ours}; rebuild every service of the run from the same source"
    )]
    SchemaMismatch {
        /// Topic name.
        topic: String,
        /// Hash of this build.
        ours: String,
        /// Hash found on the service.
        theirs: String,
    },
    /// iceoryx2 refused an operation.
    #[error("{what} on topic '{topic}': {detail}")]
    Transport {
        /// What was attempted (open, create publisher, send, ...).
        what: &'static str,
        /// Topic name.
        topic: String,
        /// iceoryx2's error, rendered.
        detail: String,
    },
    /// A latency file could not be written.
    #[error("cannot write the latency file {path}: {cause}")]
    LatencyFile {
        /// The file.
        path: std::path::PathBuf,
        /// The I/O error.
        cause: std::io::Error,
    },
    /// A file or directory the run needs is not this user's alone.
    #[error("refusing {path}: {reason}")]
    NotPrivate {
        /// The file or directory.
        path: std::path::PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// The node could not be created.
    #[error("cannot create the iceoryx2 node '{name}': {detail}")]
    Node {
        /// Node name.
        name: String,
        /// iceoryx2's error, rendered.
        detail: String,
    },
}

impl RuntimeError {
    /// A transport error from any iceoryx2 error value.
    pub fn transport(what: &'static str, topic: &str, err: impl core::fmt::Debug) -> Self {
        Self::Transport {
            what,
            topic: topic.to_string(),
            detail: format!("{err:?}"),
        }
    }
}
