//! Recorded messages in tick order: the recorder writes them in the order it received them,
//! which trails the pipeline by at most a few buffers; a window of ticks sorts them again.

use std::collections::BTreeMap;

use mpl_schema::Topic;

use mpl_record::Recorded;

/// Ticks a message may trail the newest recorded state in the file (the recorder drains at
/// most one buffer, 16 messages, per topic and pass).
const WINDOW: u64 = 256;

/// Publication rank within a tick: causes before effects, as the pipeline publishes them.
pub fn rank(topic: Topic) -> u8 {
    match topic {
        Topic::Scene => 0,
        Topic::State => 1,
        Topic::Plan => 2,
        Topic::Preference => 3,
        Topic::Command => 4,
        Topic::Instruction => 5,
        Topic::Truth => 6,
        Topic::Episode => 7,
        Topic::Health => 8,
        Topic::Observed => 9,
    }
}

/// Per-tick topics: a second message of the same tick is a resend (physics publishes a state
/// again while it waits for a restarted peer) and is not replayed twice.
fn once_per_tick(topic: Topic) -> bool {
    matches!(
        topic,
        Topic::State | Topic::Command | Topic::Preference | Topic::Truth | Topic::Instruction
    )
}

/// Iterator over the recorded messages sorted by (tick, rank), resends dropped.
pub struct TickOrder<I: Iterator<Item = Recorded>> {
    inner: I,
    pending: BTreeMap<(u64, u8, u64), Recorded>,
    seen: std::collections::HashSet<(Topic, u64)>,
    newest: u64,
    arrival: u64,
    done: bool,
}

impl<I: Iterator<Item = Recorded>> TickOrder<I> {
    /// Sorts `inner`.
    pub fn new(inner: I) -> Self {
        Self {
            inner,
            pending: BTreeMap::new(),
            seen: Default::default(),
            newest: 0,
            arrival: 0,
            done: false,
        }
    }
}

impl<I: Iterator<Item = Recorded>> Iterator for TickOrder<I> {
    type Item = Recorded;

    fn next(&mut self) -> Option<Recorded> {
        loop {
            if let Some((&(tick, _, _), _)) = self.pending.first_key_value() {
                if self.done || tick + WINDOW < self.newest {
                    return self.pending.pop_first().map(|(_, m)| m);
                }
            } else if self.done {
                return None;
            }
            match self.inner.next() {
                Some(m) => {
                    if once_per_tick(m.topic) && !self.seen.insert((m.topic, m.tick)) {
                        continue;
                    }
                    if m.topic == Topic::State {
                        self.newest = self.newest.max(m.tick);
                    }
                    self.arrival += 1;
                    self.pending
                        .insert((m.tick, rank(m.topic), self.arrival), m);
                }
                None => self.done = true,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg(topic: Topic, tick: u64) -> Recorded {
        Recorded {
            topic,
            tick,
            data: Vec::new(),
            sequence: 0,
            log_time: 0,
            publish_time: 0,
        }
    }

    #[test]
    fn sorts_by_tick_then_cause_and_drops_resends() {
        let file = vec![
            msg(Topic::State, 0),
            msg(Topic::State, 1),
            msg(Topic::Command, 0),
            msg(Topic::Truth, 0),
            msg(Topic::State, 1),
            msg(Topic::Command, 1),
        ];
        let got: Vec<(Topic, u64)> = TickOrder::new(file.into_iter())
            .map(|m| (m.topic, m.tick))
            .collect();
        assert_eq!(
            got,
            vec![
                (Topic::State, 0),
                (Topic::Command, 0),
                (Topic::Truth, 0),
                (Topic::State, 1),
                (Topic::Command, 1),
            ]
        );
    }
}
