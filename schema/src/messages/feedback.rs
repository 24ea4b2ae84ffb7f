//! The supervisor loop: `instruction` (oracle), `preference` (learner), `truth` (oracle's h*).

use iceoryx2::prelude::ZeroCopySend;

use super::message;
use crate::limits::N_BEHAVIOURS;
use crate::validate::{finite, Validate, ValidationError};
use crate::{describe, Header};

/// `instruction`: the supervisor's +1 / 0 / -1 per behaviour for one instruction period.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("mpl::Instruction")]
#[repr(C)]
pub struct Instruction {
    /// Common header.
    pub header: Header,
    /// Ins per behaviour: +1 more, 0 fine, -1 less (paper eq. 3).
    pub ins: [i32; N_BEHAVIOURS],
    /// Bit b set when behaviour b was judged this period.
    pub judged: u32,
    /// 1 when any instruction is non-zero (the supervisor intervenes), else 0.
    pub intervening: u32,
    /// Behaviour R averaged over the period, normalised.
    pub behaviour: [f64; N_BEHAVIOURS],
    /// Feature vector index of the state the instruction refers to (its tick).
    pub state_tick: u64,
}

describe!(Instruction as "mpl::Instruction" { header, ins, judged, intervening, behaviour, state_tick });
message!(Instruction);

impl Validate for Instruction {
    fn validate(&self) -> Result<(), ValidationError> {
        const M: &str = "Instruction";
        self.header.validate()?;
        if let Some(i) = self.ins.iter().position(|v| !(-1..=1).contains(v)) {
            return Err(ValidationError::new(
                M,
                format!("ins[{i}]"),
                format!("{} is not one of -1, 0, +1", self.ins[i]),
            ));
        }
        if self.judged >= 1 << N_BEHAVIOURS {
            return Err(ValidationError::new(
                M,
                "judged",
                format!("bits above {N_BEHAVIOURS} set"),
            ));
        }
        if self.intervening > 1 {
            return Err(ValidationError::new(M, "intervening", "must be 0 or 1"));
        }
        finite(M, "behaviour", &self.behaviour)
    }
}

/// `preference`: the learner's Ĥ for the current state.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("mpl::Preference")]
#[repr(C)]
pub struct Preference {
    /// Common header.
    pub header: Header,
    /// Ĥ normalised to [0, 1]: inner distance, height, speed, safety distance.
    pub h: [f64; N_BEHAVIOURS],
    /// Ĥ in physical units: m, m, m/s, m.
    pub h_physical: [f64; N_BEHAVIOURS],
    /// Adaptation updates applied for the current user so far.
    pub updates: u32,
    /// Explicit padding, always 0.
    pub reserved: u32,
}

describe!(Preference as "mpl::Preference" { header, h, h_physical, updates, reserved });
message!(Preference);

impl Validate for Preference {
    fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate()?;
        finite("Preference", "h", &self.h)?;
        finite("Preference", "h_physical", &self.h_physical)?;
        if let Some(i) = self.h.iter().position(|v| !(0.0..=1.0).contains(v)) {
            return Err(ValidationError::new(
                "Preference",
                format!("h[{i}]"),
                format!("{} is outside [0, 1]", self.h[i]),
            ));
        }
        Ok(())
    }
}

/// `truth`: the oracle's true preference h* and situation (evaluation and logging only).
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("mpl::Truth")]
#[repr(C)]
pub struct Truth {
    /// Common header.
    pub header: Header,
    /// h*(I) normalised.
    pub h_star: [f64; N_BEHAVIOURS],
    /// Situation: bit 0 near obstacle, bit 1 near target (FF=0, TF=1, FT=2, TT=3).
    pub situation: u32,
    /// Explicit padding, always 0.
    pub reserved: u32,
}

describe!(Truth as "mpl::Truth" { header, h_star, situation, reserved });
message!(Truth);

impl Validate for Truth {
    fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate()?;
        finite("Truth", "h_star", &self.h_star)?;
        if self.situation > 3 {
            return Err(ValidationError::new(
                "Truth",
                "situation",
                format!("{} is not 0..=3", self.situation),
            ));
        }
        Ok(())
    }
}
