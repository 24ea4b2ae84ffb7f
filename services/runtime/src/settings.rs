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
pub fn settings(topic: Topic) -> TopicSettings {
    let base = TopicSettings {
        max_publishers: 4,
        max_subscribers: 16,
        max_nodes: 24,
        max_buffer: 64,
        pipeline_buffer: 8,
        history: 1,
        safe_overflow: true,
    };
    match topic {
        // Big per-robot payloads: keep the preallocated chunk count moderate.
        Topic::State | Topic::Command => TopicSettings { max_buffer: 32, ..base },
        // Large and published once; late joiners need the last one.
        Topic::Scene | Topic::Plan => TopicSettings { max_buffer: 4, pipeline_buffer: 2, ..base },
        // Every service publishes health; the launcher must not miss a notice.
        Topic::Health => TopicSettings { max_publishers: 16, max_buffer: 256, pipeline_buffer: 256, history: 0, ..base },
        Topic::Episode => TopicSettings { max_buffer: 16, pipeline_buffer: 16, ..base },
        Topic::Instruction | Topic::Preference | Topic::Truth => base,
    }
}
