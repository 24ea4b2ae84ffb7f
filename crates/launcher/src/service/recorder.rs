//! The recorder process: subscribes to every topic with the deepest buffer the topic admits
//! (a slow recorder loses its own oldest samples, never slows a publisher), writes every
//! message's raw bytes to `<run dir>/recording.mcap` and finalises the file when it stops. In a
//! series (`run.series`) each mission goes to a file of its own (see [`mission_file_name`]).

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

/// Pause between two passes over the queues when all were empty (real time).
const POLL: Duration = Duration::from_micros(250);
/// The same in lockstep, where the observer gate keeps what a longer pause would let pile up.
const LOCKSTEP_POLL: Duration = Duration::from_millis(1);

/// The recording's file name in the run directory.
pub const FILE_NAME: &str = "recording.mcap";

/// `dir/name`, or where a recorder before this one (restarted within the run) left that file,
/// `dir/<stem>.1.<ext>`, `.2.`, ...: what it wrote stays. (The launcher removed an earlier
/// run's files; something there that is not a file is no recording, and creating it fails.)
fn free_path(dir: &Path, name: &str) -> std::path::PathBuf {
    let first = dir.join(name);
    if !first.is_file() {
        return first;
    }
    let (stem, ext) = name.rsplit_once('.').unwrap_or((name, ""));
    (1u32..)
        .map(|n| dir.join(format!("{stem}.{n}.{ext}")))
        .find(|p| !p.is_file())
        .unwrap_or(first)
}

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
    /// Writes the newest message taken again (into a new mission's file), if any.
    fn write_newest(&self, out: &mut Writer) -> anyhow::Result<()>;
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
    /// Keep a copy of the newest message (the scene and the episode notices: each mission's
    /// file starts with them).
    keep: bool,
    /// The newest message, its bytes and receive stamp (when `keep`).
    kept: Option<(Box<T>, Vec<u8>, u64)>,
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
            // Tools (`mpl` commands, test probes) share one source id, and so do the tunnels of
            // several hosts:
            // their sequences interleave, so neither gaps nor restarts can be told for them.
            if h.source != SourceId::Tool as u32 && h.source != SourceId::Tunnel as u32 {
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
            if self.keep {
                self.kept = Some((Box::new(*m), m.bytes().to_vec(), m.receive_ns));
            }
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

    fn write_newest(&self, out: &mut Writer) -> anyhow::Result<()> {
        if let (Some(h), Some((_, bytes, receive_ns))) = (self.newest, &self.kept) {
            out.write(self.sub.topic(), bytes, h.seq, h.publish_ns, *receive_ns)?;
        }
        Ok(())
    }
}

fn typed_tap<T: Message>(rt: &Runtime, topic: Topic) -> anyhow::Result<TopicTap<T>> {
    let depth = mpl_runtime::settings(topic).max_buffer;
    Ok(TopicTap::<T> {
        sub: rt.subscriber_with_buffer::<T>(topic, depth)?,
        last_seq: BTreeMap::new(),
        dropped: 0,
        restarts: 0,
        depth,
        newest: None,
        keep: matches!(topic, Topic::Scene | Topic::Episode),
        kept: None,
    })
}

fn tap<T: Message>(rt: &Runtime, topic: Topic) -> anyhow::Result<Box<dyn Tap>> {
    Ok(Box::new(typed_tap::<T>(rt, topic)?))
}

/// The taps of every topic but `episode` (drained first, on its own: see [`run`]).
fn open_taps(rt: &Runtime) -> anyhow::Result<Vec<(Topic, Box<dyn Tap>)>> {
    Topic::ALL
        .into_iter()
        .filter(|&t| t != Topic::Episode)
        .map(|t| {
            let tap = match t {
                Topic::Scene => tap::<Scene>(rt, t),
                Topic::State => tap::<State>(rt, t),
                Topic::Plan => tap::<Plan>(rt, t),
                Topic::Command => tap::<Command>(rt, t),
                Topic::Instruction => tap::<Instruction>(rt, t),
                Topic::Preference => tap::<Preference>(rt, t),
                Topic::Truth => tap::<Truth>(rt, t),
                Topic::Episode => anyhow::bail!("episode is tapped on its own"),
                Topic::Health => tap::<Health>(rt, t),
                Topic::Observed => tap::<Observed>(rt, t),
            }?;
            Ok((t, tap))
        })
        .collect()
}

/// The name of a mission's file in a series: `mission-<user index, 3 digits>-<user id>.mcap`,
/// the id's characters other than ASCII letters, digits, `-`, `_` and `.` written as `_` (an
/// empty id as `_`), as the logger names its `.rrd`.
pub fn mission_file_name(user_index: u64, user_id: &str, extension: &str) -> String {
    let id: String = user_id
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "-_.".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    let id = if id.is_empty() { "_".to_string() } else { id };
    format!("mission-{user_index:03}-{id}.{extension}")
}

/// The recording's files: the run's, or in a series one per mission after the run's start.
struct Files<'a> {
    loaded: &'a Loaded,
    run_id: &'a str,
    run_dir: &'a Path,
    out: Writer,
    path: std::path::PathBuf,
    /// The one offset of every file's wall-clock times.
    clock: WallClock,
    /// Missions begun (their files).
    missions: u64,
    /// Which episode runs: a re-announced start is not a new mission.
    tracker: super::EpisodeTracker,
    /// Every file finished so far: path and whether it was finalised.
    finished: Vec<(std::path::PathBuf, bool)>,
    /// Counts over every file.
    totals: Counts,
}

impl Files<'_> {
    /// Finishes the file in hand and goes on in the file of the mission `e` begins, which
    /// starts with the scene and `e` itself.
    fn next_mission(&mut self, e: &Episode, taps: &[(Topic, Box<dyn Tap>)]) -> anyhow::Result<()> {
        let user = String::from_utf8_lossy(mpl_schema::trim_nul(&e.user_id)).into_owned();
        let path = free_path(
            self.run_dir,
            &mission_file_name(e.user_index, &user, "mcap"),
        );
        let mut out = Writer::create(
            &path,
            self.run_id,
            &self.loaded.text,
            &self.loaded.base_dir,
            self.clock,
        )
        .with_context(|| format!("cannot start the recording {}", path.display()))?;
        let mut fields = BTreeMap::new();
        for (k, v) in [
            ("mission", self.missions.to_string()),
            ("user_id", user),
            ("user_index", e.user_index.to_string()),
            ("seed", e.seed.to_string()),
            ("method", e.method.to_string()),
        ] {
            fields.insert(k.to_string(), v);
        }
        out.mark_mission(fields)?;
        for (_, t) in taps.iter().filter(|(t, _)| *t == Topic::Scene) {
            t.write_newest(&mut out)?;
        }
        let old = std::mem::replace(&mut self.out, out);
        let old_path = std::mem::replace(&mut self.path, path);
        if let Err(e) = close(old, old_path, &mut self.finished, &mut self.totals) {
            tracing::error!("{e:#}");
        }
        self.missions += 1;
        Ok(())
    }

    /// Finalises the file in hand; returns every file, finalised or not, and the counts.
    fn finish(mut self) -> (Vec<(std::path::PathBuf, bool)>, Counts, anyhow::Result<()>) {
        let done = close(self.out, self.path, &mut self.finished, &mut self.totals);
        (self.finished, self.totals, done)
    }
}

/// Messages and bytes written per topic.
type Counts = BTreeMap<Topic, mpl_record::TopicCounts>;

/// Finalises `out` (at `path`), adding it to `finished` and its counts to `totals`.
fn close(
    out: Writer,
    path: std::path::PathBuf,
    finished: &mut Vec<(std::path::PathBuf, bool)>,
    totals: &mut Counts,
) -> anyhow::Result<()> {
    match out.finish() {
        Ok(counts) => {
            for (t, c) in counts {
                let total = totals.entry(t).or_default();
                total.messages += c.messages;
                total.bytes += c.bytes;
            }
            finished.push((path, true));
            Ok(())
        }
        Err(e) => {
            let e = anyhow::Error::from(e).context(format!("finalising {}", path.display()));
            finished.push((path, false));
            Err(e)
        }
    }
}

/// Drains every topic but `episode` once; returns how many messages were written and the
/// header of the newest state taken.
fn drain_taps(
    rt: &mut Runtime,
    taps: &mut [(Topic, Box<dyn Tap>)],
    out: &mut Writer,
) -> anyhow::Result<(usize, Option<Header>)> {
    let mut written = 0;
    let mut state = None;
    for (topic, tap) in taps.iter_mut() {
        let n = tap.drain(out)?;
        if *topic == Topic::State && n > 0 {
            state = tap.newest();
            for _ in 0..n {
                rt.tick_done()?;
            }
        }
        written += n;
    }
    Ok((written, state))
}

/// Records until stopped, then finalises the file(s) and writes the recorder's report.
pub fn run(loaded: &Loaded, spec: &RunSpec, run_dir: &Path) -> anyhow::Result<()> {
    let path = free_path(run_dir, FILE_NAME);
    // Before ready: an unwritable run directory stops the run at its start.
    // The file's log and publish times are wall clock: realtime − monotonic taken once here.
    let clock = WallClock::measure(mpl_runtime::monotonic_ns);
    let out = Writer::create(&path, &spec.run_id, &loaded.text, &loaded.base_dir, clock)
        .with_context(|| format!("cannot start the recording {}", path.display()))?;
    let series = *loaded.file.run.series.get_ref();
    let mut files = Files {
        loaded,
        run_id: &spec.run_id,
        run_dir,
        out,
        path,
        clock,
        missions: 0,
        tracker: super::EpisodeTracker::default(),
        finished: Vec::new(),
        totals: BTreeMap::new(),
    };
    // In lockstep the back-pressure keeps every message: the recorder runs at normal
    // priority and takes fuller passes, leaving the pipeline the CPU (measured: 2,800 ->
    // 3,300 ticks/s with both observers, docs/perf-log/2026-12-22-issue-20-complete-logs.md).
    // In real time nothing waits for it, so it drains promptly at raised priority.
    let lockstep = loaded.file.run.mode == mpl_config::launch_file::Mode::Lockstep;
    let poll = if lockstep {
        LOCKSTEP_POLL
    } else {
        raise_priority();
        POLL
    };
    let mut rt = super::runtime(spec, "recorder")?;
    let mut taps = open_taps(&rt)?;
    let mut episodes = typed_tap::<Episode>(&rt, Topic::Episode)?;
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
            // The episode notices first. In a series the first state of a new mission waits
            // until the recorder has acknowledged its notice: what the other queues hold now
            // is of the mission before, and goes to its file.
            let before = episodes.newest().map(|h| h.seq);
            let mut written = episodes.drain(&mut files.out)?;
            let newest = episodes.newest().filter(|h| Some(h.seq) != before);
            let begun = match (&episodes.kept, newest) {
                (Some((e, _, _)), Some(_)) if series && files.tracker.is_new_start(e) => Some(**e),
                _ => None,
            };
            if let Some(e) = begun {
                loop {
                    let (n, state) = drain_taps(&mut rt, &mut taps, &mut files.out)?;
                    if let Some(h) = state {
                        acks.took_state(&h);
                    }
                    written += n;
                    if n == 0 {
                        break;
                    }
                }
                files.next_mission(&e, &taps)?;
                episodes.write_newest(&mut files.out)?;
            }
            let (n, state) = drain_taps(&mut rt, &mut taps, &mut files.out)?;
            written += n;
            if let Some(h) = state {
                acks.took_state(&h);
            }
            if let Some(h) = newest {
                acks.took_episode(h.seq);
            }
            let lost = taps.iter().map(|(_, t)| t.lost()).sum::<u64>() + episodes.lost();
            acks.send(lost)?;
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
                rt.sleep_until(std::time::Instant::now() + poll)?;
            }
        }
    })();
    let (finished, totals, done) = files.finish();
    let mut topics: serde_json::Map<String, serde_json::Value> = taps
        .iter()
        .map(|(t, tap)| (*t, tap.report()))
        .chain([(Topic::Episode, episodes.report())])
        .map(|(t, mut r)| {
            let c = totals.get(&t).copied().unwrap_or_default();
            r["written"] = json!(c.messages);
            r["bytes"] = json!(c.bytes);
            (t.name().to_string(), r)
        })
        .collect();
    topics.sort_keys();
    let lost: u64 = topics.values().filter_map(|v| v["lost"].as_u64()).sum();
    let size: u64 = finished
        .iter()
        .map(|(p, _)| std::fs::metadata(p).map(|m| m.len()).unwrap_or(0))
        .sum();
    mpl_config::run_dir::write_json(
        &mpl_config::run_dir::service_report(run_dir, "recorder"),
        &json!({
            "service": "recorder",
            "file": finished.first().map(|(p, _)| p),
            "files": finished.iter().map(|(p, _)| p).collect::<Vec<_>>(),
            "finalised": finished.iter().all(|(_, ok)| *ok),
            "file_bytes": size,
            "messages_lost": lost,
            "busy_s": busy.as_secs_f64(),
            "longest_pause_s": gap.as_secs_f64(),
            "topics": topics,
        }),
    )?;
    done?;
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
