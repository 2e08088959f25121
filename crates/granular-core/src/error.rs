//! Typed errors. Every rejection of user input names the field as the user spells it and the
//! value given, so a message can be shown as it is.

use thiserror::Error;

pub type Result<T> = std::result::Result<T, Error>;

#[derive(Debug, Clone, PartialEq, Error)]
pub enum Error {
    /// A parameter outside its domain.
    #[error("invalid {field} = {value}: {expected}")]
    InvalidParameter {
        field: String,
        value: String,
        expected: String,
    },
    /// Two grains of the initial configuration overlap.
    #[error("grains {first} and {second} overlap by {overlap:.3e} diameters in the initial configuration (positions)")]
    Overlap {
        first: usize,
        second: usize,
        overlap: f64,
    },
    /// A grain of the initial configuration is not inside the container.
    #[error("grain {grain} at {position:?} is outside the container ({reason}) (positions)")]
    OutsideContainer {
        grain: usize,
        position: [f64; 3],
        reason: String,
    },
    /// Events repeat at one instant without end: grains are jammed.
    #[error("the run is stuck at t = {time}: {events} events without time advancing; grains are jammed (a row of touching grains pressed between walls or the plate?)")]
    Stalled { time: f64, events: u64 },
    /// The caller stopped a run (e.g. on Ctrl-C); the simulation stands at that time and can
    /// go on.
    #[error("interrupted at t = {time}")]
    Interrupted { time: f64 },
    /// A scene text that cannot be read.
    #[error("cannot read scene: {0}")]
    Format(String),
    /// A checkpoint that cannot be written, or a file that is not one this build can go on
    /// from (missing, truncated, corrupted, of another format version).
    #[error("checkpoint {path}: {reason}")]
    Checkpoint { path: String, reason: String },
}

/// A number as a message shows it: in exponent form when very large or very small, where the
/// plain form would run to hundreds of digits.
pub(crate) fn number(x: f64) -> String {
    if x != 0.0 && x.is_finite() && !(1e-6..1e9).contains(&x.abs()) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

impl Error {
    pub(crate) fn invalid(
        field: impl Into<String>,
        value: impl std::fmt::Display,
        expected: impl Into<String>,
    ) -> Self {
        let value = value.to_string();
        // A number written out in hundreds of digits is given in exponent form.
        let value = match value.parse::<f64>() {
            Ok(x) if value.len() > 24 => number(x),
            _ => value,
        };
        Error::InvalidParameter {
            field: field.into(),
            value,
            expected: expected.into(),
        }
    }
}

/// Checks that `value` is finite and within `[lo, hi]`.
pub(crate) fn check_range(field: &str, value: f64, lo: f64, hi: f64) -> Result<()> {
    if !value.is_finite() || value < lo || value > hi {
        return Err(Error::invalid(
            field,
            number(value),
            format!(
                "must be a finite number in [{}, {}]",
                number(lo),
                number(hi)
            ),
        ));
    }
    Ok(())
}

/// Checks that `value` is finite.
pub(crate) fn check_finite(field: &str, value: f64) -> Result<()> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(Error::invalid(field, value, "must be finite"))
    }
}

/// Checks that `value` is finite and strictly positive.
pub(crate) fn check_positive(field: &str, value: f64) -> Result<()> {
    if !value.is_finite() || value <= 0.0 {
        return Err(Error::invalid(
            field,
            number(value),
            "must be a finite number greater than 0",
        ));
    }
    Ok(())
}

/// Checks that `value` is finite and not negative.
pub(crate) fn check_non_negative(field: &str, value: f64) -> Result<()> {
    if !value.is_finite() || value < 0.0 {
        return Err(Error::invalid(
            field,
            number(value),
            "must be a finite number >= 0",
        ));
    }
    Ok(())
}
