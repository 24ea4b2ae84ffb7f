//! Reading a recording back: the run's metadata, every message with its topic, and where a
//! damaged (cut short or corrupted) file stops being readable.
//!
//! A recording is read into memory whole, at most [`MAX_RECORDING_BYTES`]; any bytes give
//! either a [`Recording`] or a [`RecordError`], never a panic.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use mpl_schema::Topic;

use super::{
    schema_text, topic_layout, RecordError, WallClock, CLOCK_OFFSET_KEY, EXPORT_METADATA,
    GAP_METADATA, LAUNCH_METADATA, MESSAGE_ENCODING,
};

/// The largest recording [`Recording::open`] reads (it is read into memory whole): 4 GiB,
/// about 25 hours of a 10-robot run at 20 ticks/s.
pub const MAX_RECORDING_BYTES: u64 = 4 << 30;

/// The largest record (a chunk, decompressed, or a message) the reader takes: 64 MiB. The
/// recorder writes chunks of about 1 MiB; a damaged chunk header claiming more is reported as
/// corruption, not allocated.
const MAX_RECORD_BYTES: usize = 64 << 20;

/// One recorded message.
#[derive(Debug, Clone)]
pub struct Recorded {
    /// Its topic.
    pub topic: Topic,
    /// The header's tick.
    pub tick: u64,
    /// The raw payload.
    pub data: Vec<u8>,
    /// The MCAP sequence number (the header's, modulo 2^32).
    pub sequence: u32,
    /// The MCAP log time: when the recorder received it (wall clock, ns since the Unix epoch,
    /// in a recording made since the recorder wrote [`CLOCK_OFFSET_KEY`]; CLOCK_MONOTONIC
    /// before).
    pub log_time: u64,
    /// The MCAP publish time: the header's publish stamp, on the clock of `log_time`.
    pub publish_time: u64,
}

/// How a damaged recording stops being readable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DamageKind {
    /// The file ends early: no MCAP end magic (the recorder was killed, the disk filled up, the
    /// file was cut).
    Truncated,
    /// The file ends as MCAP does but a record in it is unreadable or not what its channel
    /// declares.
    Corrupted,
}

impl DamageKind {
    /// `truncated` or `corrupted`.
    pub fn name(self) -> &'static str {
        match self {
            DamageKind::Truncated => "truncated",
            DamageKind::Corrupted => "corrupted",
        }
    }
}

/// Where a damaged recording stops being readable.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Damage {
    /// Truncated or corrupted.
    pub kind: DamageKind,
    /// What the reader found there.
    pub detail: String,
}

/// What a scan of the whole recording found: its last readable state and any damage.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct End {
    /// The tick of the last readable state (None: no state at all).
    pub last_state_tick: Option<u64>,
    /// Readable states.
    pub states: u64,
    /// Why reading stopped before the end of the file (None: the whole file read).
    pub damage: Option<Damage>,
}

/// A recording read into memory (the file stays compressed; messages are decompressed one
/// chunk at a time while iterating).
pub struct Recording {
    path: PathBuf,
    bytes: Vec<u8>,
    meta: BTreeMap<String, String>,
    gaps: Vec<BTreeMap<String, String>>,
    end: End,
}

/// Reads `path` whole, refusing what is not a regular file or is over `limit` bytes.
fn read_bounded(path: &Path, limit: u64) -> Result<Vec<u8>, RecordError> {
    let shown = || path.display().to_string();
    let io = |cause| RecordError::Io {
        path: shown(),
        cause,
    };
    // Checked before the open, which would block on a FIFO.
    let meta = std::fs::metadata(path).map_err(io)?;
    if !meta.is_file() {
        return Err(RecordError::Foreign {
            path: shown(),
            detail: "not a regular file (a recording is the recording.mcap of a run directory)"
                .to_string(),
        });
    }
    mpl_files::read_limited(path, limit).map_err(|cause| match cause.kind() {
        std::io::ErrorKind::FileTooLarge => RecordError::TooLarge {
            path: shown(),
            limit,
        },
        _ => io(cause),
    })
}

/// The kind of damage a reader error at this point means.
fn damage(bytes: &[u8], detail: String) -> Damage {
    let kind = match bytes.len() > mcap::MAGIC.len() && bytes.ends_with(mcap::MAGIC) {
        true => DamageKind::Corrupted,
        false => DamageKind::Truncated,
    };
    Damage { kind, detail }
}

impl Recording {
    /// Reads `path` and its run metadata; refuses a file of another schema, one that is not
    /// MCAP or not a recording of `mpl launch`, and one over [`MAX_RECORDING_BYTES`].
    pub fn open(path: &Path) -> Result<Self, RecordError> {
        Self::open_limited(path, MAX_RECORDING_BYTES)
    }

    /// As [`Recording::open`] with another size limit.
    pub fn open_limited(path: &Path, limit: u64) -> Result<Self, RecordError> {
        let bytes = read_bounded(path, limit)?;
        Self::from_bytes(path, bytes)
    }

    /// Reads a recording from `bytes` (`path` names it in errors).
    pub fn from_bytes(path: &Path, bytes: Vec<u8>) -> Result<Self, RecordError> {
        let shown = path.display().to_string();
        if !bytes.starts_with(mcap::MAGIC) {
            return Err(RecordError::Foreign {
                path: shown,
                detail: "not an MCAP file (it does not start with the MCAP magic bytes)"
                    .to_string(),
            });
        }
        let reader = mcap::read::LinearReader::new(&bytes).map_err(|e| RecordError::Mcap {
            path: shown.clone(),
            detail: e.to_string(),
        })?;
        let mut meta = None;
        let mut gaps = Vec::new();
        let mut exported = false;
        // A recording cut short (the recorder was killed) ends in a partial record: the scan
        // of the messages below says where.
        for record in reader.map_while(Result::ok) {
            if let mcap::records::Record::Metadata(m) = record {
                if m.name == LAUNCH_METADATA && meta.is_none() {
                    meta = Some(m.metadata);
                } else if m.name == GAP_METADATA {
                    gaps.push(m.metadata);
                } else if m.name == EXPORT_METADATA {
                    exported = true;
                }
            }
        }
        let meta = meta.ok_or_else(|| RecordError::Foreign {
            path: shown.clone(),
            detail: format!(
                "no readable '{LAUNCH_METADATA}' metadata: not a recording of `mpl launch` (or \
                 damaged before it)"
            ),
        })?;
        if exported {
            return Err(RecordError::Foreign {
                path: shown,
                detail: format!(
                    "an export of `mpl export` (JSON messages, '{EXPORT_METADATA}' metadata), \
                     not a recording; use the recording.mcap of the run"
                ),
            });
        }
        let theirs = meta.get("schema_hash").cloned().unwrap_or_default();
        if theirs != mpl_schema::schema_hash() {
            return Err(RecordError::Foreign {
                path: shown,
                detail: format!(
                    "recorded with schema {theirs:?}, but this build is schema {}; replay it \
                     with the build that recorded it",
                    mpl_schema::schema_hash()
                ),
            });
        }
        let mut rec = Self {
            path: path.to_path_buf(),
            bytes,
            meta,
            gaps,
            end: End::default(),
        };
        rec.end = rec.scan();
        Ok(rec)
    }

    /// Reads every message once: the last readable state and where reading stopped.
    fn scan(&self) -> End {
        let mut end = End::default();
        for m in self.decoded() {
            match m {
                Ok(m) => {
                    if m.topic == Topic::State {
                        end.states += 1;
                        end.last_state_tick = Some(m.tick);
                    }
                }
                Err(d) => {
                    end.damage = Some(d);
                    break;
                }
            }
        }
        end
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

    /// The run's metadata ([`super::LAUNCH_METADATA`]) as recorded, every key.
    pub fn metadata(&self) -> &BTreeMap<String, String> {
        &self.meta
    }

    /// The clock of the log and publish times: their offset from CLOCK_MONOTONIC
    /// ([`CLOCK_OFFSET_KEY`]); None for a recording of an older recorder, whose times are
    /// CLOCK_MONOTONIC.
    pub fn clock(&self) -> Option<WallClock> {
        let offset = self.meta.get(CLOCK_OFFSET_KEY)?.parse().ok()?;
        Some(WallClock::with_offset(offset))
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The last readable state and any damage (found when the file was opened).
    pub fn end(&self) -> &End {
        &self.end
    }

    /// The gap marks ([`super::GAP_METADATA`]: restarted publishers) in file order, each as
    /// its key/value fields, up to the end of a file that was cut short.
    pub fn gaps(&self) -> &[BTreeMap<String, String>] {
        &self.gaps
    }

    /// Every message in file order (the recorder's receive order), up to the first damaged
    /// record ([`Recording::end`] says where that is).
    pub fn messages(&self) -> impl Iterator<Item = Recorded> + '_ {
        self.decoded().map_while(Result::ok)
    }

    /// Every message of an MPL channel in file order, then the damage that ends reading, if
    /// any. Channels of other topics or schemas are skipped.
    fn decoded(&self) -> impl Iterator<Item = Result<Recorded, Damage>> + '_ {
        let bytes = &self.bytes[..];
        let mut reader = Some(mcap::sans_io::MessageReader::new_with_options(
            mcap::sans_io::LinearReaderOptions::default()
                .with_record_length_limit(MAX_RECORD_BYTES)
                .with_validate_chunk_crcs(true),
        ));
        let mut fed = 0usize;
        let mut checked: BTreeMap<u16, Option<Topic>> = BTreeMap::new();
        std::iter::from_fn(move || loop {
            let m = match reader.as_mut()?.next_event() {
                None => return None,
                Some(Ok(mcap::sans_io::MessageReadEvent::ReadRequest(n))) => {
                    let n = n.min(bytes.len() - fed);
                    if let Some(r) = reader.as_mut() {
                        r.insert(n).copy_from_slice(&bytes[fed..fed + n]);
                        r.notify_read(n);
                    }
                    fed += n;
                    continue;
                }
                Some(Ok(mcap::sans_io::MessageReadEvent::Message(m))) => m,
                Some(Err(e)) => {
                    reader = None;
                    return Some(Err(damage(bytes, e.to_string())));
                }
            };
            let topic = *checked.entry(m.channel.id).or_insert_with(|| {
                let topic = Topic::from_name(&m.channel.topic)?;
                let schema_ok = m
                    .channel
                    .schema
                    .as_ref()
                    .is_some_and(|s| s.data.as_ref() == schema_text(topic).as_bytes());
                (schema_ok && m.channel.message_encoding == MESSAGE_ENCODING).then_some(topic)
            });
            let Some(topic) = topic else { continue };
            let size = topic_layout(topic).size;
            if m.data.len() > size {
                reader = None;
                return Some(Err(Damage {
                    kind: DamageKind::Corrupted,
                    detail: format!(
                        "a {} message of {} bytes, more than {size} (sequence {})",
                        topic.name(),
                        m.data.len(),
                        m.sequence
                    ),
                }));
            }
            // The writer dropped the trailing zero bytes: the exact bytes again.
            let mut data = m.data.into_owned();
            data.resize(size, 0);
            let tick = data
                .get(..8)
                .and_then(|b| b.try_into().ok())
                .map_or(0, u64::from_le_bytes);
            return Some(Ok(Recorded {
                topic,
                tick,
                data,
                sequence: m.sequence,
                log_time: m.log_time,
                publish_time: m.publish_time,
            }));
        })
    }
}
