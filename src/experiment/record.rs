//! What `summary.json` keeps of one flight, in a form that reads back (so shards can be merged):
//! the tracking metrics, survival, detections and the window statistics of its trace.

use super::stats::WindowBoxes;
use crate::flight::{AxisErrors, FlightReport};
use crate::ftc::StrategyKind;
use octoftc_mission::Scenario;
use serde::{Deserialize, Serialize};

/// Serde for an `f64` that may be infinite or NaN (a lost flight): a JSON number when finite,
/// else the string `"inf"`, `"-inf"` or `"NaN"` (JSON has no such numbers, and serde_json
/// would write `null`, which reads back as nothing).
pub mod num {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        if v.is_finite() {
            s.serialize_f64(*v)
        } else if v.is_nan() {
            s.serialize_str("NaN")
        } else if *v > 0.0 {
            s.serialize_str("inf")
        } else {
            s.serialize_str("-inf")
        }
    }

    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Repr {
        Num(f64),
        Text(String),
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        match Repr::deserialize(d)? {
            Repr::Num(v) => Ok(v),
            Repr::Text(t) => match t.as_str() {
                "NaN" => Ok(f64::NAN),
                "inf" => Ok(f64::INFINITY),
                "-inf" => Ok(f64::NEG_INFINITY),
                other => Err(serde::de::Error::custom(format!(
                    "expected a number, 'inf', '-inf' or 'NaN', got '{other}'"
                ))),
            },
        }
    }
}

/// A value per position-error axis, m.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Axes {
    #[serde(with = "num")]
    pub ex: f64,
    #[serde(with = "num")]
    pub ey: f64,
    #[serde(with = "num")]
    pub ez: f64,
}

impl Axes {
    pub fn new(ex: f64, ey: f64, ez: f64) -> Self {
        Self { ex, ey, ez }
    }

    pub fn to_array(self) -> [f64; 3] {
        [self.ex, self.ey, self.ez]
    }

    pub fn from_array(a: [f64; 3]) -> Self {
        Self::new(a[0], a[1], a[2])
    }

    pub fn sum(self) -> f64 {
        self.ex + self.ey + self.ez
    }

    /// `self / other` per axis.
    pub fn ratio(self, other: Axes) -> Axes {
        Axes::new(self.ex / other.ex, self.ey / other.ey, self.ez / other.ez)
    }
}

impl From<AxisErrors> for Axes {
    fn from(a: AxisErrors) -> Self {
        Axes::new(a.ex, a.ey, a.ez)
    }
}

/// One detection of the flight's FDI.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DetectionRecord {
    pub motor: usize,
    /// When the fault it answers was injected (None: a false alarm).
    pub injected_at_s: Option<f64>,
    pub detected_at_s: f64,
    pub latency_s: Option<f64>,
    /// `failed`, `partial` or `current_sensor_fault`.
    pub kind: String,
    pub effectiveness: f64,
}

/// One flight of the campaign.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FlightRecord {
    pub scenario: Scenario,
    pub strategy: StrategyKind,
    /// Trial number, 0-based; the flight's seed is the campaign's seed plus this.
    pub trial: usize,
    pub seed: u64,
    pub survived: bool,
    pub crashed: bool,
    /// RMS of e_x, e_y, e_z over the metrics window at the full control rate, m.
    pub rms: Axes,
    /// Largest |e_x|, |e_y|, |e_z| over the metrics window at the full control rate, m.
    pub max: Axes,
    #[serde(with = "num")]
    pub min_altitude_m: f64,
    #[serde(with = "num")]
    pub max_yaw_error_deg: f64,
    #[serde(with = "num")]
    pub max_tilt_deg: f64,
    pub saturated_steps: u64,
    pub control_steps: u64,
    pub detections: Vec<DetectionRecord>,
    /// Motors the health monitor still counts as running at the end (None: no monitor).
    pub healthy_motors: Option<usize>,
    /// `continue`, `land` or `uncontrollable` (None: no health monitor, e.g. Adaptive).
    pub health_decision: Option<String>,
    /// The flight's trace, relative to the output directory.
    pub csv: String,
    /// Statistics of z, e_x, e_y of the trace over the metrics window (the box plots).
    pub window: WindowBoxes,
}

/// Text of a serde unit enum (`"failed"` for `DetectionKind::Failed`).
fn serde_name<T: Serialize>(v: &T) -> String {
    match serde_json::to_value(v) {
        Ok(serde_json::Value::String(s)) => s,
        Ok(other) => other.to_string(),
        Err(_) => String::new(),
    }
}

impl FlightRecord {
    /// The record of a flown flight (its `window` is filled in from the trace later).
    pub fn from_report(r: &FlightReport, trial: usize, csv: String) -> Self {
        Self {
            scenario: r.scenario,
            strategy: r.strategy,
            trial,
            seed: r.seed,
            survived: r.survived,
            crashed: r.crashed,
            rms: r.rms.into(),
            max: r.max.into(),
            min_altitude_m: r.min_altitude_m,
            max_yaw_error_deg: r.max_yaw_error_deg,
            max_tilt_deg: r.max_tilt_deg,
            saturated_steps: r.saturated_steps,
            control_steps: r.control_steps,
            detections: r
                .detections
                .iter()
                .map(|d| DetectionRecord {
                    motor: d.motor,
                    injected_at_s: d.injected_at_s,
                    detected_at_s: d.detected_at_s,
                    latency_s: d.latency_s,
                    kind: serde_name(&d.kind),
                    effectiveness: d.effectiveness,
                })
                .collect(),
            healthy_motors: r.health.map(|h| h.healthy_motors),
            health_decision: r.health_decision.map(|d| serde_name(&d)),
            csv,
            window: WindowBoxes::default(),
        }
    }

    /// Position of the flight in the campaign's canonical order (scenario, strategy, trial).
    pub fn key(&self) -> FlightKey {
        FlightKey {
            scenario: self.scenario,
            strategy: self.strategy,
            trial: self.trial,
        }
    }
}

/// Identifies a flight of a campaign.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct FlightKey {
    pub scenario: Scenario,
    pub strategy: StrategyKind,
    pub trial: usize,
}

impl FlightKey {
    /// Sort key: the order of `Scenario::ALL`, then `StrategyKind::ALL`, then the trial.
    pub fn order(&self) -> (usize, usize, usize) {
        let s = Scenario::ALL
            .iter()
            .position(|x| *x == self.scenario)
            .unwrap_or(usize::MAX);
        let k = StrategyKind::ALL
            .iter()
            .position(|x| *x == self.strategy)
            .unwrap_or(usize::MAX);
        (s, k, self.trial)
    }

    /// File name of the flight's trace: `hover-stsmc-trial0003.csv`.
    pub fn csv_name(&self) -> String {
        format!(
            "{}-{}-trial{:04}.csv",
            self.scenario.name(),
            self.strategy.name(),
            self.trial
        )
    }
}

impl std::fmt::Display for FlightKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}/{}/trial {}",
            self.scenario.name(),
            self.strategy.name(),
            self.trial
        )
    }
}
