//! The one table of service settings used for every `open_or_create` of a run.

use mpl_schema::Topic;

/// Quality-of-service settings of one topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TopicSettings {
    /// Publishers the service admits (a restarted process needs a spare slot while the dead
    /// one is cleaned up).
    pub max_publishers: usize,
    /// Subscribers the service admits (pipeline, logger, recorder, `mpl echo`/`hz`).
    pub max_subscribers: usize,
    /// Nodes that may open the service.
    pub max_nodes: usize,
    /// Deepest subscriber buffer (the logger's); pipeline subscribers ask for less.
    pub max_buffer: usize,
    /// Buffer of a pipeline subscriber.
    pub pipeline_buffer: usize,
    /// Samples a late joiner receives on connect.
    pub history: usize,
    /// Oldest sample is overwritten when a buffer is full: a slow reader never blocks a writer.
    pub safe_overflow: bool,
}

/// Settings of `topic`. Every process of a run uses this table, so opens always agree.
///
/// Each topic leaves room for the hosts' tunnel (crates/hosts), which holds a publisher, two
/// subscribers, two notifiers and two listeners on every topic it relays: two publishers
/// (notifiers count as publishers) and two subscribers more than one host's processes need.
///
/// Each publisher preallocates `max_subscribers * (max_buffer + 2) + history + 2` samples in
/// shared memory, so the big per-robot topics keep these numbers small.
pub const fn settings(topic: Topic) -> TopicSettings {
    let base = TopicSettings {
        max_publishers: 4,
        max_subscribers: 10,
        max_nodes: 16,
        max_buffer: 32,
        pipeline_buffer: 4,
        history: 1,
        safe_overflow: true,
    };
    match topic {
        // Read by every service, the logger, the recorder and a tool or two.
        Topic::State => TopicSettings {
            max_subscribers: 12,
            ..base
        },
        Topic::Command => base,
        // Large and published once; late joiners need it.
        Topic::Scene => TopicSettings {
            max_buffer: 4,
            pipeline_buffer: 2,
            ..base
        },
        // Published every planning period (as often as every tick); late joiners need the
        // last one; an observer may be a whole window behind.
        Topic::Plan => TopicSettings {
            pipeline_buffer: 2,
            ..base
        },
        // Every service publishes health; the launcher must not miss a notice.
        Topic::Health => TopicSettings {
            max_publishers: 18,
            max_buffer: 64,
            pipeline_buffer: 64,
            history: 0,
            ..base
        },
        Topic::Episode => TopicSettings {
            max_publishers: 6,
            ..base
        },
        Topic::Instruction | Topic::Preference | Topic::Truth => base,
        // Every observer acknowledges, the launcher says when one is dropped; physics reads.
        Topic::Observed => TopicSettings {
            max_publishers: 8,
            history: 0,
            ..base
        },
    }
}

/// Lockstep back-pressure: physics publishes the state of sequence number `s` only once every
/// listed observer has acknowledged (`observed`) the state `s - OBSERVER_WINDOW` or a later
/// one. An observer is then at most this many states behind, and at most about as many
/// messages of any per-tick topic wait in its buffer, which holds `max_buffer` (checked below):
/// nothing is overwritten before it has taken it. (16 rather than 8, with buffers of 32 rather
/// than 16: the observers take fuller passes and physics waits less; measured with both
/// observers 0.45x -> 0.56x the rate without them, docs/perf-log/2026-12-22-issue-20-complete-logs.md.)
pub const OBSERVER_WINDOW: u64 = 16;

// Every topic a tick may publish on holds two windows (a tick's answers arrive after its state).
const _: () = {
    let mut i = 0;
    while i < mpl_schema::TOPIC_COUNT {
        let t = Topic::ALL[i];
        if !matches!(t, Topic::Scene | Topic::Episode) {
            assert!(settings(t).max_buffer as u64 >= 2 * OBSERVER_WINDOW);
        }
        i += 1;
    }
};
