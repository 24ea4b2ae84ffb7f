//! The recorder process: subscribes to every topic with the deepest buffer the topic admits
//! (a slow recorder loses its own oldest samples, never slows a publisher), writes every
//! message's raw bytes to `<run dir>/recording.mcap` and finalises the file when it stops.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

use anyhow::Context;
use mpl_runtime::{Acknowledger, RunSpec, Runtime, Subscriber};
use mpl_schema::{
    Command, Episode, Header, Health, Instruction, Message, Observed, Plan, Preference, Scene,
    SourceId, State, Topic, Truth,
};
use serde_json::json;

use mpl_config::launch_file::Loaded;
use mpl_record::{WallClock, Writer};

/// Pause between two passes over the queues when all were empty.
const POLL: Duration = Duration::from_micros(250);

/// The recording's file name in the run directory.
pub const FILE_NAME: &str = "recording.mcap";

/// One topic's deep subscriber and its counters.
trait Tap {
    /// Writes the queued messages, at most one buffer's worth (so that one busy topic cannot
    /// starve the others); returns how many.
    fn drain(&mut self, out: &mut Writer) -> anyhow::Result<usize>;
    /// The counters for the report.
    fn report(&self) -> serde_json::Value;
    /// The header of the newest message taken, if any.
    fn newest(&self) -> Option<Header>;
    /// Messages lost so far.
    fn lost(&self) -> u64;
}

struct TopicTap<T: Message> {
    sub: Subscriber<T>,
    /// Last sequence number seen per publishing source.
    last_seq: BTreeMap<u32, u64>,
    /// Messages never recorded: sequence gaps, counted from each source's sequence 0.
    dropped: u64,
    /// Publishers seen to restart (each marked in the recording).
    restarts: u64,
    /// The subscriber's buffer depth.
    depth: usize,
    /// Header of the newest message taken.
    newest: Option<Header>,
}

impl<T: Message> Tap for TopicTap<T> {
    fn drain(&mut self, out: &mut Writer) -> anyhow::Result<usize> {
        let mut n = 0;
        while n < self.depth {
            let Some(m) = self.sub.try_recv()? else {
                break;
            };
            let h = *m.header();
            self.newest = Some(h);
            // Tools (`mpl` commands, test probes) share one source id:
            // their sequences interleave, so neither gaps nor restarts can be told for them.
            if h.source != SourceId::Tool as u32 {
                self.dropped += match self.last_seq.insert(h.source, h.seq) {
                    Some(last) if h.seq > last => h.seq - last - 1,
                    // A restarted publisher (its sequence starts again at 0): marked in the file.
                    Some(last) => {
                        self.restarts += 1;
                        out.mark_gap(self.sub.topic(), h.source, last, h.seq, m.receive_ns)?;
                        h.seq
                    }
                    // The first message of a source: the ones before it were never seen. A
                    // recorder starved while the run starts loses its oldest samples first.
                    None => h.seq,
                };
            }
            out.write(
                self.sub.topic(),
                m.bytes(),
                h.seq,
                h.publish_ns,
                m.receive_ns,
            )?;
            n += 1;
        }
        Ok(n)
    }

    fn report(&self) -> serde_json::Value {
        json!({
            "received": self.sub.stats().received,
            "invalid_dropped": self.sub.stats().invalid,
            "lost": self.dropped,
            "publisher_restarts": self.restarts,
        })
    }

    fn newest(&self) -> Option<Header> {
        self.newest
    }

    fn lost(&self) -> u64 {
        self.dropped
    }
}

fn tap<T: Message>(rt: &Runtime, topic: Topic) -> anyhow::Result<Box<dyn Tap>> {
    let depth = mpl_runtime::settings(topic).max_buffer;
    Ok(Box::new(TopicTap::<T> {
        sub: rt.subscriber_with_buffer::<T>(topic, depth)?,
        last_seq: BTreeMap::new(),
        dropped: 0,
        restarts: 0,
        depth,
        newest: None,
    }))
}

fn open_taps(rt: &Runtime) -> anyhow::Result<Vec<(Topic, Box<dyn Tap>)>> {
    Topic::ALL
        .into_iter()
        .map(|t| {
            let tap = match t {
                Topic::Scene => tap::<Scene>(rt, t),
                Topic::State => tap::<State>(rt, t),
                Topic::Plan => tap::<Plan>(rt, t),
                Topic::Command => tap::<Command>(rt, t),
                Topic::Instruction => tap::<Instruction>(rt, t),
                Topic::Preference => tap::<Preference>(rt, t),
                Topic::Truth => tap::<Truth>(rt, t),
                Topic::Episode => tap::<Episode>(rt, t),
                Topic::Health => tap::<Health>(rt, t),
                Topic::Observed => tap::<Observed>(rt, t),
            }?;
            Ok((t, tap))
        })
        .collect()
}

/// Records until stopped, then finalises the file and writes the recorder's report.
pub fn run(loaded: &Loaded, spec: &RunSpec, run_dir: &Path) -> anyhow::Result<()> {
    let path = run_dir.join(FILE_NAME);
    // Before ready: an unwritable run directory stops the run at its start.
    // The file's log and publish times are wall clock: realtime − monotonic taken once here.
    let clock = WallClock::measure(mpl_runtime::monotonic_ns);
    let mut out = Writer::create(&path, &spec.run_id, &loaded.text, &loaded.base_dir, clock)
        .with_context(|| format!("cannot start the recording {}", path.display()))?;
    raise_priority();
    let mut rt = super::runtime(spec, "recorder")?;
    let mut taps = open_taps(&rt)?;
    let mut acks = Acknowledger::new(&rt, SourceId::Recorder)?;
    rt.ready()?;
    let mut busy = Duration::ZERO;
    let mut gap = Duration::ZERO;

    let mut last = std::time::Instant::now();
    let result = (|| -> anyhow::Result<()> {
        loop {
            let t0 = std::time::Instant::now();
            gap = gap.max(t0 - last);
            // Read the flag first: what was queued before the stop is still written.
            let stopping = rt.stop_requested();
            let mut written = 0;
            let mut state = None;
            for (topic, tap) in taps.iter_mut() {
                let n = tap.drain(&mut out)?;
                if *topic == Topic::State && n > 0 {
                    state = tap.newest();
                    for _ in 0..n {
                        rt.tick_done()?;
                    }
                }
                written += n;
            }
            // Every topic was drained after the newest state: what was queued before it is in.
            if let Some(h) = state {
                acks.taken(&h, taps.iter().map(|(_, t)| t.lost()).sum())?;
            }
            busy += t0.elapsed();

            last = std::time::Instant::now();
            rt.heartbeat()?;
            if stopping {
                return Ok(());
            }
            if written == 0 {
                // A short sleep, not an event wait: the recorder drains nine topics, and a
                // nanosleep of a SCHED_FIFO task wakes on time where an event wait on one
                // topic can oversleep by a timer tick (4 ms here, 30 ticks of a fast run).
                std::thread::sleep(POLL);
            }
        }
    })();
    let topics: serde_json::Map<String, serde_json::Value> = taps
        .iter()
        .map(|(t, tap)| {
            let mut r = tap.report();
            let c = out.counts().get(t).copied().unwrap_or_default();
            r["written"] = json!(c.messages);
            r["bytes"] = json!(c.bytes);
            (t.name().to_string(), r)
        })
        .collect();
    let lost: u64 = topics.values().filter_map(|v| v["lost"].as_u64()).sum();
    let finished = out.finish();
    let size = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
    mpl_config::run_dir::write_json(
        &mpl_config::run_dir::service_report(run_dir, "recorder"),
        &json!({
            "service": "recorder",
            "file": path,
            "finalised": finished.is_ok(),
            "file_bytes": size,
            "messages_lost": lost,
            "busy_s": busy.as_secs_f64(),
            "longest_pause_s": gap.as_secs_f64(),

            "topics": topics,
        }),
    )?;
    finished.with_context(|| format!("finalising {}", path.display()))?;
    result
}

/// Asks the scheduler to run the recorder as soon as a message wakes it (SCHED_FIFO priority
/// 1, else nice -10): on a busy machine it then drains its queues before they overflow,
/// without ever making a publisher wait. It only runs while draining, so it takes little CPU
/// from the pipeline. Without the right to do so it records at normal priority and says so.
fn raise_priority() {
    let param = libc::sched_param { sched_priority: 1 };
    // SAFETY: plain syscalls on this process.
    let fifo = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } == 0;
    if !fifo && unsafe { libc::setpriority(libc::PRIO_PROCESS, 0, -10) } != 0 {
        tracing::warn!(
            "cannot raise the recorder's priority ({}); it may lose messages on a busy machine",
            std::io::Error::last_os_error()
        );
    }
}
