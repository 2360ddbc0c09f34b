//! What the robustness campaign keeps of each flight (`flights.jsonl`, one per line), and the
//! FDI's scoring against the injections: latency, misses and false alarms.

use super::super::campaign::Failure;
use super::super::record::{num, Axes};
use super::spec::RobustKey;
use crate::fdi::DetectionKind;
use crate::flight::{DetectionReport, FailureSpec, FlightOutcome, FlightReport};
use serde::{Deserialize, Serialize};

/// Text of a serde unit enum (`"failed"` for `DetectionKind::Failed`).
fn serde_name<T: Serialize>(v: &T) -> String {
    match serde_json::to_value(v) {
        Ok(serde_json::Value::String(s)) => s,
        Ok(other) => other.to_string(),
        Err(_) => String::new(),
    }
}

/// How one injected failure was answered by the FDI.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InjectionRecord {
    pub motor: usize,
    pub injected_at_s: f64,
    /// `stop`, `brake`, `seize`, `prop_loss`, `desync` or `partial`.
    pub class: String,
    /// The thrust the motor still gives (0 for a complete loss).
    pub effectiveness: f64,
    /// The health policy's decision for the set of failures up to this one (`continue`,
    /// `land`, `uncontrollable`), from the true failures.
    pub set_decision: String,
    /// Time from the injection to the first thrust-loss decision (`failed` or `partial`) on
    /// that motor, s. None: missed (never declared a thrust loss during the flight).
    #[serde(default)]
    pub latency_s: Option<f64>,
    /// What the FDI believed at that first decision (its `class`), if any.
    #[serde(default)]
    pub detected_class: Option<String>,
}

/// One decision of the FDI.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobustDetection {
    pub motor: usize,
    pub detected_at_s: f64,
    /// `failed`, `partial` or `current_sensor_fault`.
    pub kind: String,
    pub class: String,
    /// No failure was injected on this motor before the decision.
    pub false_alarm: bool,
}

/// One flight of the robustness campaign.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobustRecord {
    #[serde(flatten)]
    pub key: RobustKey,
    pub seed: u64,
    pub failures: Vec<Failure>,
    pub injections: Vec<InjectionRecord>,
    pub detections: Vec<RobustDetection>,
    pub outcome: FlightOutcome,
    pub survived: bool,
    pub missed: usize,
    pub false_alarms: usize,
    /// RMS of e_x, e_y, e_z over the metrics window, m.
    pub rms: Axes,
    /// Largest |e_x|, |e_y|, |e_z| over the metrics window, m.
    pub max: Axes,
    #[serde(with = "num")]
    pub max_yaw_error_deg: f64,
    #[serde(with = "num")]
    pub max_tilt_deg: f64,
    #[serde(with = "num")]
    pub min_altitude_m: f64,
    /// Time with some motor at a limit while flying, s.
    #[serde(with = "num")]
    pub saturated_time_s: f64,
    /// The stack's own health decision at the end (None: no health monitor, e.g. Adaptive).
    #[serde(default)]
    pub health_decision: Option<String>,
    /// The trace, relative to the output directory (None: `--traces` not given).
    #[serde(default)]
    pub csv: Option<String>,
}

/// Whether a decision says the motor lost thrust (not a sensor fault).
fn is_thrust_loss(d: &DetectionReport) -> bool {
    matches!(d.kind, DetectionKind::Failed | DetectionKind::Partial)
}

/// Slack for comparing a decision's time with an injection's (one control period is 4 ms).
const TIME_EPS_S: f64 = 1e-9;

/// Scores the detections against the injected failures: for each failure the first
/// thrust-loss decision on its motor at or after the injection (none: a miss); a decision on a
/// motor with no failure injected at or before it is a false alarm.
pub fn score(
    failures: &[FailureSpec],
    detections: &[DetectionReport],
    set_decisions: &[String],
) -> (Vec<InjectionRecord>, Vec<RobustDetection>) {
    let injections = failures
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let first = detections
                .iter()
                .filter(|d| d.motor == f.motor && is_thrust_loss(d))
                .filter(|d| d.detected_at_s + TIME_EPS_S >= f.time_s)
                .min_by(|a, b| a.detected_at_s.total_cmp(&b.detected_at_s));
            InjectionRecord {
                motor: f.motor,
                injected_at_s: f.time_s,
                class: f.failure.name().to_string(),
                effectiveness: f.failure.effectiveness(),
                set_decision: set_decisions.get(i).cloned().unwrap_or_default(),
                latency_s: first.map(|d| d.detected_at_s - f.time_s),
                detected_class: first.map(|d| serde_name(&d.class)),
            }
        })
        .collect();
    let detections = detections
        .iter()
        .map(|d| RobustDetection {
            motor: d.motor,
            detected_at_s: d.detected_at_s,
            kind: serde_name(&d.kind),
            class: serde_name(&d.class),
            false_alarm: !failures
                .iter()
                .any(|f| f.motor == d.motor && f.time_s <= d.detected_at_s + TIME_EPS_S),
        })
        .collect();
    (injections, detections)
}

impl RobustRecord {
    /// The record of a flown flight. `set_decisions[i]`: the policy's decision with failures
    /// 0..=i in force.
    pub fn new(
        key: RobustKey,
        failures: &[FailureSpec],
        set_decisions: &[String],
        r: &FlightReport,
        csv: Option<String>,
    ) -> Self {
        let (injections, detections) = score(failures, &r.detections, set_decisions);
        Self {
            key,
            seed: r.seed,
            failures: failures.iter().map(Failure::from).collect(),
            missed: injections.iter().filter(|i| i.latency_s.is_none()).count(),
            false_alarms: detections.iter().filter(|d| d.false_alarm).count(),
            injections,
            detections,
            outcome: r.outcome,
            survived: r.survived,
            rms: r.rms.into(),
            max: r.max.into(),
            max_yaw_error_deg: r.max_yaw_error_deg,
            max_tilt_deg: r.max_tilt_deg,
            min_altitude_m: r.min_altitude_m,
            saturated_time_s: r.saturated_time_s,
            health_decision: r.health_decision.map(|d| serde_name(&d)),
            csv,
        }
    }
}
