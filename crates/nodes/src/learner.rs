//! The learner core: the supervisor's instructions of earlier ticks first (each against the
//! features of the state it refers to), then Ĥ of the current state.

use std::collections::VecDeque;

use mpl_learner::online::{Checkpoint, CheckpointError, OnlineAdapter};
use mpl_schema::{Instruction, Preference};

/// States whose features are kept for instructions that refer to them.
pub const RECENT: usize = 256;
/// Ticks an instruction's state may be newer than the newest state this learner saw before it
/// (real time skips states; lockstep sees each, so it always finds the state itself).
pub const NEAREST: u64 = 5;

/// The preference model adapting to one supervisor.
pub struct LearnerNode {
    adapter: OnlineAdapter<f32>,
    /// (tick, features) of the newest states, oldest first.
    recent: VecDeque<(u64, [f64; 20])>,
    /// State tick of the last instruction used: instructions come in order of their state, and
    /// one sent again (a restarted oracle, or history to a restarted learner) is not used twice.
    last_instructed: Option<u64>,
}

impl LearnerNode {
    /// The learner of a meta-trained model's online adapter.
    pub fn new(adapter: OnlineAdapter<f32>) -> Self {
        Self {
            adapter,
            recent: VecDeque::with_capacity(RECENT),
            last_instructed: None,
        }
    }

    /// Takes an `instruction` into account: an intervention about a state still known adapts
    /// the model. True when it did (the adapted state changed).
    pub fn instruct(&mut self, ins: &Instruction) -> bool {
        if ins.intervening != 1 || self.last_instructed.is_some_and(|t| ins.state_tick <= t) {
            return false;
        }
        // The state it refers to; in real time this process may have skipped that one, and
        // then the newest before it (at most NEAREST ticks older) stands in.
        let Some((_, x)) = self
            .recent
            .iter()
            .rev()
            .find(|(t, _)| *t <= ins.state_tick && ins.state_tick - *t <= NEAREST)
        else {
            return false;
        };
        self.adapter.instruct(x, &ins.ins);
        self.last_instructed = Some(ins.state_tick);
        true
    }

    /// Ĥ for the state of `tick` with features `x`, written into a `preference` message
    /// (everything but the header); the state is kept for instructions about it.
    pub fn predict(&mut self, tick: u64, x: &[f64; 20], p: &mut Preference) {
        if self.recent.len() == RECENT {
            self.recent.pop_front();
        }
        self.recent.push_back((tick, *x));
        (p.h, p.h_physical) = crate::preference::of_prediction(&self.adapter.predict(x));
        p.updates = self.adapter.updates();
        p.reserved = 0;
    }

    /// A new user: back to the meta-trained weights; `forget_states` also drops the states
    /// kept (a series' next mission, whose ticks start again).
    pub fn reset(&mut self, forget_states: bool) {
        self.adapter.reset();
        self.last_instructed = None;
        if forget_states {
            self.recent.clear();
        }
    }

    /// Resumes an adapted user from a checkpoint whose last instruction was about the state
    /// of `tick`.
    pub fn restore(&mut self, c: &Checkpoint, tick: Option<u64>) -> Result<(), CheckpointError> {
        self.adapter.restore(c)?;
        self.last_instructed = tick;
        Ok(())
    }

    /// The adapted state, for a checkpoint.
    pub fn checkpoint(&self) -> Checkpoint {
        self.adapter.checkpoint()
    }

    /// Updates taken for the current user.
    pub fn updates(&self) -> u32 {
        self.adapter.updates()
    }
}
