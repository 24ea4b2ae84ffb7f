//! When a message woke its receiver: the split of a hop into transport (publish to the
//! receiver's wakeup) and queue wait (wakeup to the moment the receiver took it).

/// How the receiver stood when the message was published.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Watch {
    /// The receiver's last sleep on this subscriber's own wakeups: (start, end) ns.
    pub slept: Option<(u64, u64)>,
    /// Since when the receiver has been busy polling this subscriber (a busy-poll wait).
    pub polling_since: Option<u64>,
}

/// The receiver's wakeup for a message published at `publish_ns` and taken at `use_ns`:
///
/// - published while the receiver slept on this topic's wakeups: the end of that sleep;
/// - published while it busy-polled this topic: the moment it was taken (the poll found it);
/// - otherwise (the receiver was busy, or asleep on another topic or on a timer): None, the
///   message woke nobody and its whole hop is queue wait.
pub fn wake_of(watch: Watch, publish_ns: u64, use_ns: u64) -> Option<u64> {
    if let Some((start, end)) = watch.slept {
        if start <= publish_ns && publish_ns <= end {
            return Some(end.min(use_ns));
        }
    }
    match watch.polling_since {
        Some(since) if since <= publish_ns => Some(use_ns),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_message_that_came_during_the_sleep_on_it_woke_the_receiver() {
        let w = Watch {
            slept: Some((100, 200)),
            polling_since: None,
        };
        assert_eq!(wake_of(w, 150, 210), Some(200));
        // Published before the sleep: it was queued while the receiver was busy.
        assert_eq!(wake_of(w, 90, 210), None);
        // After the sleep: the receiver was awake and busy.
        assert_eq!(wake_of(w, 205, 210), None);
    }

    #[test]
    fn a_busy_poll_finds_a_message_when_it_takes_it() {
        let w = Watch {
            slept: None,
            polling_since: Some(100),
        };
        assert_eq!(wake_of(w, 120, 121), Some(121));
        assert_eq!(wake_of(w, 99, 121), None, "queued before the poll began");
        assert_eq!(wake_of(Watch::default(), 120, 121), None);
    }
}
