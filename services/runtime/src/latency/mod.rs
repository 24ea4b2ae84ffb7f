//! Latency profiling from header stamps alone: every subscriber records, per publisher, the
//! hop latency (publish stamp to receive time) and, for messages caused by a `state`, the end
//! to end latency (that state's publish stamp, the header's `origin_ns`, to receive time).
//!
//! Histograms have a fixed range ([`histogram::new_histogram`]); recording a sample never
//! allocates (one allocation per publisher, on its first message).

pub mod file;
pub mod histogram;
pub mod table;

use hdrhistogram::Histogram;
use mpl_schema::{Header, SourceId, Topic};

/// What a histogram measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Kind {
    /// Publish stamp to receive time of one message.
    Hop,
    /// Publish stamp of the causing `state` (`origin_ns`) to receive time.
    EndToEnd,
    /// Publish stamp to the receiver's wakeup, for the messages that woke it
    /// ([`crate::trace::wake::wake_of`]).
    Transport,
    /// The receiver's wakeup (or the publish stamp, for a message that woke nobody) to the
    /// moment it took the message.
    Queue,
}

impl Kind {
    /// Name in files and tables.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Hop => "hop",
            Kind::EndToEnd => "end_to_end",
            Kind::Transport => "transport",
            Kind::Queue => "queue",
        }
    }

    /// The kind with this name.
    pub fn from_name(name: &str) -> Option<Self> {
        [Kind::Hop, Kind::EndToEnd, Kind::Transport, Kind::Queue]
            .into_iter()
            .find(|k| k.name() == name)
    }
}

/// The histograms of the messages of one publisher on one topic.
pub struct PublisherLatency {
    /// Publish to receive, ns.
    pub hop: Histogram<u64>,
    /// Origin (causing state published) to receive, ns.
    pub end_to_end: Histogram<u64>,
    /// Publish to the receiver's wakeup, ns (messages that woke it).
    pub transport: Histogram<u64>,
    /// Wakeup (or publish) to receive, ns.
    pub queue: Histogram<u64>,
    /// Messages never received: gaps in the publisher's sequence numbers.
    pub lost: u64,
    next_seq: Option<u64>,
}

impl PublisherLatency {
    fn new() -> Self {
        Self {
            hop: histogram::new_histogram(),
            end_to_end: histogram::new_histogram(),
            transport: histogram::new_histogram(),
            queue: histogram::new_histogram(),
            lost: 0,
            next_seq: None,
        }
    }

    fn record(&mut self, h: &Header, receive_ns: u64, wake_ns: Option<u64>) {
        self.hop
            .saturating_record(receive_ns.saturating_sub(h.publish_ns));
        if let Some(w) = wake_ns {
            self.transport
                .saturating_record(w.saturating_sub(h.publish_ns));
        }
        let woken = wake_ns.unwrap_or(h.publish_ns).max(h.publish_ns);
        self.queue
            .saturating_record(receive_ns.saturating_sub(woken));
        if h.origin_ns != h.publish_ns && h.origin_ns != 0 {
            self.end_to_end
                .saturating_record(receive_ns.saturating_sub(h.origin_ns));
        }
        if let Some(next) = self.next_seq {
            // A smaller sequence number: the publisher restarted and counts from 0 again.
            if h.seq > next {
                self.lost += h.seq - next;
            }
        }
        self.next_seq = Some(h.seq + 1);
    }
}

/// The latency of everything one subscriber receives on its topic, per publisher.
pub struct TopicLatency {
    topic: Topic,
    by_source: [Option<Box<PublisherLatency>>; SourceId::ALL.len()],
}

impl TopicLatency {
    /// An empty recorder for `topic`.
    pub fn new(topic: Topic) -> Self {
        Self {
            topic,
            by_source: Default::default(),
        }
    }

    /// Records one received message (its header was validated: the source id is known);
    /// `wake_ns`: the receiver's wakeup for it, if the message woke it.
    pub fn record(&mut self, header: &Header, receive_ns: u64, wake_ns: Option<u64>) {
        let Some(i) = (header.source as usize).checked_sub(1) else {
            return;
        };
        let Some(slot) = self.by_source.get_mut(i) else {
            return;
        };
        slot.get_or_insert_with(|| Box::new(PublisherLatency::new()))
            .record(header, receive_ns, wake_ns);
    }

    /// The topic.
    pub fn topic(&self) -> Topic {
        self.topic
    }

    /// Every publisher heard from, with its histograms.
    pub fn publishers(&self) -> impl Iterator<Item = (SourceId, &PublisherLatency)> {
        SourceId::ALL
            .iter()
            .zip(&self.by_source)
            .filter_map(|(s, p)| p.as_deref().map(|p| (*s, p)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(source: SourceId, seq: u64, publish_ns: u64, origin_ns: u64) -> Header {
        Header {
            tick: seq,
            seq,
            publish_ns,
            origin_ns,
            source: source as u32,
            reserved: 0,
        }
    }

    #[test]
    fn hops_and_end_to_end_come_from_the_stamps() {
        let mut t = TopicLatency::new(Topic::Command);
        // The state of tick k was published at 1 ms + k; flocking answered 30 µs later and
        // the command was received 5 µs after that.
        for k in 0..100u64 {
            let origin = 1_000_000 + k * 50_000_000;
            let publish = origin + 30_000;
            t.record(
                &header(SourceId::Flocking, k, publish, origin),
                publish + 5_000,
                None,
            );
        }
        let pubs: Vec<_> = t.publishers().collect();
        assert_eq!(pubs.len(), 1);
        let (src, p) = pubs[0];
        assert_eq!(src, SourceId::Flocking);
        assert_eq!(p.hop.len(), 100);
        assert_eq!(
            p.hop.value_at_quantile(0.5),
            p.hop.highest_equivalent(5_000)
        );
        assert_eq!(p.end_to_end.len(), 100);
        assert_eq!(
            p.end_to_end.value_at_quantile(0.5),
            p.end_to_end.highest_equivalent(35_000)
        );
        assert_eq!(p.lost, 0);
    }

    #[test]
    fn a_message_that_is_its_own_origin_has_no_end_to_end_sample() {
        let mut t = TopicLatency::new(Topic::State);
        t.record(&header(SourceId::Physics, 0, 1_000, 1_000), 3_000, None);
        let (_, p) = t.publishers().next().unwrap();
        assert_eq!(p.hop.len(), 1);
        assert!(p.end_to_end.is_empty());
    }

    #[test]
    fn publishers_are_kept_apart_and_sequence_gaps_count_as_lost() {
        let mut t = TopicLatency::new(Topic::Health);
        for seq in [0u64, 1, 2, 5, 6] {
            t.record(&header(SourceId::Physics, seq, 10, 10), 20, None);
        }
        // A restart: sequence numbers start again, nothing is lost.
        t.record(&header(SourceId::Physics, 0, 10, 10), 20, None);
        t.record(&header(SourceId::Oracle, 3, 10, 10), 1_010, None);
        let got: Vec<_> = t
            .publishers()
            .map(|(s, p)| (s, p.hop.len(), p.lost))
            .collect();
        assert_eq!(
            got,
            vec![(SourceId::Physics, 6, 2), (SourceId::Oracle, 1, 0)]
        );
    }

    #[test]
    fn a_receive_stamp_before_the_publish_stamp_records_zero() {
        let mut t = TopicLatency::new(Topic::State);
        t.record(&header(SourceId::Physics, 0, 5_000, 5_000), 4_000, None);
        let (_, p) = t.publishers().next().unwrap();
        assert_eq!(p.hop.max(), 0);
    }

    #[test]
    fn an_unknown_source_is_ignored() {
        let mut t = TopicLatency::new(Topic::State);
        let mut h = header(SourceId::Physics, 0, 1, 1);
        h.source = 0;
        t.record(&h, 2, None);
        h.source = 99;
        t.record(&h, 2, None);
        assert_eq!(t.publishers().count(), 0);
    }
}
