//! `health`: ready, heartbeat and stopping notices of every service.

use iceoryx2::prelude::ZeroCopySend;

use super::message;
use crate::header::SourceId;
use crate::limits::ID_LEN;
use crate::topic::TOPIC_COUNT;
use crate::validate::{code, Validate, ValidationError};
use crate::{describe, Header};

/// Codes of [`Health::state`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum HealthState {
    /// The service has opened all its ports and waits for input.
    Ready = 1,
    /// Periodic sign of life.
    Heartbeat = 2,
    /// The service is shutting down (normal end or a stop request).
    Stopping = 3,
}

impl HealthState {
    /// The state with this wire value, if any.
    pub fn from_u32(v: u32) -> Option<Self> {
        [Self::Ready, Self::Heartbeat, Self::Stopping]
            .into_iter()
            .find(|s| *s as u32 == v)
    }
}

/// [`Health::waiting`] of a service that waits for a person (the console in lockstep, for
/// the supervisor's answer): the run is not stuck, however long that takes.
pub const WAITING_FOR_PERSON: u32 = u32::MAX;

/// `health`: one notice of one service.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("mpl::Health")]
#[repr(C)]
pub struct Health {
    /// Common header; `source` is the service.
    pub header: Header,
    /// A [`HealthState`] code.
    pub state: u32,
    /// OS process id of the service.
    pub pid: u32,
    /// Ticks the service has processed so far.
    pub ticks: u64,
    /// Service instance name from launch.toml, UTF-8, NUL padded.
    pub name: [u8; ID_LEN],
    /// The topic the service waits on right now: its index in `Topic::ALL` plus one, 0 when
    /// it is not waiting, [`WAITING_FOR_PERSON`] while it waits for a person's answer.
    pub waiting: u32,
    /// Zero.
    pub reserved: u32,
    /// Per topic (indexed as `Topic::ALL`): valid messages this process received so far.
    pub received: [u64; TOPIC_COUNT],
    /// Per topic (indexed as `Topic::ALL`): invalid messages this process dropped so far.
    pub invalid: [u64; TOPIC_COUNT],
}

describe!(Health as "mpl::Health" { header, state, pid, ticks, name, waiting, reserved, received, invalid });
message!(Health);

impl Health {
    /// The topic the service waits on, if it waits.
    pub fn waiting_topic(&self) -> Option<crate::Topic> {
        (self.waiting as usize)
            .checked_sub(1)
            .and_then(crate::Topic::from_index)
    }

    /// True while the service waits for a person's answer.
    pub fn waits_for_person(&self) -> bool {
        self.waiting == WAITING_FOR_PERSON
    }

    /// The instance name as text.
    pub fn name_str(&self) -> &str {
        core::str::from_utf8(trim_nul(&self.name)).unwrap_or("?")
    }
}

/// The bytes of a NUL-padded identifier up to the first NUL.
pub fn trim_nul(bytes: &[u8]) -> &[u8] {
    let end = bytes.iter().position(|b| *b == 0).unwrap_or(bytes.len());
    &bytes[..end]
}

/// Copies `text` into a NUL-padded identifier, truncating at a character boundary.
pub fn write_id(dst: &mut [u8; ID_LEN], text: &str) {
    *dst = [0; ID_LEN];
    let mut end = text.len().min(ID_LEN);
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    dst[..end].copy_from_slice(&text.as_bytes()[..end]);
}

impl Validate for Health {
    fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate()?;
        code(
            "Health",
            "state",
            self.state,
            &[
                (HealthState::Ready as u32, "ready"),
                (HealthState::Heartbeat as u32, "heartbeat"),
                (HealthState::Stopping as u32, "stopping"),
            ],
        )?;
        if SourceId::from_u32(self.header.source).is_none() {
            return Err(ValidationError::new(
                "Health",
                "header.source",
                "unknown service",
            ));
        }
        if core::str::from_utf8(trim_nul(&self.name)).is_err() {
            return Err(ValidationError::new("Health", "name", "not UTF-8"));
        }
        if self.waiting as usize > TOPIC_COUNT && self.waiting != WAITING_FOR_PERSON {
            return Err(ValidationError::new(
                "Health",
                "waiting",
                "not a topic (0: none, 1..=10: Topic::ALL, u32::MAX: a person)",
            ));
        }
        Ok(())
    }
}
