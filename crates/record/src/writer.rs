//! Writing a recording: one channel per topic, raw payloads, finalised with a summary.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mpl_schema::Topic;

use super::{
    schema_text, topic_layout, RecordError, WallClock, CLOCK_OFFSET_KEY, LAUNCH_METADATA,
    MESSAGE_ENCODING, SCHEMA_ENCODING,
};

/// Messages and bytes written for one topic.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TopicCounts {
    /// Messages written.
    pub messages: u64,
    /// Payload bytes written (before compression).
    pub bytes: u64,
}

/// An open recording.
pub struct Writer {
    path: PathBuf,
    inner: mcap::Writer<BufWriter<File>>,
    channels: BTreeMap<Topic, u16>,
    counts: BTreeMap<Topic, TopicCounts>,
    clock: WallClock,
}

impl Writer {
    /// Creates `path` (replacing an old file) and writes the header, the run's metadata and a
    /// channel with its schema for every topic. Fails at once when the file cannot be created.
    /// `clock` turns the CLOCK_MONOTONIC stamps given to [`Writer::write`] into the wall-clock
    /// log and publish times of the file; its offset is in the run's metadata.
    pub fn create(
        path: &Path,
        run_id: &str,
        launch_text: &str,
        base_dir: &Path,
        clock: WallClock,
    ) -> Result<Self, RecordError> {
        let file = File::create(path).map_err(|cause| RecordError::Io {
            path: path.display().to_string(),
            cause,
        })?;
        let mcap_err = |e: mcap::McapError| RecordError::Mcap {
            path: path.display().to_string(),
            detail: e.to_string(),
        };
        let mut inner = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(1)
            .profile("mpl")
            .library(concat!("mpl ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(mcap_err)?;
        let mut meta = BTreeMap::new();
        meta.insert("run_id".to_string(), run_id.to_string());
        meta.insert(
            "schema_hash".to_string(),
            mpl_schema::schema_hash().to_string(),
        );
        meta.insert("launch.toml".to_string(), launch_text.to_string());
        meta.insert("base_dir".to_string(), base_dir.display().to_string());
        meta.insert(CLOCK_OFFSET_KEY.to_string(), clock.offset_ns().to_string());
        inner
            .write_metadata(&mcap::records::Metadata {
                name: LAUNCH_METADATA.to_string(),
                metadata: meta,
            })
            .map_err(mcap_err)?;
        let mut channels = BTreeMap::new();
        for topic in Topic::ALL {
            let layout = topic_layout(topic);
            let schema = inner
                .add_schema(
                    layout.type_name,
                    SCHEMA_ENCODING,
                    schema_text(topic).as_bytes(),
                )
                .map_err(mcap_err)?;
            let mut cm = BTreeMap::new();
            cm.insert(
                "mpl.schema".to_string(),
                mpl_schema::schema_hash().to_string(),
            );
            cm.insert("size".to_string(), layout.size.to_string());
            let id = inner
                .add_channel(schema, topic.name(), MESSAGE_ENCODING, &cm)
                .map_err(mcap_err)?;
            channels.insert(topic, id);
        }
        Ok(Self {
            path: path.to_path_buf(),
            inner,
            channels,
            counts: BTreeMap::new(),
            clock,
        })
    }

    fn err(&self, e: mcap::McapError) -> RecordError {
        RecordError::Mcap {
            path: self.path.display().to_string(),
            detail: e.to_string(),
        }
    }

    /// Writes one message of `topic`: its raw bytes less their trailing zero bytes (a team
    /// of 5 fills 1 % of a `State`; the reader restores them), its sequence number, and its
    /// publish stamp and the time it was received (CLOCK_MONOTONIC, written as wall-clock
    /// publish and log times; the bytes keep the header's stamps).
    pub fn write(
        &mut self,
        topic: Topic,
        bytes: &[u8],
        seq: u64,
        publish_ns: u64,
        receive_ns: u64,
    ) -> Result<(), RecordError> {
        let header = mcap::records::MessageHeader {
            channel_id: self.channels[&topic],
            sequence: seq as u32,
            log_time: self.clock.wall_ns(receive_ns),
            publish_time: self.clock.wall_ns(publish_ns),
        };
        self.inner
            .write_to_known_channel(&header, trimmed(bytes))
            .map_err(|e| self.err(e))?;
        let c = self.counts.entry(topic).or_default();
        c.messages += 1;
        c.bytes += bytes.len() as u64;
        Ok(())
    }

    /// Marks a gap: the publisher `source` of `topic` was restarted; before it the last
    /// sequence seen was `last_seq`, after it `first_seq` arrived at `receive_ns`
    /// (CLOCK_MONOTONIC; the mark holds it and its wall-clock `log_time`).
    pub fn mark_gap(
        &mut self,
        topic: Topic,
        source: u32,
        last_seq: u64,
        first_seq: u64,
        receive_ns: u64,
    ) -> Result<(), RecordError> {
        let mut meta = BTreeMap::new();
        meta.insert("topic".to_string(), topic.name().to_string());
        meta.insert("source".to_string(), source.to_string());
        meta.insert("last_seq_before".to_string(), last_seq.to_string());
        meta.insert("first_seq_after".to_string(), first_seq.to_string());
        meta.insert("receive_ns".to_string(), receive_ns.to_string());
        meta.insert(
            "log_time".to_string(),
            self.clock.wall_ns(receive_ns).to_string(),
        );
        self.inner
            .write_metadata(&mcap::records::Metadata {
                name: super::GAP_METADATA.to_string(),
                metadata: meta,
            })
            .map_err(|e| self.err(e))
    }

    /// Marks the file as the one of a mission of a series ([`super::MISSION_METADATA`]):
    /// `fields` are its number, the user's id and index, the seed and the method.
    pub fn mark_mission(&mut self, fields: BTreeMap<String, String>) -> Result<(), RecordError> {
        self.inner
            .write_metadata(&mcap::records::Metadata {
                name: super::MISSION_METADATA.to_string(),
                metadata: fields,
            })
            .map_err(|e| self.err(e))
    }

    /// Counts so far, per topic (bytes: untrimmed).
    pub fn counts(&self) -> &BTreeMap<Topic, TopicCounts> {
        &self.counts
    }

    /// Writes the summary (statistics, indexes) and the footer, and flushes the file.
    pub fn finish(mut self) -> Result<BTreeMap<Topic, TopicCounts>, RecordError> {
        self.inner.finish().map_err(|e| self.err(e))?;
        let path = self.path.display().to_string();
        self.inner
            .into_inner()
            .into_inner()
            .map_err(|e| RecordError::Io {
                path: path.clone(),
                cause: e.into_error(),
            })?
            .sync_all()
            .map_err(|cause| RecordError::Io { path, cause })?;
        Ok(self.counts)
    }
}

/// `bytes` without its trailing zero bytes, found a word at a time.
pub(crate) fn trimmed(bytes: &[u8]) -> &[u8] {
    let words = bytes.len() / 8;
    let tail = &bytes[words * 8..];
    let mut end = bytes.len();
    if tail.iter().all(|&b| b == 0) {
        end = words * 8;
        let last = bytes[..end]
            .chunks_exact(8)
            .rposition(|w| u64::from_ne_bytes(w.try_into().unwrap_or_default()) != 0);
        end = last.map_or(0, |i| i * 8 + 8);
    }
    let used = bytes[..end]
        .iter()
        .rposition(|&b| b != 0)
        .map_or(0, |i| i + 1);
    &bytes[..used]
}

#[cfg(test)]
mod tests {
    use super::trimmed;

    #[test]
    fn trimming_drops_exactly_the_trailing_zero_bytes() {
        for len in 0..40 {
            for last in 0..len {
                let mut b = vec![0u8; len];
                b[last] = 7;
                assert_eq!(
                    trimmed(&b).len(),
                    last + 1,
                    "len {len}, last non-zero {last}"
                );
            }
            assert!(trimmed(&vec![0u8; len]).is_empty());
        }
        let b = [1u8, 0, 2, 0, 0, 0, 0, 0, 0, 0, 0, 3, 0, 0];
        assert_eq!(trimmed(&b), &b[..12]);
    }
}
