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
    /// Separate vertical speeds (guided flight as PX4 flies it: MPC_Z_V_AUTO_UP/DN,
    /// MPC_TKO_SPEED, MPC_LAND_SPEED); with them `max_speed_m_s` is the horizontal speed.
    /// None (the paper's flights, and any configuration file: not read or written there):
    /// `max_speed_m_s` along the segment, whatever its direction.
    #[serde(skip)]
    pub vertical: Option<VerticalSpeeds>,
}

/// Vertical speed limits of guided flight, m/s, each in (0, [`MAX_SPEED_LIMIT_M_S`]].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VerticalSpeeds {
    /// Climb \[MPC_Z_V_AUTO_UP\].
    pub up_m_s: f64,
    /// Sink \[MPC_Z_V_AUTO_DN\].
    pub down_m_s: f64,
    /// The climb of a takeoff \[MPC_TKO_SPEED\].
    pub takeoff_m_s: f64,
    /// The descent of a landing \[MPC_LAND_SPEED\]: all the way down without a slowdown, else
    /// below its lower altitude.
    pub land_m_s: f64,
    /// PX4's slow landing (None: the whole landing at `land_m_s`).
    pub land_slowdown: Option<LandSlowdown>,
}

/// Highest accepted slowdown altitude, m (PX4's MPC_LAND_ALT1/2 go to 122).
pub const MAX_SLOWDOWN_ALTITUDE_M: f64 = 1000.0;

/// PX4's slow landing \[MPC_LAND_ALT1, MPC_LAND_ALT2\]: a landing descends at the sink speed
/// down to `alt1_m` above the ground it lands on, slows linearly to the landing speed at
/// `alt2_m`, and lands at that. An `alt1_m` below `alt2_m` counts as `alt2_m` (PX4 raises
/// MPC_LAND_ALT1 so).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LandSlowdown {
    pub alt1_m: f64,
    pub alt2_m: f64,
}

impl LandSlowdown {
    /// PX4's 10 m and 5 m.
    pub const PX4: LandSlowdown = LandSlowdown {
        alt1_m: 10.0,
        alt2_m: 5.0,
    };

    /// The descent speed at `height_m` above the ground: `sink_m_s` at and above `alt1_m`,
    /// `land_m_s` at and below `alt2_m`, linear between (PX4's `math::gradual`). A non-finite
    /// height gives the landing speed.
    pub fn speed_at(&self, height_m: f64, sink_m_s: f64, land_m_s: f64) -> f64 {
        let (low, high) = (self.alt2_m, self.alt1_m.max(self.alt2_m));
        if !height_m.is_finite() || height_m <= low {
            land_m_s
        } else if height_m >= high {
            sink_m_s
        } else {
            land_m_s + (sink_m_s - land_m_s) * (height_m - low) / (high - low)
        }
    }

    fn validate(&self) -> Result<(), MissionError> {
        for (field, a) in [("alt1_m", self.alt1_m), ("alt2_m", self.alt2_m)] {
            if !(a.is_finite() && (0.0..=MAX_SLOWDOWN_ALTITUDE_M).contains(&a)) {
                return Err(invalid(
                    &format!("land_slowdown.{field}"),
                    format!("must be a finite number in [0, {MAX_SLOWDOWN_ALTITUDE_M}], got {a}"),
                ));
            }
        }
        Ok(())
    }
}

/// What a segment is flown for: a takeoff climbs at the takeoff speed, a landing descends at
/// the landing speed, anything else at the climb and sink speeds ([`VerticalSpeeds`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Climb {
    Takeoff,
    Land,
    Other,
}

impl Default for TrajectoryLimits {
    fn default() -> Self {
        Self {
            max_accel_m_s2: 0.2,
            max_speed_m_s: 0.3,
            step_s: 0.01,
            vertical: None,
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
        if let Some(v) = self.vertical {
            for (field, s) in [
                ("up_m_s", v.up_m_s),
                ("down_m_s", v.down_m_s),
                ("takeoff_m_s", v.takeoff_m_s),
                ("land_m_s", v.land_m_s),
            ] {
                check_speed(s).map_err(|r| invalid(field, r))?;
            }
            if let Some(slow) = v.land_slowdown {
                slow.validate()?;
            }
        }
        Ok(())
    }

    /// The limits of one straight segment `start` -> `goal` flown for `climb`: with separate
    /// vertical speeds, the speed along it is the largest whose horizontal part is within
    /// `max_speed_m_s` and whose vertical part within the climb or sink speed (a pure climb at
    /// the climb speed, a level leg at the horizontal speed); without, these limits. A landing
    /// with a slowdown starts at the sink speed (the generator slows it near the ground).
    pub fn along(self, start: [f64; 3], goal: [f64; 3], climb: Climb) -> Self {
        let Some(v) = self.vertical else {
            return self;
        };
        let d = [goal[0] - start[0], goal[1] - start[1], goal[2] - start[2]];
        let length = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        if !(length.is_finite() && length > 1e-9) {
            return self;
        }
        let (h, z) = (d[0].hypot(d[1]) / length, d[2] / length);
        let up = if climb == Climb::Takeoff {
            v.takeoff_m_s
        } else {
            v.up_m_s
        };
        let down = if climb == Climb::Land && v.land_slowdown.is_none() {
            v.land_m_s
        } else {
            v.down_m_s
        };
        let mut speed = f64::INFINITY;
        if h > 1e-6 {
            speed = speed.min(self.max_speed_m_s / h);
        }
        if z > 1e-6 {
            speed = speed.min(up / z);
        } else if z < -1e-6 {
            speed = speed.min(down / -z);
        }
        Self {
            max_speed_m_s: if speed.is_finite() {
                speed.clamp(1e-3, MAX_SPEED_LIMIT_M_S)
            } else {
                self.max_speed_m_s
            },
            ..self
        }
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
            vertical: self.vertical.filter(|v| {
                [v.up_m_s, v.down_m_s, v.takeoff_m_s, v.land_m_s]
                    .iter()
                    .all(|s| check_speed(*s).is_ok())
                    && v.land_slowdown.is_none_or(|s| s.validate().is_ok())
            }),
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
    fn with_vertical_speeds_a_climb_a_level_leg_and_a_slope_each_keep_their_axis_limit() {
        let l = TrajectoryLimits {
            max_speed_m_s: 5.0,
            vertical: Some(VerticalSpeeds {
                up_m_s: 3.0,
                down_m_s: 1.5,
                takeoff_m_s: 1.5,
                land_m_s: 0.7,
                land_slowdown: None,
            }),
            ..Default::default()
        };
        let o = [0.0; 3];
        let speed = |goal, climb| l.along(o, goal, climb).max_speed_m_s;
        assert_eq!(speed([100.0, 0.0, 0.0], Climb::Other), 5.0);
        assert_eq!(speed([0.0, 0.0, 20.0], Climb::Other), 3.0);
        assert_eq!(speed([0.0, 0.0, 20.0], Climb::Takeoff), 1.5);
        assert_eq!(speed([0.0, 0.0, -20.0], Climb::Other), 1.5);
        assert_eq!(speed([0.0, 0.0, -20.0], Climb::Land), 0.7);
        // 30 m across and 40 m up: 5 m/s along is 3 across and 4 up; the climb limits it to
        // 3 m/s up, 3.75 m/s along.
        assert!((speed([30.0, 0.0, 40.0], Climb::Other) - 3.75).abs() < 1e-12);
        // The paper's limits (no vertical speeds) are unchanged in every direction.
        let paper = TrajectoryLimits::default();
        assert_eq!(paper.along(o, [0.0, 0.0, 9.0], Climb::Takeoff), paper);
        let mut bad = l;
        bad.vertical.as_mut().unwrap().land_m_s = f64::NAN;
        assert!(bad.validate().unwrap_err().to_string().contains("land_m_s"));
        // With PX4's slow landing a landing starts at the sink speed.
        let mut slow = l;
        slow.vertical.as_mut().unwrap().land_slowdown = Some(LandSlowdown::PX4);
        assert_eq!(
            slow.along(o, [0.0, 0.0, -20.0], Climb::Land).max_speed_m_s,
            1.5
        );
    }

    #[test]
    fn the_slow_landing_is_the_sink_speed_above_alt1_the_landing_speed_below_alt2_linear_between() {
        let s = LandSlowdown::PX4;
        let at = |h| s.speed_at(h, 1.5, 0.7);
        assert_eq!((at(60.0), at(10.0), at(5.0), at(0.0)), (1.5, 1.5, 0.7, 0.7));
        assert!((at(7.5) - 1.1).abs() < 1e-12);
        assert_eq!(at(f64::NAN), 0.7);
        // MPC_LAND_ALT1 below MPC_LAND_ALT2 counts as MPC_LAND_ALT2 (a step there).
        let odd = LandSlowdown {
            alt1_m: 2.0,
            alt2_m: 5.0,
        };
        assert_eq!(
            (odd.speed_at(5.0, 1.5, 0.7), odd.speed_at(5.01, 1.5, 0.7)),
            (0.7, 1.5)
        );
        let mut l = TrajectoryLimits {
            vertical: Some(VerticalSpeeds {
                up_m_s: 3.0,
                down_m_s: 1.5,
                takeoff_m_s: 1.5,
                land_m_s: 0.7,
                land_slowdown: Some(LandSlowdown {
                    alt1_m: f64::INFINITY,
                    alt2_m: 5.0,
                }),
            }),
            ..Default::default()
        };
        let e = l.validate().unwrap_err().to_string();
        assert!(e.contains("land_slowdown.alt1_m"), "{e}");
        assert_eq!(l.or_defaults().vertical, None);
        l.vertical.as_mut().unwrap().land_slowdown = Some(LandSlowdown::PX4);
        l.validate().unwrap();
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
