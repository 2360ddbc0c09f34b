//! The robustness campaign's figures per fault class x sequence x scenario x strategy
//! (`summary.json`): deterministic, computed from the flight records in canonical order, so
//! merged shards give the same bytes as one run.

use super::super::record::{num, Axes};
use super::super::stats::quantile_sorted;
use super::record::RobustRecord;
use super::spec::{FaultSet, GroupKey, SequenceKind};
use crate::fdi::FdiMode;
use crate::flight::FlightOutcome;
use crate::ftc::StrategyKind;
use octoftc_mission::Scenario;
use octoftc_sim::World;
use serde::{Deserialize, Serialize};

/// What a robustness campaign was (what shards must agree on to merge).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobustInfo {
    /// Always `robustness` (tells this output from the paper campaign's).
    pub campaign: String,
    pub octoftc_version: String,
    pub world: World,
    pub faults: Vec<FaultSet>,
    pub sequences: Vec<SequenceKind>,
    pub scenarios: Vec<Scenario>,
    pub strategies: Vec<StrategyKind>,
    pub trials: usize,
    /// Trial `k` flies with seed `seed + k`.
    pub seed: u64,
    pub fdi: FdiMode,
    pub failure_times_s: Vec<f64>,
    pub paper_motors: Vec<usize>,
    pub partial_effectiveness: [f64; 2],
    /// Sequences of four failures controllable at every step (what `random` draws from).
    pub random_sequences: usize,
    /// Sequences ending on a set the policy does not continue on (what `beyond` draws from).
    pub beyond_sequences: usize,
    /// Sets of 2, 3 and 4 motors the policy continues on (what `simultaneous` draws from).
    #[serde(default)]
    pub simultaneous_sets: Vec<usize>,
    /// Range of the gaps between `overlap` failures, s.
    #[serde(default)]
    pub overlap_gap_s: [f64; 2],
    pub metrics_window_s: [f64; 2],
    /// Length of every flight, s.
    pub duration_s: f64,
    pub traces: bool,
    pub trace_every: usize,
    /// FNV-1a 64 of the configuration (as JSON).
    pub config_fingerprint: String,
    /// The trials these results cover.
    pub trials_covered: Vec<usize>,
}

/// How flights ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Outcomes {
    pub survived: usize,
    pub landed: usize,
    pub descended: usize,
    pub crashed: usize,
    pub lost: usize,
}

impl Outcomes {
    fn add(&mut self, o: FlightOutcome) {
        match o {
            FlightOutcome::Survived => self.survived += 1,
            FlightOutcome::Landed => self.landed += 1,
            FlightOutcome::Descended => self.descended += 1,
            FlightOutcome::Crashed => self.crashed += 1,
            FlightOutcome::Lost => self.lost += 1,
        }
    }
}

/// Latency of the FDI's decisions over the detected injections, s (NaN when none).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Latency {
    pub n: usize,
    #[serde(with = "num")]
    pub median: f64,
    #[serde(with = "num")]
    pub p95: f64,
    #[serde(with = "num")]
    pub max: f64,
}

impl Latency {
    pub fn of(values: &[f64]) -> Self {
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        Self {
            n: v.len(),
            median: quantile_sorted(&v, 0.5),
            p95: quantile_sorted(&v, 0.95),
            max: v.last().copied().unwrap_or(f64::NAN),
        }
    }
}

/// The true classes of the confusion matrix's rows, in order.
pub const TRUE_CLASSES: [&str; 10] = [
    "stop",
    "brake",
    "seize",
    "prop_loss",
    "desync",
    "partial",
    "current_zero",
    "current_stuck",
    "rpm_stuck",
    "telemetry_lost",
];

/// The decided classes of its columns, in order (`none`: never decided).
pub const DECIDED_CLASSES: [&str; 8] = [
    "rotor_stopped",
    "prop_loss",
    "thrust_loss",
    "partial",
    "current_sensor_fault",
    "rpm_sensor_fault",
    "telemetry_lost",
    "none",
];

/// Injections of one true class by the class the FDI first gave them (its first decision on
/// the motor at or after the injection).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Decided {
    pub rotor_stopped: usize,
    pub prop_loss: usize,
    pub thrust_loss: usize,
    pub partial: usize,
    pub current_sensor_fault: usize,
    pub rpm_sensor_fault: usize,
    pub telemetry_lost: usize,
    /// Never decided.
    pub none: usize,
}

impl Decided {
    /// The counts in the order of [`DECIDED_CLASSES`].
    pub fn to_array(&self) -> [usize; 8] {
        [
            self.rotor_stopped,
            self.prop_loss,
            self.thrust_loss,
            self.partial,
            self.current_sensor_fault,
            self.rpm_sensor_fault,
            self.telemetry_lost,
            self.none,
        ]
    }

    fn slot(&mut self, class: &str) -> Option<&mut usize> {
        Some(match class {
            "rotor_stopped" => &mut self.rotor_stopped,
            "prop_loss" => &mut self.prop_loss,
            "thrust_loss" => &mut self.thrust_loss,
            "partial" => &mut self.partial,
            "current_sensor_fault" => &mut self.current_sensor_fault,
            "rpm_sensor_fault" => &mut self.rpm_sensor_fault,
            "telemetry_lost" => &mut self.telemetry_lost,
            "none" => &mut self.none,
            _ => return None,
        })
    }
}

/// A row of the confusion matrix: the injections of one true class.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ConfusionRow {
    /// The true class (one of [`TRUE_CLASSES`]).
    pub class: String,
    pub injections: usize,
    pub decided: Decided,
}

/// Counts the injections of `records` by true and first decided class: one row per true class
/// of [`TRUE_CLASSES`] (`all`: every one, else only those injected).
pub fn confusion<'a>(
    records: impl IntoIterator<Item = &'a RobustRecord>,
    all: bool,
) -> Vec<ConfusionRow> {
    let mut rows: Vec<ConfusionRow> = TRUE_CLASSES
        .iter()
        .map(|c| ConfusionRow {
            class: c.to_string(),
            injections: 0,
            decided: Decided::default(),
        })
        .collect();
    for r in records {
        for i in &r.injections {
            if let Some(row) = rows.iter_mut().find(|row| row.class == i.class) {
                if let Some(n) = row.decided.slot(i.decided_class()) {
                    *n += 1;
                    row.injections += 1;
                }
            }
        }
    }
    rows.retain(|r| all || r.injections > 0);
    rows
}

/// How the flights of one size of `simultaneous` set ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct SetSizeStats {
    /// Motors failed together.
    pub size: usize,
    pub flights: usize,
    pub survived: usize,
    pub outcomes: Outcomes,
}

/// One fault class on one sequence kind, scenarios and strategies together.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassSequenceStats {
    pub faults: FaultSet,
    pub sequence: SequenceKind,
    pub flights: usize,
    pub survived: usize,
    /// Largest heading error over the survived flights, deg (NaN when none survived).
    #[serde(with = "num")]
    pub max_yaw_error_deg: f64,
}

/// The figures of one group.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroupStats {
    #[serde(flatten)]
    pub key: GroupKey,
    pub flights: usize,
    /// `survived` in the flight report's sense (no crash, within 1 m of the reference, above
    /// 0.3 m after the climb).
    pub survived: usize,
    /// How the flights ended (the report's `outcome`).
    pub outcomes: Outcomes,
    /// Failures injected (thrust losses and telemetry faults), the thrust losses among them,
    /// and the thrust losses never declared.
    pub injected: usize,
    #[serde(default)]
    pub thrust_losses: usize,
    pub missed: usize,
    /// Misses of motors the allocator had idled (commanded below `fdi.min_judged_force_n` when
    /// the failure came): counted in `missed` too.
    #[serde(default)]
    pub missed_idled: usize,
    /// Misses in the flights that survived (a flight lost before a later failure is injected
    /// cannot detect it: those count in `missed` but not here).
    pub missed_in_survived: usize,
    /// Flights with at least one miss.
    pub flights_with_miss: usize,
    /// Decisions on a motor with no failure injected before them.
    pub false_alarms: usize,
    pub flights_with_false_alarm: usize,
    /// Thrust-loss decisions on a motor with nothing injected before them (healthy motors
    /// declared), per 1,000 failures injected (NaN when none), and of those the ones handed
    /// back (declared healthy again later, or not failed at the end).
    #[serde(default)]
    pub healthy_declared: usize,
    #[serde(default, with = "num")]
    pub healthy_declared_per_1000: f64,
    #[serde(default)]
    pub healthy_handed_back: usize,
    /// Telemetry faults injected, and those some decision called a sensor or telemetry fault.
    #[serde(default)]
    pub sensor_faults: usize,
    #[serde(default)]
    pub sensor_read: usize,
    /// Flights with a reconfiguration (some `failed` or `partial` decision).
    #[serde(default)]
    pub flights_reconfigured: usize,
    /// From each injection to the first thrust-loss decision on its motor.
    pub latency_s: Latency,
    /// Partial losses: |declared effectiveness - truth| 1 s after each, and how many of them
    /// were within 0.1.
    pub estimate_error_1s: Latency,
    pub estimate_within_0_1: usize,
    /// Over the survived flights: the largest max error, the mean RMS error, the largest
    /// heading error (NaN when none survived).
    pub max: Axes,
    pub rms: Axes,
    #[serde(with = "num")]
    pub max_yaw_error_deg: f64,
    /// Time saturated (some motor at a limit), over all flights: mean and largest, s.
    #[serde(with = "num")]
    pub saturated_mean_s: f64,
    #[serde(with = "num")]
    pub saturated_max_s: f64,
    /// Flights whose final failure set is one the policy does not continue on (by the true
    /// failures), and how those ended: sets it lands on (hover holds with little margin, or two
    /// axes tied), and sets it calls uncontrollable (hover impossible within the motor limits).
    pub beyond_flights: usize,
    pub beyond_land: Outcomes,
    pub beyond_uncontrollable: Outcomes,
    /// `simultaneous`: the flights per size of the set failed together (else empty).
    #[serde(default)]
    pub by_set_size: Vec<SetSizeStats>,
    /// The injections of the group by true class and the class first decided (true classes
    /// injected only).
    #[serde(default)]
    pub confusion: Vec<ConfusionRow>,
}

/// `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobustSummary {
    pub campaign: RobustInfo,
    pub groups: Vec<GroupStats>,
    /// Per fault class and sequence kind (scenarios and strategies together), canonical order.
    #[serde(default)]
    pub by_class_sequence: Vec<ClassSequenceStats>,
    /// Every injection of the campaign by true class (every row of [`TRUE_CLASSES`]) and the
    /// class the FDI first decided.
    #[serde(default)]
    pub confusion: Vec<ConfusionRow>,
}

fn max_nan(a: f64, b: f64) -> f64 {
    if a.is_nan() {
        b
    } else {
        a.max(b)
    }
}

/// Running totals over a group's records, in the order they come (what [`GroupStats::of`]
/// sums up).
struct GroupTally {
    outcomes: Outcomes,
    beyond_land: Outcomes,
    beyond_uncontrollable: Outcomes,
    latencies: Vec<f64>,
    estimate_errors: Vec<f64>,
    injected: usize,
    missed: usize,
    with_miss: usize,
    fa: usize,
    with_fa: usize,
    thrust_losses: usize,
    missed_idled: usize,
    healthy: usize,
    handed_back: usize,
    sensor_faults: usize,
    sensor_read: usize,
    reconfigured: usize,
    sizes: Vec<SetSizeStats>,
    missed_survived: usize,
    beyond: usize,
    max: [f64; 3],
    rms_sum: [f64; 3],
    yaw: f64,
    survived: usize,
    sat_sum: f64,
    sat_max: f64,
}

impl GroupTally {
    /// Nothing counted yet (the largest errors NaN until a flight survives).
    fn new() -> Self {
        Self {
            outcomes: Outcomes::default(),
            beyond_land: Outcomes::default(),
            beyond_uncontrollable: Outcomes::default(),
            latencies: Vec::new(),
            estimate_errors: Vec::new(),
            injected: 0,
            missed: 0,
            with_miss: 0,
            fa: 0,
            with_fa: 0,
            thrust_losses: 0,
            missed_idled: 0,
            healthy: 0,
            handed_back: 0,
            sensor_faults: 0,
            sensor_read: 0,
            reconfigured: 0,
            sizes: Vec::new(),
            missed_survived: 0,
            beyond: 0,
            max: [f64::NAN; 3],
            rms_sum: [0.0; 3],
            yaw: f64::NAN,
            survived: 0,
            sat_sum: 0.0,
            sat_max: f64::NAN,
        }
    }

    /// Counts one flight (`simultaneous`: also by the size of its failed set).
    fn add(&mut self, r: &RobustRecord, simultaneous: bool) {
        self.outcomes.add(r.outcome);
        self.injected += r.injections.len();
        self.thrust_losses += r.injections.iter().filter(|i| i.thrust_loss).count();
        self.missed += r.missed;
        self.missed_idled += r.missed_idled;
        self.healthy += r.healthy_declared;
        self.handed_back += r.handed_back;
        self.sensor_faults += r.injections.iter().filter(|i| !i.thrust_loss).count();
        self.sensor_read += r.injections.iter().filter(|i| i.read_as_sensor).count();
        self.reconfigured += usize::from(r.reconfigured);
        if simultaneous {
            self.add_set_size(r);
        }
        self.with_miss += usize::from(r.missed > 0);
        self.fa += r.false_alarms;
        self.with_fa += usize::from(r.false_alarms > 0);
        self.latencies
            .extend(r.injections.iter().filter_map(|i| i.latency_s));
        // Partial losses: how far the declared effectiveness is from the truth 1 s on.
        self.estimate_errors.extend(
            r.injections
                .iter()
                .filter(|i| i.class == "partial")
                .filter_map(|i| i.declared_after_1s.map(|d| (d - i.effectiveness).abs())),
        );
        self.add_beyond(r);
        if r.survived {
            self.add_survived(r);
        }
        self.sat_sum += r.saturated_time_s;
        self.sat_max = max_nan(self.sat_max, r.saturated_time_s);
    }

    /// Counts a `simultaneous` flight under the size of its set (sizes kept in order).
    fn add_set_size(&mut self, r: &RobustRecord) {
        let size = r.injections.len();
        let at = match self.sizes.binary_search_by_key(&size, |s| s.size) {
            Ok(at) => at,
            Err(at) => {
                self.sizes.insert(
                    at,
                    SetSizeStats {
                        size,
                        flights: 0,
                        survived: 0,
                        outcomes: Outcomes::default(),
                    },
                );
                at
            }
        };
        let s = &mut self.sizes[at];
        s.flights += 1;
        s.survived += usize::from(r.survived);
        s.outcomes.add(r.outcome);
    }

    /// Counts a flight whose last failure set is one the policy lands on or calls
    /// uncontrollable.
    fn add_beyond(&mut self, r: &RobustRecord) {
        match r.injections.last().map(|i| i.set_decision.as_str()) {
            Some("land") => {
                self.beyond += 1;
                self.beyond_land.add(r.outcome);
            }
            Some("uncontrollable") => {
                self.beyond += 1;
                self.beyond_uncontrollable.add(r.outcome);
            }
            _ => {}
        }
    }

    /// Counts a survived flight: its misses and tracking errors.
    fn add_survived(&mut self, r: &RobustRecord) {
        self.survived += 1;
        self.missed_survived += r.missed;
        let m = r.max.to_array();
        let s = r.rms.to_array();
        for i in 0..3 {
            self.max[i] = max_nan(self.max[i], m[i]);
            self.rms_sum[i] += s[i];
        }
        self.yaw = max_nan(self.yaw, r.max_yaw_error_deg);
    }

    /// The group's figures from the totals over all its `records`.
    fn into_stats(self, key: GroupKey, records: &[&RobustRecord]) -> GroupStats {
        let survived = self.survived;
        let rms = if survived > 0 {
            self.rms_sum.map(|s| s / survived as f64)
        } else {
            [f64::NAN; 3]
        };
        let (injected, healthy) = (self.injected, self.healthy);
        GroupStats {
            key,
            flights: records.len(),
            survived,
            outcomes: self.outcomes,
            injected,
            thrust_losses: self.thrust_losses,
            missed: self.missed,
            missed_idled: self.missed_idled,
            missed_in_survived: self.missed_survived,
            flights_with_miss: self.with_miss,
            false_alarms: self.fa,
            flights_with_false_alarm: self.with_fa,
            healthy_declared: healthy,
            healthy_declared_per_1000: if injected > 0 {
                1000.0 * healthy as f64 / injected as f64
            } else {
                f64::NAN
            },
            healthy_handed_back: self.handed_back,
            sensor_faults: self.sensor_faults,
            sensor_read: self.sensor_read,
            flights_reconfigured: self.reconfigured,
            latency_s: Latency::of(&self.latencies),
            estimate_error_1s: Latency::of(&self.estimate_errors),
            estimate_within_0_1: self.estimate_errors.iter().filter(|e| **e <= 0.1).count(),
            max: Axes::from_array(self.max),
            rms: Axes::from_array(rms),
            max_yaw_error_deg: self.yaw,
            saturated_mean_s: if records.is_empty() {
                f64::NAN
            } else {
                self.sat_sum / records.len() as f64
            },
            saturated_max_s: self.sat_max,
            beyond_flights: self.beyond,
            beyond_land: self.beyond_land,
            beyond_uncontrollable: self.beyond_uncontrollable,
            by_set_size: self.sizes,
            confusion: confusion(records.iter().copied(), false),
        }
    }
}

impl GroupStats {
    /// The figures of a group's records (given in canonical order).
    pub fn of(key: GroupKey, records: &[&RobustRecord]) -> Self {
        let mut tally = GroupTally::new();
        for r in records {
            tally.add(r, key.sequence == SequenceKind::Simultaneous);
        }
        tally.into_stats(key, records)
    }
}

impl RobustSummary {
    /// Groups in canonical order from records in canonical order.
    pub fn build(campaign: RobustInfo, records: &[RobustRecord]) -> Self {
        let mut groups: Vec<(GroupKey, Vec<&RobustRecord>)> = Vec::new();
        for r in records {
            let g = r.key.group();
            match groups.last_mut() {
                Some((k, v)) if *k == g => v.push(r),
                _ => groups.push((g, vec![r])),
            }
        }
        let groups: Vec<GroupStats> = groups
            .into_iter()
            .map(|(k, v)| GroupStats::of(k, &v))
            .collect();
        let mut by_class_sequence: Vec<ClassSequenceStats> = Vec::new();
        for g in &groups {
            let (faults, sequence) = (g.key.faults, g.key.sequence);
            let at = by_class_sequence
                .iter()
                .position(|c| c.faults == faults && c.sequence == sequence)
                .unwrap_or_else(|| {
                    by_class_sequence.push(ClassSequenceStats {
                        faults,
                        sequence,
                        flights: 0,
                        survived: 0,
                        max_yaw_error_deg: f64::NAN,
                    });
                    by_class_sequence.len() - 1
                });
            let c = &mut by_class_sequence[at];
            c.flights += g.flights;
            c.survived += g.survived;
            c.max_yaw_error_deg = max_nan(c.max_yaw_error_deg, g.max_yaw_error_deg);
        }
        Self {
            campaign,
            groups,
            by_class_sequence,
            confusion: confusion(records, true),
        }
    }
}
