//! Checks every message passes on receipt: finite numbers, counts within bounds, known codes.

use thiserror::Error;

/// Why a received message was refused.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("invalid {message}.{field}: {reason}")]
pub struct ValidationError {
    /// Message type, e.g. `State`.
    pub message: &'static str,
    /// Offending field, e.g. `robots[3].pos`.
    pub field: String,
    /// What is wrong and what is allowed.
    pub reason: String,
}

impl ValidationError {
    /// A new error for `message.field`.
    pub fn new(message: &'static str, field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self {
            message,
            field: field.into(),
            reason: reason.into(),
        }
    }
}

/// A message that can check itself.
pub trait Validate {
    /// `Ok` when every used field is finite and every count within its bound.
    fn validate(&self) -> Result<(), ValidationError>;
}

/// Fails unless every value is finite.
pub fn finite(message: &'static str, field: &str, values: &[f64]) -> Result<(), ValidationError> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => Err(ValidationError::new(
            message,
            if values.len() == 1 {
                field.to_string()
            } else {
                format!("{field}[{i}]")
            },
            format!("{} is not a finite number", values[i]),
        )),
    }
}

/// As [`finite`], with the field's name made only when a value is not finite (a valid message
/// is checked without allocating).
pub fn finite_named(
    message: &'static str,
    field: impl FnOnce() -> String,
    values: &[f64],
) -> Result<(), ValidationError> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        finite(message, &field(), values)
    }
}

/// Fails unless every 3-vector is finite (named `field[i]` only when one is not).
pub fn finite3(
    message: &'static str,
    field: &str,
    values: &[[f64; 3]],
) -> Result<(), ValidationError> {
    for (i, v) in values.iter().enumerate() {
        finite_named(message, || format!("{field}[{i}]"), v)?;
    }
    Ok(())
}

/// Fails unless `0 <= count <= max`.
pub fn count(
    message: &'static str,
    field: &str,
    count: u32,
    max: usize,
) -> Result<(), ValidationError> {
    if count as usize > max {
        return Err(ValidationError::new(
            message,
            field,
            format!("{count} exceeds the limit {max}"),
        ));
    }
    Ok(())
}

/// Fails unless `code` is one of `allowed`.
pub fn code(
    message: &'static str,
    field: &str,
    code: u32,
    allowed: &[(u32, &str)],
) -> Result<(), ValidationError> {
    if allowed.iter().any(|(c, _)| *c == code) {
        return Ok(());
    }
    let names: Vec<String> = allowed.iter().map(|(c, n)| format!("{c} ({n})")).collect();
    Err(ValidationError::new(
        message,
        field,
        format!("unknown code {code}; allowed: {}", names.join(", ")),
    ))
}
