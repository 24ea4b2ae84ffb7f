//! The recording format: every topic's raw `#[repr(C)]` messages in an MCAP file, one channel
//! per topic, each with its schema (the message type's name and layout description).
//!
//! - schema: name = the iceoryx2 type name (`mpl::State`), encoding [`SCHEMA_ENCODING`], data =
//!   the type's layout lines (as in `mpl schema layout`, nested types first);
//! - channel: topic = the topic name (`state`), message encoding [`MESSAGE_ENCODING`],
//!   metadata `mpl.schema` (the schema hash) and `size` (bytes per message);
//! - message: the payload bytes as they were in shared memory less their trailing zero bytes
//!   (pad with zeros to the channel's `size` for the exact bytes); `log_time` = the
//!   recorder's receive time and `publish_time` = the header's publish stamp, both turned
//!   from CLOCK_MONOTONIC into wall-clock ns since the Unix epoch with one offset measured
//!   when the recorder starts ([`clock`]; the bytes keep the header's monotonic stamps);
//!   `sequence` = the header's sequence number;
//! - metadata record [`LAUNCH_METADATA`]: the run id, the schema hash, the launch file as
//!   used, so that a recording replays on its own, and the clock offset
//!   ([`CLOCK_OFFSET_KEY`]);
//! - metadata records [`GAP_METADATA`]: where a publisher of a topic was restarted (its
//!   sequence numbers start again), with the topic, source, last sequence seen before and
//!   first after, and the receive time of the first message after (`receive_ns`, monotonic,
//!   and `log_time`, wall clock);
//! - in a series (`run.series`, one file per mission) a metadata record [`MISSION_METADATA`]:
//!   the mission's number in the run, the user's id and index, the seed and the method.
//!
//! [`export()`] rewrites a recording for tools that know nothing of MPL: JSON messages
//! ([`json`]) with JSON Schemas ([`json_schema`]), both derived from the schema's layout.

pub mod clock;
mod export;
pub mod json;
mod jsonschema;
mod reader;
mod writer;

use std::fmt::Write as _;

use mpl_schema::{all_types, Topic, TypeLayout};
use thiserror::Error;

pub use clock::WallClock;
pub use export::{export, Exported, EXPORT_METADATA, JSON_ENCODING, JSON_SCHEMA_ENCODING};
pub use jsonschema::{json_schema, schema_name};
pub use reader::{Damage, DamageKind, End, Recorded, Recording, MAX_RECORDING_BYTES};
pub use writer::{TopicCounts, Writer};

/// Schema encoding of every channel: the layout text of the type.
pub const SCHEMA_ENCODING: &str = "mpl-layout";
/// Message encoding of every channel: the raw `#[repr(C)]` bytes (little endian, x86-64/arm64)
/// without their trailing zero bytes, which the reader restores up to the channel's `size`.
pub const MESSAGE_ENCODING: &str = "mpl-repr-c-trimmed";
/// Name of the metadata record that holds the run id, schema hash and launch file.
pub const LAUNCH_METADATA: &str = "mpl.run";
/// Name of the metadata records that mark a restarted publisher (a gap in its stream).
pub const GAP_METADATA: &str = "mpl.gap";
/// Name of the metadata record of a mission's file in a series: which mission, which user.
pub const MISSION_METADATA: &str = "mpl.mission";
/// Key of [`LAUNCH_METADATA`]: the offset realtime − monotonic (signed ns) that turned the
/// monotonic stamps into the file's log and publish times.
pub const CLOCK_OFFSET_KEY: &str = "clock_offset_ns";

/// Errors of writing or reading a recording.
#[derive(Debug, Error)]
pub enum RecordError {
    /// The file cannot be created, written or read.
    #[error("{path}: {cause}")]
    Io {
        /// The recording.
        path: String,
        /// The OS error.
        cause: std::io::Error,
    },
    /// The MCAP library refused the file or a record.
    #[error("{path}: {detail}")]
    Mcap {
        /// The recording.
        path: String,
        /// The library's error.
        detail: String,
    },
    /// The file is larger than the reader's limit.
    #[error("{path}: larger than {limit} bytes, the most a recording may have")]
    TooLarge {
        /// The recording.
        path: String,
        /// The limit in bytes.
        limit: u64,
    },
    /// The file is not an MCAP file, or is MCAP but not an MPL recording of this schema.
    #[error("{path}: {detail}")]
    Foreign {
        /// The recording.
        path: String,
        /// What does not match.
        detail: String,
    },
}

/// The layout of the message type of `topic`.
pub fn topic_layout(topic: Topic) -> TypeLayout {
    all_types()
        .into_iter()
        .find(|t| t.name == topic.message_name())
        .unwrap_or_else(|| unreachable!("every topic's message is in all_types()"))
}

/// The schema data of `topic`'s channel: the layout lines of its type and of every type it
/// embeds, nested ones first.
pub fn schema_text(topic: Topic) -> String {
    let types = all_types();
    let mut wanted = vec![topic.message_name()];
    let mut i = 0;
    while i < wanted.len() {
        if let Some(t) = types.iter().find(|t| t.name == wanted[i]) {
            for n in t.nested() {
                if !wanted.contains(&n) {
                    wanted.push(n);
                }
            }
        }
        i += 1;
    }
    let mut s = format!("mpl-schema {}\n", mpl_schema::schema_hash());
    // all_types() lists nested types before the structs that embed them.
    for t in types.iter().filter(|t| wanted.contains(&t.name)) {
        let _ = writeln!(
            s,
            "{} {} size={} align={}",
            t.name, t.type_name, t.size, t.align
        );
        for f in &t.fields {
            let _ = writeln!(s, "  {} @{} {}", f.name, f.offset, f.ty.canonical());
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schema_text_names_the_type_and_its_nested_types() {
        let s = schema_text(Topic::State);
        assert!(s.contains("State mpl::State size="));
        assert!(s.contains("RobotState mpl::RobotState"));
        assert!(s.contains("Header mpl::Header"));
        assert!(!s.contains("Scene"));
        assert!(s.find("RobotState").unwrap() < s.find("State mpl::State").unwrap());
    }
}
