//! Reading a recording back: the run's metadata and every message with its topic.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use mpl_schema::Topic;

use super::{schema_text, RecordError, LAUNCH_METADATA, MESSAGE_ENCODING};

/// One recorded message.
#[derive(Debug, Clone)]
pub struct Recorded {
    /// Its topic.
    pub topic: Topic,
    /// The header's tick.
    pub tick: u64,
    /// The raw payload.
    pub data: Vec<u8>,
}

/// A recording read into memory (the file stays compressed; messages are decompressed one
/// chunk at a time while iterating).
pub struct Recording {
    path: PathBuf,
    bytes: Vec<u8>,
    meta: BTreeMap<String, String>,
}

impl Recording {
    /// Reads `path` and its run metadata; refuses a file of another schema.
    pub fn open(path: &Path) -> Result<Self, RecordError> {
        let shown = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|cause| RecordError::Io {
            path: shown.clone(),
            cause,
        })?;
        let mut meta = None;
        let reader = mcap::read::LinearReader::new(&bytes).map_err(|e| RecordError::Mcap {
            path: shown.clone(),
            detail: e.to_string(),
        })?;
        for record in reader {
            match record {
                Ok(mcap::records::Record::Metadata(m)) if m.name == LAUNCH_METADATA => {
                    meta = Some(m.metadata);
                    break;
                }
                Ok(_) => {}
                // A recording cut short (the recorder was killed) ends in a partial record.
                Err(_) => break,
            }
        }
        let meta = meta.ok_or_else(|| RecordError::Foreign {
            path: shown.clone(),
            detail: format!("no '{LAUNCH_METADATA}' metadata: not a recording of `mpl launch`"),
        })?;
        let theirs = meta.get("schema_hash").cloned().unwrap_or_default();
        if theirs != mpl_schema::schema_hash() {
            return Err(RecordError::Foreign {
                path: shown,
                detail: format!(
                    "recorded with schema {theirs}, but this build is schema {}; replay it with \
                     the build that recorded it",
                    mpl_schema::schema_hash()
                ),
            });
        }
        Ok(Self {
            path: path.to_path_buf(),
            bytes,
            meta,
        })
    }

    /// The launch file the recorded run used.
    pub fn launch_text(&self) -> &str {
        self.meta
            .get("launch.toml")
            .map(String::as_str)
            .unwrap_or("")
    }

    /// The folder the recorded launch file's relative paths were resolved against.
    pub fn base_dir(&self) -> PathBuf {
        PathBuf::from(self.meta.get("base_dir").map(String::as_str).unwrap_or("."))
    }

    /// The recorded run's id.
    pub fn run_id(&self) -> &str {
        self.meta.get("run_id").map(String::as_str).unwrap_or("")
    }

    /// The gap marks ([`super::GAP_METADATA`]: restarted publishers) in file order, each as
    /// its key/value fields; stops quietly at the end of a file that was cut short.
    pub fn gaps(&self) -> Vec<BTreeMap<String, String>> {
        let Ok(reader) = mcap::read::LinearReader::new(&self.bytes) else {
            return Vec::new();
        };
        reader
            .map_while(Result::ok)
            .filter_map(|r| match r {
                mcap::records::Record::Metadata(m) if m.name == super::GAP_METADATA => {
                    Some(m.metadata)
                }
                _ => None,
            })
            .collect()
    }

    /// Every message in file order (the recorder's receive order), stopping quietly at the
    /// end of a file that was cut short.
    pub fn messages(&self) -> Result<impl Iterator<Item = Recorded> + '_, RecordError> {
        let path = self.path.display().to_string();
        let stream = mcap::MessageStream::new(&self.bytes).map_err(|e| RecordError::Mcap {
            path: path.clone(),
            detail: e.to_string(),
        })?;
        let mut checked: BTreeMap<u16, Option<Topic>> = BTreeMap::new();
        Ok(stream.map_while(Result::ok).filter_map(move |m| {
            let topic = *checked.entry(m.channel.id).or_insert_with(|| {
                let topic = Topic::from_name(&m.channel.topic)?;
                let schema_ok = m
                    .channel
                    .schema
                    .as_ref()
                    .is_some_and(|s| s.data.as_ref() == schema_text(topic).as_bytes());
                (schema_ok && m.channel.message_encoding == MESSAGE_ENCODING).then_some(topic)
            });
            let topic = topic?;
            let tick = u64::from_le_bytes(m.data.get(..8)?.try_into().ok()?);
            Some(Recorded {
                topic,
                tick,
                data: m.data.into_owned(),
            })
        }))
    }
}
