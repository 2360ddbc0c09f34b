//! [`TrajectoryLimits`]: the `[trajectory]` table of a configuration file.

use serde::{Deserialize, Serialize};

use crate::MissionError;

/// Highest speed accepted anywhere in this crate (limits, `ChangeSpeed` items, the speed
/// setters), m/s. Far above what the paper flies (0.3 m/s); it only rejects nonsense.
pub const MAX_SPEED_LIMIT_M_S: f64 = 20.0;

/// Longest accepted generator step, s. The paper uses 0.01 s.
pub const MAX_STEP_S: f64 = 1.0;

/// Limits of the trajectory generator (the paper's Algorithm 1). Field names are those of the
/// `[trajectory]` table of `reference/paper-setup.toml`; missing fields keep the paper's values,
/// unknown fields are refused.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrajectoryLimits {
    /// Amax, m/s^2. Paper: 0.2.
    pub max_accel_m_s2: f64,
    /// Vmax (cruise speed), m/s. Paper: 0.3.
    pub max_speed_m_s: f64,
    /// dT, the fixed generator step, s. Paper: 0.01.
    pub step_s: f64,
}

impl Default for TrajectoryLimits {
    fn default() -> Self {
        Self {
            max_accel_m_s2: 0.2,
            max_speed_m_s: 0.3,
            step_s: 0.01,
        }
    }
}

fn invalid(field: &str, reason: String) -> MissionError {
    MissionError::InvalidLimit {
        field: format!("trajectory.{field}"),
        reason,
    }
}

impl TrajectoryLimits {
    /// Checks every field, naming the first bad one as `trajectory.<field>`:
    /// `max_accel_m_s2` finite and > 0, `max_speed_m_s` in (0, 20], `step_s` in (0, 1].
    pub fn validate(&self) -> Result<(), MissionError> {
        check_accel(self.max_accel_m_s2).map_err(|r| invalid("max_accel_m_s2", r))?;
        check_speed(self.max_speed_m_s).map_err(|r| invalid("max_speed_m_s", r))?;
        check_step(self.step_s).map_err(|r| invalid("step_s", r))?;
        Ok(())
    }

    /// These limits with every invalid field replaced by the paper's value.
    pub(crate) fn or_defaults(self) -> Self {
        let d = Self::default();
        let keep = |v: f64, check: fn(f64) -> Result<(), String>, default: f64| {
            if check(v).is_ok() {
                v
            } else {
                default
            }
        };
        Self {
            max_accel_m_s2: keep(self.max_accel_m_s2, check_accel, d.max_accel_m_s2),
            max_speed_m_s: keep(self.max_speed_m_s, check_speed, d.max_speed_m_s),
            step_s: keep(self.step_s, check_step, d.step_s),
        }
    }
}

fn check_accel(a: f64) -> Result<(), String> {
    if a.is_finite() && a > 0.0 {
        Ok(())
    } else {
        Err(format!("must be a finite number > 0, got {a}"))
    }
}

fn check_step(s: f64) -> Result<(), String> {
    if s.is_finite() && s > 0.0 && s <= MAX_STEP_S {
        Ok(())
    } else {
        Err(format!(
            "must be a finite number in (0, {MAX_STEP_S}], got {s}"
        ))
    }
}

/// A speed must be finite and in (0, [`MAX_SPEED_LIMIT_M_S`]]; the error is the reason.
pub(crate) fn check_speed(v: f64) -> Result<(), String> {
    if v.is_finite() && v > 0.0 && v <= MAX_SPEED_LIMIT_M_S {
        Ok(())
    } else {
        Err(format!(
            "must be a finite number in (0, {MAX_SPEED_LIMIT_M_S}], got {v}"
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_papers_and_valid() {
        let l = TrajectoryLimits::default();
        assert_eq!(
            (l.max_accel_m_s2, l.max_speed_m_s, l.step_s),
            (0.2, 0.3, 0.01)
        );
        l.validate().unwrap();
    }

    #[test]
    fn paper_setup_trajectory_table_parses_to_the_defaults() {
        #[derive(Deserialize)]
        struct File {
            trajectory: TrajectoryLimits,
        }
        let text = include_str!("../../reference/paper-setup.toml");
        let file: toml::Value = toml::from_str(text).unwrap();
        let table = file.get("trajectory").unwrap().clone();
        let parsed: File =
            toml::Value::Table([("trajectory".to_string(), table)].into_iter().collect())
                .try_into()
                .unwrap();
        assert_eq!(parsed.trajectory, TrajectoryLimits::default());
    }

    #[test]
    fn unknown_limit_field_is_refused_and_missing_ones_default() {
        let bad: Result<TrajectoryLimits, _> = toml::from_str("max_speed = 1.0");
        assert!(bad.is_err());
        let partial: TrajectoryLimits = toml::from_str("max_speed_m_s = 1.5").unwrap();
        assert_eq!(partial.max_speed_m_s, 1.5);
        assert_eq!(partial.max_accel_m_s2, 0.2);
    }

    #[test]
    fn invalid_limits_name_the_field() {
        let cases = [
            (
                TrajectoryLimits {
                    max_accel_m_s2: 0.0,
                    ..Default::default()
                },
                "trajectory.max_accel_m_s2",
            ),
            (
                TrajectoryLimits {
                    max_speed_m_s: f64::NAN,
                    ..Default::default()
                },
                "trajectory.max_speed_m_s",
            ),
            (
                TrajectoryLimits {
                    max_speed_m_s: 25.0,
                    ..Default::default()
                },
                "trajectory.max_speed_m_s",
            ),
            (
                TrajectoryLimits {
                    step_s: -0.01,
                    ..Default::default()
                },
                "trajectory.step_s",
            ),
        ];
        for (limits, name) in cases {
            match limits.validate() {
                Err(MissionError::InvalidLimit { field, .. }) => assert_eq!(field, name),
                other => panic!("{limits:?}: expected an error naming {name}, got {other:?}"),
            }
            assert!(limits.or_defaults().validate().is_ok());
        }
    }
}
