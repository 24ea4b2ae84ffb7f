//! `episode`: start, reset or stop an episode (which user, which method, which seed).

use iceoryx2::prelude::ZeroCopySend;

use super::message;
use crate::limits::ID_LEN;
use crate::validate::{code, Validate, ValidationError};
use crate::{describe, Header};

/// Codes of [`Episode::kind`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum EpisodeKind {
    /// A new episode begins.
    Start = 1,
    /// The current episode restarts from its initial conditions.
    Reset = 2,
    /// The current episode ends.
    Stop = 3,
}

/// `episode`: control of the experiment, published by the launcher or `mpl eval`.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("mpl::Episode")]
#[repr(C)]
pub struct Episode {
    /// Common header.
    pub header: Header,
    /// An [`EpisodeKind`] code.
    pub kind: u32,
    /// Index of the learning method (order of `mpl eval --methods`).
    pub method: u32,
    /// Index of the user in its user set.
    pub user_index: u64,
    /// Seed of the episode.
    pub seed: u64,
    /// User id, UTF-8, NUL padded.
    pub user_id: [u8; ID_LEN],
}

describe!(Episode as "mpl::Episode" { header, kind, method, user_index, seed, user_id });
message!(Episode);

impl Validate for Episode {
    fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate()?;
        code(
            "Episode",
            "kind",
            self.kind,
            &[
                (EpisodeKind::Start as u32, "start"),
                (EpisodeKind::Reset as u32, "reset"),
                (EpisodeKind::Stop as u32, "stop"),
            ],
        )?;
        if core::str::from_utf8(crate::messages::health::trim_nul(&self.user_id)).is_err() {
            return Err(ValidationError::new("Episode", "user_id", "not UTF-8"));
        }
        Ok(())
    }
}
