//! `observed`: an observer's acknowledgement of what it has taken, the back-pressure of a
//! lockstep run (physics publishes no state more than a window ahead of every observer).

use iceoryx2::prelude::ZeroCopySend;

use super::message;
use crate::validate::{Validate, ValidationError};
use crate::{describe, Header, SourceId};

/// `observed`: the observer `observer` has taken every message queued for it up to the state
/// of sequence number `state_seq` (tick `header.tick`) and the episode notice `episode_seq`;
/// or, from the launcher with `dropped` set, that observer is gone and no one waits for it
/// any more.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("mpl::Observed")]
#[repr(C)]
pub struct Observed {
    /// Common header (`tick`: the tick of the newest state taken).
    pub header: Header,
    /// The observer this is about, a [`SourceId`] value.
    pub observer: u32,
    /// 1: the launcher dropped that observer for good (it died); else 0.
    pub dropped: u32,
    /// Header sequence number of the newest `state` the observer has taken ([`NONE_TAKEN`]:
    /// none yet).
    pub state_seq: u64,
    /// Header sequence number of the newest `episode` the observer has taken ([`NONE_TAKEN`]:
    /// none yet). In a series a mission's first state waits for it: everything of the
    /// mission before is then in the observer's files, and nothing of the new one yet.
    pub episode_seq: u64,
    /// Messages the observer has lost so far (sequence gaps over every topic).
    pub lost: u64,
}

describe!(Observed as "mpl::Observed" { header, observer, dropped, state_seq, episode_seq, lost });

/// `state_seq` or `episode_seq` of an observer that has taken no such message yet.
pub const NONE_TAKEN: u64 = u64::MAX;
message!(Observed);

impl Validate for Observed {
    fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate()?;
        if SourceId::from_u32(self.observer).is_none() {
            return Err(ValidationError::new(
                "Observed",
                "observer",
                format!(
                    "unknown source id {} (allowed 1..={})",
                    self.observer,
                    SourceId::ALL.len()
                ),
            ));
        }
        if self.dropped > 1 {
            return Err(ValidationError::new(
                "Observed",
                "dropped",
                "must be 0 or 1",
            ));
        }
        Ok(())
    }
}
