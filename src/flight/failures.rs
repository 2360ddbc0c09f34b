//! The failures a simulated flight is given: a motor's thrust loss or a telemetry fault, at a
//! time, and the `--failures` grammar that writes them.

use crate::config::Config;
use octoftc_hal::MOTORS;
use octoftc_sim::{Fault, MotorFailure};
use serde::{Deserialize, Serialize};

/// A fault of one motor's ESC telemetry: the motor keeps all its thrust, a reading goes wrong
/// (the simulator's sensor faults, `octoftc_sim::Fault`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(deny_unknown_fields, tag = "class", rename_all = "snake_case")]
pub enum TelemetryFault {
    /// The current sensor reads 0 A (`Fault::CurrentSensorZero`).
    CurrentZero,
    /// The current sensor repeats its last reading (`Fault::CurrentSensorStuck`).
    CurrentStuck,
    /// The speed (eRPM) reading repeats its last value (`Fault::RpmSensorStuck`).
    RpmStuck,
    /// The ESC sends no more telemetry (`Fault::EscTelemetryLost`).
    TelemetryLost,
}

impl TelemetryFault {
    /// Every telemetry fault, in command-line order.
    pub const ALL: [TelemetryFault; 4] = [
        TelemetryFault::CurrentZero,
        TelemetryFault::CurrentStuck,
        TelemetryFault::RpmStuck,
        TelemetryFault::TelemetryLost,
    ];

    /// The command-line name (`current_zero`, ...).
    pub fn name(&self) -> &'static str {
        match self {
            TelemetryFault::CurrentZero => "current_zero",
            TelemetryFault::CurrentStuck => "current_stuck",
            TelemetryFault::RpmStuck => "rpm_stuck",
            TelemetryFault::TelemetryLost => "telemetry_lost",
        }
    }

    /// The simulator fault that carries it out on `motor`.
    pub fn fault(&self, motor: usize) -> Fault {
        match self {
            TelemetryFault::CurrentZero => Fault::CurrentSensorZero { motor },
            TelemetryFault::CurrentStuck => Fault::CurrentSensorStuck { motor },
            TelemetryFault::RpmStuck => Fault::RpmSensorStuck { motor },
            TelemetryFault::TelemetryLost => Fault::EscTelemetryLost { motor },
        }
    }
}

/// What an injected failure does to its motor: a motor failure (thrust lost, all or part) or a
/// telemetry fault (no thrust lost). In JSON the class's own object (`{"class": "stop"}`,
/// `{"class": "partial", "effectiveness": 0.5}`, `{"class": "current_zero"}`), so a motor
/// failure reads as it always did.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum InjectedFault {
    Motor(MotorFailure),
    Telemetry(TelemetryFault),
}

/// Every class `--failures` takes, for messages.
pub const FAILURE_CLASSES: &str = "stop, brake, seize, prop_loss, desync, current_zero, \
     current_stuck, rpm_stuck, telemetry_lost, or a number in (0, 1) for a partial loss";

impl InjectedFault {
    /// The command-line name of the class (`stop`, ..., `partial` for a partial loss,
    /// `current_zero`, ...).
    pub fn name(&self) -> &'static str {
        match self {
            InjectedFault::Motor(m) => m.name(),
            InjectedFault::Telemetry(t) => t.name(),
        }
    }

    /// Thrust the motor still gives after the fault (0 for a complete loss, 1 for a telemetry
    /// fault).
    pub fn effectiveness(&self) -> f64 {
        match self {
            InjectedFault::Motor(m) => m.effectiveness(),
            InjectedFault::Telemetry(_) => 1.0,
        }
    }

    /// Whether the motor loses thrust (all or part).
    pub fn loses_thrust(&self) -> bool {
        matches!(self, InjectedFault::Motor(_))
    }

    /// The motor failure, if it is one.
    pub fn motor_failure(&self) -> Option<MotorFailure> {
        match self {
            InjectedFault::Motor(m) => Some(*m),
            InjectedFault::Telemetry(_) => None,
        }
    }

    /// The simulator fault that carries it out on `motor`.
    pub fn fault(&self, motor: usize) -> Fault {
        match self {
            InjectedFault::Motor(failure) => Fault::MotorFailure {
                motor,
                failure: *failure,
            },
            InjectedFault::Telemetry(t) => t.fault(motor),
        }
    }
}

impl From<MotorFailure> for InjectedFault {
    fn from(m: MotorFailure) -> Self {
        InjectedFault::Motor(m)
    }
}

impl From<TelemetryFault> for InjectedFault {
    fn from(t: TelemetryFault) -> Self {
        InjectedFault::Telemetry(t)
    }
}

impl std::fmt::Display for InjectedFault {
    /// As written on the command line (a partial loss as its effectiveness).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            InjectedFault::Motor(m) => write!(f, "{m}"),
            InjectedFault::Telemetry(t) => f.write_str(t.name()),
        }
    }
}

impl std::str::FromStr for InjectedFault {
    type Err = String;
    /// A class of `--failures`: see [`FAILURE_CLASSES`].
    fn from_str(s: &str) -> Result<Self, String> {
        let s = s.trim();
        if let Some(t) = TelemetryFault::ALL
            .into_iter()
            .find(|t| t.name().eq_ignore_ascii_case(s))
        {
            return Ok(InjectedFault::Telemetry(t));
        }
        if let Some(m) = MotorFailure::COMPLETE
            .into_iter()
            .find(|m| m.name().eq_ignore_ascii_case(s))
        {
            return Ok(InjectedFault::Motor(m));
        }
        match s.parse::<f64>() {
            Ok(l) if l > 0.0 && l < 1.0 => Ok(InjectedFault::Motor(MotorFailure::Partial {
                effectiveness: l,
            })),
            Ok(l) => Err(format!(
                "a partial loss must leave an effectiveness in (0, 1), got {l}"
            )),
            Err(_) => Err(format!(
                "unknown failure class '{s}' (expected {FAILURE_CLASSES})"
            )),
        }
    }
}

/// One fault to inject on one motor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FailureSpec {
    /// Motor number, 1..=8.
    pub motor: usize,
    pub time_s: f64,
    /// What happens; the paper's failures are `stop` (the drive stops, the propeller
    /// freewheels down).
    pub failure: InjectedFault,
}

impl FailureSpec {
    /// A motor failure of `motor` at `time_s`.
    pub fn motor(motor: usize, time_s: f64, failure: MotorFailure) -> Self {
        Self {
            motor,
            time_s,
            failure: InjectedFault::Motor(failure),
        }
    }

    /// A telemetry fault of `motor`'s ESC at `time_s`.
    pub fn telemetry(motor: usize, time_s: f64, fault: TelemetryFault) -> Self {
        Self {
            motor,
            time_s,
            failure: InjectedFault::Telemetry(fault),
        }
    }

    /// The simulator fault that carries this failure out.
    pub fn fault(&self) -> Fault {
        self.failure.fault(self.motor)
    }

    /// Thrust the motor still gives after the fault (0 for a complete loss, 1 for a telemetry
    /// fault).
    pub fn effectiveness(&self) -> f64 {
        self.failure.effectiveness()
    }

    /// Whether the motor loses thrust.
    pub fn loses_thrust(&self) -> bool {
        self.failure.loses_thrust()
    }

    /// The class's command-line name.
    pub fn name(&self) -> &'static str {
        self.failure.name()
    }
}

/// Latest failure time `--failures` takes where the command does not know how long the flight
/// lasts (`octoftc plant` without `--duration`), s. 1e6 s is 11.6 days: far beyond any
/// multirotor's endurance, so only a mistyped or hostile time (`3@1e308`) is refused; every
/// time up to it keeps a resolution of 1e-10 s in an `f64`, far below the 1 ms control step, so
/// the failure lands on the step it names.
pub const MAX_FAILURE_TIME_S: f64 = 1e6;

/// Parses `paper`, `none`, or `M@T[:CLASS],...`: motor M at time T s, CLASS one of `stop` (the
/// default, the paper's), `brake`, `seize`, `prop_loss`, `desync`, a number in (0, 1) for a
/// partial loss, or a telemetry fault (`current_zero`, `current_stuck`, `rpm_stuck`,
/// `telemetry_lost`: the motor keeps its thrust).
///
/// Refused, with the entry named: a motor outside 1..8, a time that is not a number in
/// [0, [`MAX_FAILURE_TIME_S`]], and a motor listed twice unless each of its earlier entries (in
/// time) is a partial loss and each later one comes strictly later (a damaged propeller that
/// then stops: `3@20:0.5,3@30`). A list that names one motor twice otherwise
/// (`3@10,3@10,3@10`) would fly only one failure. See [`parse_failures_within`] for a flight
/// of known length.
pub fn parse_failures(text: &str, config: &Config) -> Result<Vec<FailureSpec>, String> {
    parse_failures_within(text, config, None)
}

/// [`parse_failures`] for a flight that lasts `flight_s` seconds (`octoftc simulate`'s
/// scenario, `octoftc plant --duration`): a failure at or after its end is refused too (it
/// would never be injected). `None`: the flight runs until stopped, and only times beyond
/// [`MAX_FAILURE_TIME_S`] are refused.
pub fn parse_failures_within(
    text: &str,
    config: &Config,
    flight_s: Option<f64>,
) -> Result<Vec<FailureSpec>, String> {
    let list = match text.trim() {
        "paper" => config
            .experiment
            .failed_motors_in_order
            .iter()
            .zip(&config.experiment.failure_times_s)
            .map(|(&motor, &time_s)| FailureSpec::motor(motor, time_s, MotorFailure::Stop))
            .collect(),
        "none" | "" => Vec::new(),
        list => list
            .split(',')
            .map(|item| parse_item(item, flight_s))
            .collect::<Result<Vec<_>, String>>()?,
    };
    check_repeats(&list)?;
    Ok(list)
}

/// One `M@T[:CLASS]` entry.
fn parse_item(item: &str, flight_s: Option<f64>) -> Result<FailureSpec, String> {
    let bad = || {
        format!(
            "bad failure '{item}': expected MOTOR@TIME[:CLASS], CLASS one of {FAILURE_CLASSES}, \
             e.g. 6@18.28 or 6@18.28:brake or 6@18.28:0.5 or 3@20:current_zero"
        )
    };
    let (m, rest) = item.trim().split_once('@').ok_or_else(bad)?;
    let (t, class) = match rest.split_once(':') {
        Some((t, c)) => (t, Some(c)),
        None => (rest, None),
    };
    let motor: usize = m.trim().parse().map_err(|_| bad())?;
    let time_s: f64 = t.trim().parse().map_err(|_| bad())?;
    let failure = match class {
        Some(c) => c
            .parse::<InjectedFault>()
            .map_err(|e| format!("bad failure '{item}': {e}"))?,
        None => InjectedFault::Motor(MotorFailure::Stop),
    };
    if !(1..=MOTORS).contains(&motor) {
        return Err(format!("bad failure '{item}': motor {motor} is not 1..8"));
    }
    if !(time_s.is_finite() && (0.0..=MAX_FAILURE_TIME_S).contains(&time_s)) {
        return Err(format!(
            "bad failure '{item}': time must be a number of seconds in [0, {MAX_FAILURE_TIME_S:e}]"
        ));
    }
    if let Some(end) = flight_s {
        if time_s >= end {
            return Err(format!(
                "bad failure '{item}': at {time_s} s it comes after the flight's end at {end} s \
                 (it would never be injected); give a time before {end} s"
            ));
        }
    }
    Ok(FailureSpec {
        motor,
        time_s,
        failure,
    })
}

/// A motor named twice: refused unless each earlier entry (in time) is a partial loss and the
/// later one comes strictly after it.
fn check_repeats(list: &[FailureSpec]) -> Result<(), String> {
    let entry = |f: &FailureSpec| format!("{}@{}:{}", f.motor, f.time_s, f.failure);
    for motor in 1..=MOTORS {
        let mut entries: Vec<&FailureSpec> = list.iter().filter(|f| f.motor == motor).collect();
        entries.sort_by(|a, b| a.time_s.total_cmp(&b.time_s));
        for pair in entries.windows(2) {
            let (first, then) = (pair[0], pair[1]);
            let partial = matches!(
                first.failure,
                InjectedFault::Motor(MotorFailure::Partial { .. })
            );
            if !partial || then.time_s <= first.time_s {
                return Err(format!(
                    "bad failures '{}' and '{}': motor {motor} is listed twice; a motor may fail \
                     once, or first lose part of its thrust (a number in (0, 1)) and fail again \
                     later (e.g. {motor}@20:0.5,{motor}@30)",
                    entry(first),
                    entry(then)
                ));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Vec<FailureSpec>, String> {
        parse_failures(text, &Config::paper())
    }

    #[test]
    fn a_motor_listed_twice_is_refused_naming_both_entries_unless_a_partial_loss_comes_first() {
        for (text, named) in [
            ("3@10,3@10,3@10", ["'3@10:stop'", "'3@10:stop'"]),
            ("3@20,6@25,3@30:brake", ["'3@20:stop'", "'3@30:brake'"]),
            ("3@30:0.5,3@20", ["'3@20:stop'", "'3@30:0.5'"]),
            (
                "3@20:current_zero,3@30",
                ["'3@20:current_zero'", "'3@30:stop'"],
            ),
            ("3@20:0.5,3@20:0.4", ["'3@20:0.5'", "'3@20:0.4'"]),
        ] {
            let e = parse(text).unwrap_err();
            assert!(e.contains("motor 3 is listed twice"), "{text}: {e}");
            for n in named {
                assert!(e.contains(n), "{text}: {n} not in {e}");
            }
        }
        // A damaged propeller, then worse, then the motor stops: each later, each kept.
        let f = parse("3@30,3@10:0.7,3@20:0.4").unwrap();
        assert_eq!(f.len(), 3);
        // Other motors at one instant are still fine (a dead 4-in-1 ESC).
        assert_eq!(parse("2@20,4@20,6@20,8@20").unwrap().len(), 4);
    }

    #[test]
    fn a_time_beyond_the_bound_or_the_flight_is_refused_with_the_entry() {
        for text in ["3@1e308", "3@inf", "3@NaN", "3@1000000.5"] {
            let e = parse(text).unwrap_err();
            assert!(
                e.contains(&format!("'{text}'")) && e.contains("[0, 1e6]"),
                "{e}"
            );
        }
        assert_eq!(parse("3@1e6").unwrap()[0].time_s, MAX_FAILURE_TIME_S);
        let c = Config::paper();
        let e = parse_failures_within("6@18.28,2@50", &c, Some(50.0)).unwrap_err();
        assert!(
            e.contains("'2@50'") && e.contains("after the flight's end at 50 s"),
            "{e}"
        );
        assert_eq!(
            parse_failures_within("6@49.9", &c, Some(50.0))
                .unwrap()
                .len(),
            1
        );
        // The paper's own failures fit its 50 s scenarios.
        assert_eq!(
            parse_failures_within("paper", &c, Some(50.0))
                .unwrap()
                .len(),
            4
        );
    }
}
