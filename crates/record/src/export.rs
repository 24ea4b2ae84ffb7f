//! `mpl export`: a recording rewritten with a standard encoding that MCAP tools decode
//! without knowing MPL (Foxglove, the `mcap` CLI, Python's `mcap` and `jsonschema`): every
//! message as JSON ([`crate::json`]), every channel's schema a JSON Schema
//! ([`crate::json_schema`]), sequence numbers, log and publish times and the run's metadata
//! as recorded, plus an [`EXPORT_METADATA`] record saying what was exported.

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::Path;

use mpl_files::AtomicFile;
use mpl_schema::Topic;

use crate::json::{Renderer, Shape};
use crate::{
    json_schema, schema_name, topic_layout, RecordError, Recording, GAP_METADATA, LAUNCH_METADATA,
};

/// Message encoding of an export's channels.
pub const JSON_ENCODING: &str = "json";
/// Schema encoding of an export's channels.
pub const JSON_SCHEMA_ENCODING: &str = "jsonschema";
/// Name of the metadata record of an export: the recording it was made from, the messages
/// written, and where the recording stopped being readable, if it did.
pub const EXPORT_METADATA: &str = "mpl.export";

/// What an export wrote.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Exported {
    /// Messages written, per topic (every readable message of the recording).
    pub messages: BTreeMap<Topic, u64>,
    /// Numbers that were NaN or infinite, written as `null` (none in a recording of the
    /// recorder, which takes only validated messages).
    pub not_finite: u64,
    /// Bytes of the exported file.
    pub bytes: u64,
}

/// Writes `rec` to `out` as JSON messages with JSON Schemas, one channel per topic (the
/// recorded topic names), through a temporary file beside `out` renamed at the end: `out`
/// appears whole or not at all (an existing file is replaced). `progress` is called after
/// each message. A damaged recording is exported up to where it stops being readable
/// ([`Recording::end`]; the export's metadata says so).
pub fn export(
    rec: &Recording,
    out: &Path,
    mut progress: impl FnMut(Topic),
) -> Result<Exported, RecordError> {
    let shown = out.display().to_string();
    let io = |cause| RecordError::Io {
        path: shown.clone(),
        cause,
    };
    let err = |e: mcap::McapError| RecordError::Mcap {
        path: shown.clone(),
        detail: e.to_string(),
    };
    let file = AtomicFile::create(out).map_err(io)?;
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .library(concat!("mpl ", env!("CARGO_PKG_VERSION"), " export"))
        .create(BufWriter::new(file))
        .map_err(err)?;
    w.write_metadata(&mcap::records::Metadata {
        name: LAUNCH_METADATA.to_string(),
        metadata: rec.metadata().clone(),
    })
    .map_err(err)?;
    for gap in rec.gaps() {
        w.write_metadata(&mcap::records::Metadata {
            name: GAP_METADATA.to_string(),
            metadata: gap.clone(),
        })
        .map_err(err)?;
    }
    let mut channels = BTreeMap::new();
    for topic in Topic::ALL {
        let layout = topic_layout(topic);
        let schema = json_schema(layout.name)
            .unwrap_or_else(|| unreachable!("every topic's message is in the schema"));
        let schema = w
            .add_schema(
                &schema_name(&layout),
                JSON_SCHEMA_ENCODING,
                schema.to_string().as_bytes(),
            )
            .map_err(err)?;
        let meta = BTreeMap::from([(
            "mpl.schema".to_string(),
            mpl_schema::schema_hash().to_string(),
        )]);
        let id = w
            .add_channel(schema, topic.name(), JSON_ENCODING, &meta)
            .map_err(err)?;
        channels.insert(topic, id);
    }
    let renderer = Renderer::new(Shape::Vectors);
    let mut done = Exported::default();
    for m in rec.messages() {
        let json = renderer.render(m.topic.message_name(), &m.data);
        done.not_finite += json.not_finite;
        let header = mcap::records::MessageHeader {
            channel_id: channels[&m.topic],
            sequence: m.sequence,
            log_time: m.log_time,
            publish_time: m.publish_time,
        };
        w.write_to_known_channel(&header, json.value.to_string().as_bytes())
            .map_err(err)?;
        *done.messages.entry(m.topic).or_default() += 1;
        progress(m.topic);
    }
    let mut meta = BTreeMap::from([
        ("source".to_string(), rec.path().display().to_string()),
        (
            "messages".to_string(),
            done.messages.values().sum::<u64>().to_string(),
        ),
        (
            "not_finite_as_null".to_string(),
            done.not_finite.to_string(),
        ),
        (
            "exported_by".to_string(),
            concat!("mpl ", env!("CARGO_PKG_VERSION")).to_string(),
        ),
    ]);
    if let Some(d) = &rec.end().damage {
        meta.insert("source_damage".to_string(), d.kind.name().to_string());
        meta.insert("source_damage_detail".to_string(), d.detail.clone());
    }
    w.write_metadata(&mcap::records::Metadata {
        name: EXPORT_METADATA.to_string(),
        metadata: meta,
    })
    .map_err(err)?;
    w.finish().map_err(err)?;
    let file = w
        .into_inner()
        .into_inner()
        .map_err(|e| io(e.into_error()))?;
    file.commit().map_err(io)?;
    done.bytes = std::fs::metadata(out).map_or(0, |m| m.len());
    Ok(done)
}
