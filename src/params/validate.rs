//! What a parameter change must pass before anything changes: its type, finiteness, whole
//! number for an INT32, fixed value, range (`check_value`), then the whole configuration's
//! own validation of the changed model (`check_model`).

use super::{Model, ParamDef, ParamType};

/// A refused parameter change.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    #[error("unknown parameter {0}")]
    Unknown(String),
    #[error("{name}: wrong type (it is {expected:?})")]
    WrongType {
        name: &'static str,
        expected: ParamType,
    },
    #[error("{name}: {value} is not a number")]
    NotFinite { name: &'static str, value: f64 },
    #[error("{name}: {value} is out of range [{min}, {max}]")]
    OutOfRange {
        name: &'static str,
        value: f64,
        min: f64,
        max: f64,
    },
    #[error("{name} is fixed on this vehicle at {value}")]
    Fixed { name: &'static str, value: f64 },
    #[error("{name}: must be a whole number, got {value}")]
    NotInteger { name: &'static str, value: f64 },
    #[error("{name}: {reason}")]
    Invalid { name: &'static str, reason: String },
}

/// Checks `value` for `p` (`kind`: the type the client claims, None: not said) and returns the
/// value to hold: the f32 that is sent and saved, or the range end it stands for.
pub(super) fn check_value(
    p: &ParamDef,
    value: f64,
    kind: Option<ParamType>,
) -> Result<f64, ParamError> {
    if let Some(k) = kind {
        if k != p.kind {
            return Err(ParamError::WrongType {
                name: p.name,
                expected: p.kind,
            });
        }
    }
    if !value.is_finite() {
        return Err(ParamError::NotFinite {
            name: p.name,
            value,
        });
    }
    if p.kind == ParamType::Int32 && value.fract() != 0.0 {
        return Err(ParamError::NotInteger {
            name: p.name,
            value,
        });
    }
    if p.is_fixed() && value != p.min {
        return Err(ParamError::Fixed {
            name: p.name,
            value: p.min,
        });
    }
    // The parameter protocol and the `.params` file carry f32s: a range end no f32 holds
    // (0.99) arrives as its nearest f32, which must count as that end, and is stored as it
    // (the configuration's own checks have the same ends).
    let lo = p.min.min(f64::from(p.min as f32));
    let hi = p.max.max(f64::from(p.max as f32));
    if value < lo || value > hi {
        return Err(ParamError::OutOfRange {
            name: p.name,
            value,
            min: p.min,
            max: p.max,
        });
    }
    // Held as the f32 that is sent and saved, or as the range end it stands for, so two
    // values a file cannot tell apart (BAT_CRIT_THR set to 0.05 as an f32, 0.0500000007,
    // and BAT_EMERGEN_THR's 0.05) never pass a "must fall" check that the saved file fails.
    let v32 = value as f32;
    Ok(if v32 == p.min as f32 {
        p.min
    } else if v32 == p.max as f32 {
        p.max
    } else {
        f64::from(v32)
    })
}

/// The configuration's own validation of `next`, a model with parameter `name` changed.
pub(super) fn check_model(next: &Model, name: &'static str) -> Result<(), ParamError> {
    let invalid = |reason: String| ParamError::Invalid { name, reason };
    next.config.validate().map_err(invalid)?;
    next.settings.envelope.validate().map_err(invalid)?;
    next.settings.failsafes.validate().map_err(invalid)?;
    next.settings.rtl.validate().map_err(invalid)?;
    next.settings
        .trajectory
        .validate()
        .map_err(|e| invalid(e.to_string()))?;
    Ok(())
}
