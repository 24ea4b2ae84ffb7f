//! What the person answers: per behaviour +1 (more), −1 (less) or 0 for the running period,
//! and, in lockstep, the "send" that ends a period's wait.

/// The behaviours a person judges, in the order of `H` (as the page names them).
pub const BEHAVIOURS: [&str; 4] = ["inner_distance", "height", "speed", "safety_distance"];

/// A press of a behaviour's button or key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Direction {
    /// More of it: +1.
    More,
    /// Less of it: −1.
    Less,
}

impl Direction {
    /// The instruction value.
    pub fn value(self) -> i32 {
        match self {
            Direction::More => 1,
            Direction::Less => -1,
        }
    }
}

/// Why a "send" was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum SendRefused {
    /// Real time: what was pressed goes out when the period ends, by itself.
    #[error(
        "in real time what you pressed is sent when the period ends; there is nothing to send now"
    )]
    Realtime,
    /// Lockstep, but no period waits for an answer now, or another one does.
    #[error(
        "no period waits for an answer now (the one waiting is {waiting:?}, you answered {asked})"
    )]
    NotWaiting {
        /// The period that waits, if any.
        waiting: Option<u64>,
        /// The period the page answered.
        asked: u64,
    },
}

/// The person's answers: what will be sent for the running period and, in lockstep, the period
/// waiting for its "send".
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Answers {
    lockstep: bool,
    pending: [i32; 4],
    waiting: Option<u64>,
    sent: Option<(u64, [i32; 4])>,
    presses: u64,
}

impl Answers {
    /// No answer yet; `lockstep`: every period waits for a "send".
    pub fn new(lockstep: bool) -> Self {
        Self {
            lockstep,
            ..Self::default()
        }
    }

    /// What will be sent for the running period.
    pub fn pending(&self) -> [i32; 4] {
        self.pending
    }

    /// The period waiting for its "send" (lockstep), if any.
    pub fn waiting(&self) -> Option<u64> {
        self.waiting
    }

    /// Presses taken so far.
    pub fn presses(&self) -> u64 {
        self.presses
    }

    /// A press of behaviour `b`: sets its answer to the direction's value, or back to 0 when it
    /// already was that (a second press takes it back).
    pub fn press(&mut self, b: usize, d: Direction) {
        let v = d.value();
        self.pending[b] = if self.pending[b] == v { 0 } else { v };
        self.presses += 1;
    }

    /// Real time: the period ended; its answers (zeros where nothing was pressed), cleared.
    pub fn take(&mut self) -> [i32; 4] {
        std::mem::take(&mut self.pending)
    }

    /// Lockstep: period `period` ended and waits for the person's "send".
    pub fn ask(&mut self, period: u64) {
        self.waiting = Some(period);
        self.sent = None;
    }

    /// The person's "send" of `period`: its answers go out ("no instruction" is an answer).
    pub fn send(&mut self, period: u64) -> Result<[i32; 4], SendRefused> {
        if !self.lockstep {
            return Err(SendRefused::Realtime);
        }
        if self.waiting != Some(period) {
            return Err(SendRefused::NotWaiting {
                waiting: self.waiting,
                asked: period,
            });
        }
        let ins = self.take();
        self.waiting = None;
        self.sent = Some((period, ins));
        Ok(ins)
    }

    /// The period whose answers were sent and not yet taken by [`Self::answered`].
    pub fn answered_peek(&self) -> Option<u64> {
        self.sent.map(|(p, _)| p)
    }

    /// The answers sent for `period`, once (the pipeline's side of [`Self::send`]).
    pub fn answered(&mut self, period: u64) -> Option<[i32; 4]> {
        match self.sent {
            Some((p, ins)) if p == period => {
                self.sent = None;
                Some(ins)
            }
            _ => None,
        }
    }
}

/// The pages connected, in the order they came: the first instructs, the others watch.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Pages {
    next: u64,
    open: Vec<u64>,
}

impl Pages {
    /// A page connected: its id.
    pub fn join(&mut self) -> u64 {
        self.next += 1;
        self.open.push(self.next);
        self.next
    }

    /// A page went away; the next oldest instructs if it did.
    pub fn leave(&mut self, id: u64) {
        self.open.retain(|p| *p != id);
    }

    /// The page that instructs now.
    pub fn instructor(&self) -> Option<u64> {
        self.open.first().copied()
    }

    /// Pages connected now.
    pub fn connected(&self) -> usize {
        self.open.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_press_sets_the_answer_and_a_second_takes_it_back() {
        let mut a = Answers::new(false);
        a.press(2, Direction::More);
        a.press(0, Direction::Less);
        a.press(0, Direction::More);
        assert_eq!(a.pending(), [1, 0, 1, 0]);
        a.press(2, Direction::More);
        assert_eq!(a.take(), [1, 0, 0, 0]);
        assert_eq!(a.take(), [0; 4]);
        assert_eq!(a.send(0), Err(SendRefused::Realtime));
    }

    #[test]
    fn lockstep_sends_only_the_period_that_waits_once() {
        let mut a = Answers::new(true);
        a.press(1, Direction::Less);
        assert!(matches!(a.send(3), Err(SendRefused::NotWaiting { .. })));
        a.ask(3);
        assert_eq!(a.answered(3), None);
        assert_eq!(a.send(3), Ok([0, -1, 0, 0]));
        assert!(a.send(3).is_err());
        assert_eq!(a.answered(2), None);
        assert_eq!(a.answered(3), Some([0, -1, 0, 0]));
        assert_eq!(a.answered(3), None);
    }

    #[test]
    fn the_oldest_page_instructs_and_the_next_takes_over() {
        let mut p = Pages::default();
        let (a, b, c) = (p.join(), p.join(), p.join());
        assert_eq!(p.instructor(), Some(a));
        p.leave(b);
        assert_eq!(p.instructor(), Some(a));
        p.leave(a);
        assert_eq!((p.instructor(), p.connected()), (Some(c), 1));
        p.leave(c);
        assert_eq!(p.instructor(), None);
    }
}
