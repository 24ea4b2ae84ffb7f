//! A simulated user: type, aggressiveness a, obstacle anxiety c, offset b.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// The three supervisor types of the paper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UserType {
    /// Likes it fast, low and loose.
    Aggressive,
    /// In between.
    Medium,
    /// Likes it slow, high and tight.
    Reserved,
}

impl UserType {
    /// Every type, in the order of `mpl-synth-1` (type index 0, 1, 2).
    pub const ALL: [UserType; 3] = [UserType::Aggressive, UserType::Medium, UserType::Reserved];

    /// Name as in user files.
    pub fn name(self) -> &'static str {
        match self {
            UserType::Aggressive => "aggressive",
            UserType::Medium => "medium",
            UserType::Reserved => "reserved",
        }
    }

    /// Centre of the aggressiveness latent for this type (A_TYPE).
    pub fn a_centre(self) -> f64 {
        match self {
            UserType::Aggressive => 0.8,
            UserType::Medium => 0.0,
            UserType::Reserved => -0.8,
        }
    }

    /// The type with `mpl-synth-1` index `i`.
    pub fn from_index(i: usize) -> Option<Self> {
        Self::ALL.get(i).copied()
    }
}

/// Why a user is not valid.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("user {id:?}: {}", self.field_and_reason())]
pub struct UserError {
    /// The user's id.
    pub id: String,
    /// The offending field.
    pub field: &'static str,
    /// What is wrong and what is allowed.
    pub reason: String,
}

impl UserError {
    /// "a = 1.5 is out of range ...", "b[2] = ...": the field and what is wrong with it.
    pub fn field_and_reason(&self) -> String {
        let sep = if self.reason.starts_with('[') {
            ""
        } else {
            " "
        };
        format!("{}{sep}{}", self.field, self.reason)
    }
}

/// Longest user id, in bytes (it travels in fixed-size messages).
pub const MAX_ID_LEN: usize = 32;

/// One simulated supervisor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct User {
    /// Unique id, e.g. `volunteer-07`.
    pub id: String,
    /// Supervisor type.
    #[serde(rename = "type")]
    pub user_type: UserType,
    /// Aggressiveness a in [-1, 1].
    pub a: f64,
    /// Obstacle anxiety c in [-1, 1] (0 in family v0).
    pub c: f64,
    /// Constant offset b per behaviour (inner, height, speed, safety), each in [-1, 1].
    pub b: [f64; 4],
}

impl User {
    /// Checks every field; the error names the user and the field.
    pub fn validate(&self) -> Result<(), UserError> {
        let err = |field: &'static str, reason: String| UserError {
            id: self.id.clone(),
            field,
            reason,
        };
        if self.id.is_empty()
            || self.id.len() > MAX_ID_LEN
            || self.id.chars().any(|c| c.is_control())
        {
            return Err(err(
                "id",
                format!("must be 1 to {MAX_ID_LEN} bytes without control characters"),
            ));
        }
        for (field, v) in [("a", self.a), ("c", self.c)] {
            if !(v.is_finite() && (-1.0..=1.0).contains(&v)) {
                return Err(err(field, format!("= {v} is out of range; allowed -1..=1")));
            }
        }
        if let Some((i, v)) = self
            .b
            .iter()
            .enumerate()
            .find(|(_, v)| !(v.is_finite() && (-1.0..=1.0).contains(*v)))
        {
            return Err(UserError {
                id: self.id.clone(),
                field: "b",
                reason: format!("[{i}] = {v} is out of range; allowed -1..=1"),
            });
        }
        Ok(())
    }
}
