//! The messages of the pipeline, one module per topic family.

mod command;
mod episode;
mod feedback;
pub(crate) mod health;
mod observed;
mod plan;
mod scene;
mod state;

pub use command::Command;
pub use episode::{Episode, EpisodeKind};
pub use feedback::{Instruction, Preference, Truth};
pub use health::{trim_nul, write_id, Health, HealthState, WAITING_FOR_PERSON};
pub use observed::{Observed, NONE_TAKEN};
pub use plan::Plan;
pub use scene::{Obstacle, ObstacleShape, Scene, Target, TargetKind};
pub use state::{robot_flags, RobotState, State};

/// Implements [`Message`](crate::Message) for a struct whose first field is `header`.
macro_rules! message {
    ($name:ident) => {
        // SAFETY: every message struct is #[repr(C)] and made only of numbers and arrays of
        // numbers, for which all-zero bytes are a valid value.
        unsafe impl $crate::Message for $name {
            fn header(&self) -> &$crate::Header {
                &self.header
            }
            fn header_mut(&mut self) -> &mut $crate::Header {
                &mut self.header
            }
        }
    };
}
pub(crate) use message;
