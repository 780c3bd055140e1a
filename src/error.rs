//! One error type for the whole crate. Every variant names what was wrong so
//! that a user can fix their input without reading the source.

use thiserror::Error;

#[derive(Debug, Clone, PartialEq, Error)]
pub enum Error {
    /// A parameter is out of its valid range (or not finite).
    #[error("{field} = {value} is invalid: must be {allowed}")]
    Parameter {
        field: String,
        value: String,
        allowed: String,
    },
    /// A valve command or action is malformed.
    #[error("invalid action: {0}")]
    Action(String),
    /// A target (reference trajectory) specification is malformed.
    #[error("invalid target: {0}")]
    Target(String),
    /// The environment was used out of order (for example stepped after the episode ended).
    #[error("{0}")]
    Usage(String),
}

pub type Result<T> = std::result::Result<T, Error>;

/// The most characters of a value an error message shows; a longer value is cut.
pub const MAX_VALUE_CHARS: usize = 200;

/// The most characters of an error message: one bounded line, whatever the input.
pub const MAX_MESSAGE_CHARS: usize = 1000;

/// `text` if it has at most `limit` characters, else its first `limit` characters followed by
/// how many were cut.
pub fn cut(text: &str, limit: usize) -> String {
    match text.char_indices().nth(limit) {
        None => text.to_owned(),
        Some((end, _)) => format!(
            "{}... ({} more characters)",
            &text[..end],
            text.chars().count() - limit
        ),
    }
}

impl Error {
    pub fn parameter(
        field: impl Into<String>,
        value: impl std::fmt::Display,
        allowed: impl Into<String>,
    ) -> Self {
        Error::Parameter {
            field: field.into(),
            value: cut(&value.to_string(), MAX_VALUE_CHARS),
            allowed: allowed.into(),
        }
    }
}

/// Checks that `value` is finite and strictly positive.
pub fn check_positive(field: &str, value: f64) -> Result<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(Error::parameter(field, value, "finite and > 0"))
    }
}

/// Checks that `value` is finite and not negative.
pub fn check_non_negative(field: &str, value: f64) -> Result<()> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(Error::parameter(field, value, "finite and >= 0"))
    }
}

/// Checks `low < value < high` (open interval) and finiteness.
pub fn check_open_interval(field: &str, value: f64, low: f64, high: f64) -> Result<()> {
    if value.is_finite() && value > low && value < high {
        Ok(())
    } else {
        Err(Error::parameter(
            field,
            value,
            format!("finite and in ({low}, {high})"),
        ))
    }
}

/// Checks `low <= value <= high` and finiteness; `unit` follows the range in the message.
/// The ranges are MODEL.md section 9's plausible bounds: what a bench rig can be.
pub fn check_range(field: &str, value: f64, low: f64, high: f64, unit: &str) -> Result<()> {
    if value.is_finite() && value >= low && value <= high {
        Ok(())
    } else {
        let unit = if unit.is_empty() {
            String::new()
        } else {
            format!(" {unit}")
        };
        Err(Error::parameter(
            field,
            value,
            format!(
                "finite and in [{}, {}]{unit}",
                readable(low),
                readable(high)
            ),
        ))
    }
}

/// A bound as people write it: plain for ordinary magnitudes, exponent form otherwise.
fn readable(value: f64) -> String {
    if value == 0.0 || (1e-3..1e5).contains(&value.abs()) {
        format!("{value}")
    } else {
        format!("{value:e}")
    }
}
