//! Spans per tick and stage: every service records, for each tick it handles, the time it
//! waited for its inputs, the compute between its waits and publishes, each publish, and each
//! message it took (for the flow from its publish to its receipt).
//!
//! Records have a fixed size ([`Span`], 40 bytes) and go into a buffer allocated once; a full
//! buffer is appended to `<run dir>/trace/<service>.<pid>.spans` and reused, so recording a
//! span never allocates. The launcher turns the files into `trace.json` at the end of a run
//! (see `docs/latency.md`).
//!
//! Compute spans are the gaps: the time from the end of a wait or publish to the start of the
//! next wait, publish or the end of the tick ([`crate::Runtime::tick_done`]), so no service
//! marks its compute by hand and each per-tick rule of the trace lives here.

pub mod file;
pub mod wake;

use std::io::Write;
use std::path::{Path, PathBuf};

use mpl_schema::{Header, Topic};

/// What a span measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum SpanKind {
    /// A blocking wait for a message (its topic, publisher and sequence number: the message
    /// that ended it).
    Wait = 1,
    /// The service's own work between waits and publishes.
    Compute = 2,
    /// One publish: loan, stamp, send, notify.
    Publish = 3,
    /// A message taken from a queue: start is the receiver's wakeup, end the moment it was
    /// taken (start = end when it did not wake the receiver).
    Receive = 4,
    /// A sleep on a timer (physics' real-time period, an observer's poll).
    Sleep = 5,
    /// The wakeups a publish sends after the message is visible (event wakeup only).
    Notify = 6,
}

impl SpanKind {
    /// Every kind, in wire order.
    pub const ALL: [SpanKind; 6] = [
        SpanKind::Wait,
        SpanKind::Compute,
        SpanKind::Publish,
        SpanKind::Receive,
        SpanKind::Sleep,
        SpanKind::Notify,
    ];

    /// Name in trace files and tables.
    pub fn name(self) -> &'static str {
        match self {
            SpanKind::Wait => "wait",
            SpanKind::Compute => "compute",
            SpanKind::Publish => "publish",
            SpanKind::Receive => "receive",
            SpanKind::Sleep => "sleep",
            SpanKind::Notify => "notify",
        }
    }

    /// The kind with this wire value.
    pub fn from_u8(v: u8) -> Option<Self> {
        Self::ALL.into_iter().find(|k| *k as u8 == v)
    }
}

/// One span, as written to a `.spans` file (little endian, [`Span::BYTES`] bytes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Span {
    /// What it measures.
    pub kind: SpanKind,
    /// The tick it belongs to.
    pub tick: u64,
    /// CLOCK_MONOTONIC start, ns.
    pub start_ns: u64,
    /// CLOCK_MONOTONIC end, ns.
    pub end_ns: u64,
    /// The topic published or received (wait, publish, receive).
    pub topic: Option<Topic>,
    /// The publisher of the message received (wait, receive), a source id; 0 if none.
    pub peer: u8,
    /// The message's sequence number (wait, publish, receive).
    pub seq: u64,
}

impl Span {
    /// Size of one record in a `.spans` file.
    pub const BYTES: usize = 40;

    /// The record's bytes: tick, start, end, seq (u64 each), then kind, topic (index + 1,
    /// 0 = none), peer and five zero bytes.
    pub fn to_bytes(&self) -> [u8; Self::BYTES] {
        let mut b = [0u8; Self::BYTES];
        b[0..8].copy_from_slice(&self.tick.to_le_bytes());
        b[8..16].copy_from_slice(&self.start_ns.to_le_bytes());
        b[16..24].copy_from_slice(&self.end_ns.to_le_bytes());
        b[24..32].copy_from_slice(&self.seq.to_le_bytes());
        b[32] = self.kind as u8;
        b[33] = self.topic.map_or(0, |t| t.index() as u8 + 1);
        b[34] = self.peer;
        b
    }

    /// The span of a record; None for a record that is not one.
    pub fn from_bytes(b: &[u8; Self::BYTES]) -> Option<Self> {
        let u = |i: usize| u64::from_le_bytes(b[i..i + 8].try_into().expect("8 bytes"));
        let topic = match b[33] {
            0 => None,
            t => Some(*Topic::ALL.get(usize::from(t) - 1)?),
        };
        Some(Self {
            kind: SpanKind::from_u8(b[32])?,
            tick: u(0),
            start_ns: u(8),
            end_ns: u(16),
            seq: u(24),
            topic,
            peer: b[34],
        })
    }
}

/// Spans buffered before a write: 4096 records, 160 KiB.
const BUFFER_SPANS: usize = 4096;

/// One process's span recorder.
pub struct SpanLog {
    path: PathBuf,
    buffer: Vec<u8>,
    /// The file, opened on the first write.
    file: Option<std::fs::File>,
    /// The tick being handled.
    tick: u64,
    /// End of the last recorded wait, publish or sleep: a compute span starts there.
    cursor_ns: u64,
    /// True between a tick's first wait, publish or sleep and its end.
    in_tick: bool,
    /// A write failed (disk full): spans are dropped from then on, counted here.
    dropped: u64,
}

impl SpanLog {
    /// A recorder writing to `<dir>/<service>.<pid>.spans`.
    pub fn new(dir: &Path, service: &str) -> Self {
        Self {
            path: file::path(dir, service, std::process::id()),
            buffer: Vec::with_capacity(BUFFER_SPANS * Span::BYTES),
            file: None,
            tick: 0,
            cursor_ns: 0,
            in_tick: false,
            dropped: 0,
        }
    }

    fn push(&mut self, span: Span) {
        self.buffer.extend_from_slice(&span.to_bytes());
        if self.buffer.len() >= BUFFER_SPANS * Span::BYTES {
            self.flush();
        }
    }

    /// The compute span from the cursor to `now`, if the tick has begun.
    fn compute_until(&mut self, now: u64) {
        if self.in_tick && now > self.cursor_ns {
            self.push(Span {
                kind: SpanKind::Compute,
                tick: self.tick,
                start_ns: self.cursor_ns,
                end_ns: now,
                topic: None,
                peer: 0,
                seq: 0,
            });
        }
    }

    /// A wait begins at `now`: what the service did since its last span was compute.
    pub fn wait_begins(&mut self, now: u64) {
        self.compute_until(now);
        self.cursor_ns = now;
    }

    /// A wait on `topic` from `start` to `end` ended with the message of `header`.
    pub fn waited(&mut self, topic: Topic, start: u64, end: u64, header: &Header) {
        self.tick = header.tick;
        self.push(Span {
            kind: SpanKind::Wait,
            tick: header.tick,
            start_ns: start,
            end_ns: end,
            topic: Some(topic),
            peer: header.source as u8,
            seq: header.seq,
        });
        self.cursor_ns = end;
        self.in_tick = true;
    }

    /// A timer sleep from `start` to `end` (a wait for time, not for a message).
    pub fn slept(&mut self, start: u64, end: u64) {
        self.compute_until(start);
        self.push(Span {
            kind: SpanKind::Sleep,
            tick: self.tick,
            start_ns: start,
            end_ns: end,
            topic: None,
            peer: 0,
            seq: 0,
        });
        self.cursor_ns = end;
        self.in_tick = true;
    }

    /// A publish of `tick`'s message `seq` on `topic`: from `start` until the message was
    /// sent (visible to its readers) at `sent`, then its wakeups until `end`.
    pub fn published(&mut self, topic: Topic, tick: u64, seq: u64, [start, sent, end]: [u64; 3]) {
        self.compute_until(start);
        self.tick = tick;
        let mut span = Span {
            kind: SpanKind::Publish,
            tick,
            start_ns: start,
            end_ns: sent,
            topic: Some(topic),
            peer: 0,
            seq,
        };
        self.push(span);
        if end > sent {
            span.kind = SpanKind::Notify;
            (span.start_ns, span.end_ns) = (sent, end);
            self.push(span);
        }
        self.cursor_ns = end;
        self.in_tick = true;
    }

    /// A message taken from `topic`'s queue at `use_ns`; `wake_ns` is the receiver's wakeup
    /// for it ([`wake::wake_of`]).
    pub fn received(&mut self, topic: Topic, header: &Header, wake_ns: u64, use_ns: u64) {
        self.push(Span {
            kind: SpanKind::Receive,
            tick: header.tick,
            start_ns: wake_ns,
            end_ns: use_ns,
            topic: Some(topic),
            peer: header.source as u8,
            seq: header.seq,
        });
    }

    /// The tick ends at `now`: the rest was compute.
    pub fn tick_done(&mut self, now: u64) {
        self.compute_until(now);
        self.cursor_ns = now;
        self.in_tick = false;
    }

    /// Appends the buffered spans to the file (at exit and whenever the buffer is full).
    pub fn flush(&mut self) {
        if self.buffer.is_empty() {
            return;
        }
        let n = (self.buffer.len() / Span::BYTES) as u64;
        if self.dropped > 0 {
            self.dropped += n;
            self.buffer.clear();
            return;
        }
        if self.file.is_none() {
            let opened = self
                .path
                .parent()
                .map_or(Ok(()), std::fs::create_dir_all)
                .and_then(|()| {
                    std::fs::OpenOptions::new()
                        .create(true)
                        .append(true)
                        .open(&self.path)
                });
            match opened {
                Ok(f) => self.file = Some(f),
                Err(e) => return self.give_up(n, &e),
            }
        }
        if let Some(f) = &mut self.file {
            if let Err(e) = f.write_all(&self.buffer) {
                return self.give_up(n, &e);
            }
        }
        self.buffer.clear();
    }

    fn give_up(&mut self, n: u64, e: &std::io::Error) {
        tracing::warn!(path = %self.path.display(), "cannot write spans ({e}); tracing stops");
        self.dropped += n;
        self.buffer.clear();
    }

    /// Spans that could not be written.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}

impl Drop for SpanLog {
    fn drop(&mut self) {
        self.flush();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mpl_schema::SourceId;

    fn header(tick: u64, seq: u64) -> Header {
        Header {
            tick,
            seq,
            publish_ns: 0,
            origin_ns: 0,
            source: SourceId::Physics as u32,
            reserved: 0,
        }
    }

    #[test]
    fn a_span_survives_its_bytes() {
        let s = Span {
            kind: SpanKind::Receive,
            tick: 7,
            start_ns: 100,
            end_ns: 250,
            topic: Some(Topic::Command),
            peer: SourceId::Flocking as u8,
            seq: 6,
        };
        assert_eq!(Span::from_bytes(&s.to_bytes()), Some(s));
        let mut bad = s.to_bytes();
        bad[32] = 0;
        assert_eq!(Span::from_bytes(&bad), None, "kind 0 is no kind");
        let mut bad = s.to_bytes();
        bad[33] = 200;
        assert_eq!(Span::from_bytes(&bad), None, "no topic 199");
    }

    #[test]
    fn compute_is_the_time_between_waits_publishes_and_the_tick_end() {
        let dir = std::env::temp_dir().join(format!("mpl-spanlog-{}", std::process::id()));
        let mut log = SpanLog::new(&dir, "flocking");
        // Tick 3: waits 10..40 for state 3, computes 40..70, publishes 70..75, ends at 80.
        log.wait_begins(10);
        log.waited(Topic::State, 10, 40, &header(3, 3));
        log.published(Topic::Command, 3, 0, [70, 73, 75]);
        log.tick_done(80);
        // Between ticks nothing is compute: the next wait starts at 90.
        log.wait_begins(90);
        log.waited(Topic::State, 90, 95, &header(4, 4));
        log.tick_done(99);
        let path = file::path(&dir, "flocking", std::process::id());
        drop(log);
        let spans = file::read(&path).expect("spans");
        let got: Vec<_> = spans
            .iter()
            .map(|s| (s.kind, s.tick, s.start_ns, s.end_ns))
            .collect();
        assert_eq!(
            got,
            vec![
                (SpanKind::Wait, 3, 10, 40),
                (SpanKind::Compute, 3, 40, 70),
                (SpanKind::Publish, 3, 70, 73),
                (SpanKind::Notify, 3, 73, 75),
                (SpanKind::Compute, 3, 75, 80),
                (SpanKind::Wait, 4, 90, 95),
                (SpanKind::Compute, 4, 95, 99),
            ]
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
