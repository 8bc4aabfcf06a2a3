//! The error every validating constructor returns.

use std::fmt;

/// Input that was refused: which value, which field of it, and what was wrong.
///
/// Every public constructor that checks its input (sonar pings, rigs, cameras, label
/// images, parameter sets) returns this, so a caller can always tell the user exactly
/// which field to fix.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid {what}: `{field}` {reason}")]
pub struct FieldError {
    /// The kind of value being built, e.g. "sonar ping".
    pub what: &'static str,
    /// The offending field, e.g. "bearings".
    pub field: String,
    /// What is wrong with it, in words.
    pub reason: String,
}

impl FieldError {
    /// A refusal of `field` of a `what`.
    pub fn new(what: &'static str, field: impl Into<String>, reason: impl fmt::Display) -> Self {
        Self {
            what,
            field: field.into(),
            reason: reason.to_string(),
        }
    }

    /// The same refusal, with the field named inside an enclosing value
    /// (`camera` + `fx` becomes `camera.fx`).
    pub fn within(mut self, outer: &str) -> Self {
        self.field = format!("{outer}.{}", self.field);
        self
    }
}

/// Checks that a value is finite, naming the field otherwise.
pub fn finite(what: &'static str, field: &str, value: f64) -> Result<f64, FieldError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(FieldError::new(
            what,
            field,
            format_args!("must be finite, got {value}"),
        ))
    }
}

/// Checks that a value is finite and not negative, naming the field otherwise.
pub fn non_negative(what: &'static str, field: &str, value: f64) -> Result<f64, FieldError> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(FieldError::new(
            what,
            field,
            format_args!("must be finite and ≥ 0, got {value}"),
        ))
    }
}

/// Checks that a value is finite and strictly positive, naming the field otherwise.
pub fn positive(what: &'static str, field: &str, value: f64) -> Result<f64, FieldError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(FieldError::new(
            what,
            field,
            format_args!("must be finite and > 0, got {value}"),
        ))
    }
}

/// Checks that a count (a queue length, a bound) is at least 1, naming the field otherwise.
pub fn at_least_one(what: &'static str, field: &str, value: usize) -> Result<usize, FieldError> {
    if value >= 1 {
        Ok(value)
    } else {
        Err(FieldError::new(what, field, "must be at least 1"))
    }
}

/// The most characters of a caller's value (an id, a name) an error message repeats.
pub const SHOWN_CHARS: usize = 64;

/// A caller's value as an error message repeats it: whole up to [`SHOWN_CHARS`]
/// characters, else its first ones and an ellipsis (a long id must not make the
/// message itself too large to deliver).
pub fn shown(value: &str) -> std::borrow::Cow<'_, str> {
    match value.char_indices().nth(SHOWN_CHARS) {
        None => value.into(),
        Some((end, _)) => format!("{}…", &value[..end]).into(),
    }
}

#[cfg(test)]
mod shown_tests {
    #[test]
    fn long_values_are_cut_with_an_ellipsis_at_a_character_boundary() {
        assert_eq!(super::shown("rov1"), "rov1");
        let long = "é".repeat(10_000);
        let cut = super::shown(&long);
        assert_eq!(cut.chars().count(), super::SHOWN_CHARS + 1);
        assert!(cut.ends_with('…'));
        assert_eq!(super::shown(&"a".repeat(64)), "a".repeat(64));
    }
}
