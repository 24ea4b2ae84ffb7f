//! The run's timeline: the services' span files (`mpl_runtime::trace`) turned, at the end of
//! a run, into `trace.json` (Chrome trace-event format, [`chrome`]), each stage's compute per
//! tick ([`stages`]) and the critical path of a tick ([`path`]), both in `latency.json`.

pub mod chrome;
pub mod path;
pub mod rerun_log;
pub mod stages;

use std::collections::HashMap;
use std::path::Path;

use anyhow::Context;
use mpl_runtime::trace::{file, Span, SpanKind};
use mpl_schema::{SourceId, Topic};
use serde_json::Value;

use mpl_config::launch_file::Loaded;

/// The spans of one process of the run.
#[derive(Debug, Clone)]
pub struct Track {
    /// Its service's name.
    pub service: String,
    /// The source id it stamps on what it publishes.
    pub source: SourceId,
    /// Its process id.
    pub pid: u32,
    /// Its spans, in the order it recorded them.
    pub spans: Vec<Span>,
}

/// The source id of service `name` (a user's own node: [`SourceId::User`]).
fn source_of(name: &str) -> SourceId {
    mpl_config::registry::built_in(name).map_or(SourceId::User, |b| b.source)
}

/// Every track of the run in `run_dir` (none when it was not traced).
pub fn load(run_dir: &Path) -> anyhow::Result<Vec<Track>> {
    let dir = file::dir(run_dir);
    let files = file::list(&dir).with_context(|| format!("listing {}", dir.display()))?;
    files
        .into_iter()
        .map(|(service, pid, path)| {
            let spans = file::read(&path).with_context(|| format!("reading {}", path.display()))?;
            Ok(Track {
                source: source_of(&service),
                service,
                pid,
                spans,
            })
        })
        .collect()
}

/// Where a message was published: track and span index, by topic, publisher and sequence
/// number (a restarted publisher counts from 0 again: every publish of that key is kept).
pub struct Publishes {
    by_key: HashMap<(Topic, u8, u64), Vec<(usize, usize)>>,
}

impl Publishes {
    /// Indexes the publish spans of `tracks`.
    pub fn of(tracks: &[Track]) -> Self {
        let mut by_key: HashMap<_, Vec<_>> = HashMap::new();
        for (t, track) in tracks.iter().enumerate() {
            for (i, s) in track.spans.iter().enumerate() {
                if let (SpanKind::Publish, Some(topic)) = (s.kind, s.topic) {
                    by_key
                        .entry((topic, track.source as u8, s.seq))
                        .or_default()
                        .push((t, i));
                }
            }
        }
        Self { by_key }
    }

    /// The publish of the message a wait or receive span took: the latest of its key that
    /// started before it was taken.
    pub fn of_message(&self, tracks: &[Track], taken: &Span) -> Option<(usize, usize)> {
        let topic = taken.topic?;
        self.by_key
            .get(&(topic, taken.peer, taken.seq))?
            .iter()
            .copied()
            .filter(|&(t, i)| tracks[t].spans[i].start_ns <= taken.end_ns)
            .max_by_key(|&(t, i)| tracks[t].spans[i].start_ns)
    }
}

/// Writes `<run dir>/trace.json` and adds `stages` and `critical_path` to the latency
/// document `doc`; nothing when the run was not traced.
pub fn write(run_dir: &Path, loaded: &Loaded, run_id: &str, doc: &mut Value) -> anyhow::Result<()> {
    if !*loaded.file.run.trace.get_ref() {
        return Ok(());
    }
    let tracks = load(run_dir)?;
    if tracks.is_empty() {
        return Ok(());
    }
    let publishes = Publishes::of(&tracks);
    let text = chrome::render(&tracks, &publishes, run_id);
    mpl_config::run_dir::write_atomic(&run_dir.join("trace.json"), text.as_bytes())?;
    let times = stages::times(&tracks);
    doc["stages"] = stages::of(&times);
    let run = &loaded.file.run;
    let period_ns = (*run.tick_s.get_ref() / *run.speed.get_ref() * 1e9) as u64;
    doc["critical_path"] = path::of(&tracks, &publishes, &times, run.mode, period_ns);
    Ok(())
}
