//! The oracle library: simulated supervisors.
//!
//! A [`User`] is the latent tuple (type, a, c, b) of the `mpl-synth-1` task family
//! (`peers/meta/README.md`); its true preference h*(I) is [`synth::h_star`] applied to the
//! live feature vector I. The [`instruction`] module is the supervisor's rule (paper eq. 3,
//! spec/mpl.md section 4), [`interventions`] turns instructions into interventions, and
//! [`supervisor::Supervisor`] runs one episode tick by tick. Nothing here knows iceoryx2.

pub mod causes;
pub mod instruction;
pub mod interventions;
pub mod period;
pub mod sampler;
pub mod states;
pub mod supervisor;
pub mod synth;
pub mod user;
pub mod user_file;

pub use causes::{Cause, CauseTracker, PeriodFacts};
pub use instruction::{instruct, Judgement, PATIENCE_BAND, THRESHOLD};
pub use interventions::{Intervention, InterventionLog};
pub use period::{PeriodClock, PeriodEnd};
pub use sampler::{sample_user, sample_users, Split, MAX_SAMPLE_INDEX};
pub use supervisor::{PeriodReport, Supervisor, SupervisorConfig};
pub use synth::{h_star, situation_of, Family, Situation};
pub use user::{User, UserError, UserType};
pub use user_file::{load_users, save_users, UserFileError};
