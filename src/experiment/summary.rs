//! The campaign's figures: per scenario and strategy, the mean over trials of the RMS and max
//! errors (the paper's Tables 7-10) beside the paper's, survival, FDI latency, and the ranking.
//! Everything here is deterministic (a function of the configuration and seeds): it is what
//! `summary.json` holds. Timing lives apart, in [`super::timing`].

use super::campaign::CampaignInfo;
use super::paper::{Metric, PaperFigures};
use super::record::{num, Axes, FlightRecord};
use super::stats::{mean, sd, WindowBoxes};
use crate::ftc::StrategyKind;
use octoftc_mission::Scenario;
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;

/// Detections of the injected failures over a group's flights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DetectionSummary {
    /// Failures injected (over all the group's flights).
    pub injected: usize,
    pub detected: usize,
    pub missed: usize,
    /// Detections with no injected failure behind them.
    pub false_alarms: usize,
    /// Latency from injection to the first detection, s.
    pub latency_mean_s: Option<f64>,
    pub latency_max_s: Option<f64>,
}

/// One strategy in one scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroupSummary {
    pub strategy: StrategyKind,
    pub trials: usize,
    pub survived: usize,
    pub crashed: usize,
    /// Mean over trials of each flight's RMS error over the window, m.
    pub rms: Axes,
    /// Mean over trials of each flight's max |error| over the window, m.
    pub max: Axes,
    /// Standard deviation over trials of the above, m.
    pub rms_sd: Axes,
    pub max_sd: Axes,
    pub paper_rms: Option<Axes>,
    pub paper_max: Option<Axes>,
    /// Ours over the paper's.
    pub rms_ratio: Option<Axes>,
    pub max_ratio: Option<Axes>,
    pub detection: DetectionSummary,
    /// Mean over trials of the fraction of control steps with a motor at its limit.
    pub saturated_fraction: f64,
    /// Lowest altitude after the climb over all trials, m.
    #[serde(with = "num")]
    pub lowest_altitude_m: f64,
    /// Largest tilt in the window over all trials, degrees.
    #[serde(with = "num")]
    pub max_tilt_deg: f64,
    #[serde(with = "num")]
    pub max_yaw_error_deg: f64,
    /// z, e_x, e_y, e_z of the trials' mean trace over the window (the paper's Figs. 9 and 14).
    pub mean_trace_window: WindowBoxes,
}

/// Strategies from best to worst by the sum of a metric over e_x, e_y, e_z.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Ranking {
    /// `rms` or `max`.
    pub metric: String,
    pub ours: Vec<StrategyKind>,
    pub paper: Option<Vec<StrategyKind>>,
    pub agrees_with_paper: Option<bool>,
}

/// Paper table numbers of a scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PaperTables {
    pub rms: Option<u32>,
    pub max: Option<u32>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScenarioSummary {
    pub scenario: Scenario,
    pub paper_tables: PaperTables,
    pub strategies: Vec<GroupSummary>,
    pub rankings: Vec<Ranking>,
}

/// Contents of `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub campaign: CampaignInfo,
    /// Where the paper's figures were compared from (None: not found, no comparison).
    pub paper_reference: Option<String>,
    pub scenarios: Vec<ScenarioSummary>,
    /// Every flight, in canonical order (scenario, strategy, trial).
    pub flights: Vec<FlightRecord>,
}

fn axes_stat(
    records: &[&FlightRecord],
    pick: impl Fn(&FlightRecord) -> Axes,
    stat: fn(&[f64]) -> f64,
) -> Axes {
    let col = |i: usize| {
        stat(
            &records
                .iter()
                .map(|r| pick(r).to_array()[i])
                .collect::<Vec<_>>(),
        )
    };
    Axes::new(col(0), col(1), col(2))
}

/// Detections of a group's flights against the campaign's failures.
pub fn detection_summary(records: &[&FlightRecord], info: &CampaignInfo) -> DetectionSummary {
    let mut injected = 0;
    let mut latencies = Vec::new();
    let mut false_alarms = 0;
    for r in records {
        let duration = r.scenario.duration_s();
        injected += info
            .failures
            .iter()
            .filter(|f| f.time_s <= duration)
            .count();
        let mut seen = BTreeSet::new();
        for d in &r.detections {
            match (d.injected_at_s, d.latency_s) {
                (Some(at), Some(l)) => {
                    if seen.insert((d.motor, at.to_bits())) {
                        latencies.push(l);
                    }
                }
                _ => false_alarms += 1,
            }
        }
    }
    let detected = latencies.len();
    DetectionSummary {
        injected,
        detected,
        missed: injected.saturating_sub(detected),
        false_alarms,
        latency_mean_s: (!latencies.is_empty()).then(|| mean(&latencies)),
        latency_max_s: latencies.iter().copied().reduce(f64::max),
    }
}

/// Strategies ordered by `score` (lowest first; NaN last; ties keep the given order).
fn rank(strategies: &[StrategyKind], score: impl Fn(StrategyKind) -> f64) -> Vec<StrategyKind> {
    let mut v = strategies.to_vec();
    v.sort_by(|a, b| score(*a).total_cmp(&score(*b)));
    v
}

impl GroupSummary {
    pub fn of(
        scenario: Scenario,
        strategy: StrategyKind,
        records: &[&FlightRecord],
        mean_trace_window: WindowBoxes,
        info: &CampaignInfo,
        paper: Option<&PaperFigures>,
    ) -> Self {
        let rms = axes_stat(records, |r| r.rms, mean);
        let max = axes_stat(records, |r| r.max, mean);
        let paper_rms = paper.and_then(|p| p.errors(scenario, strategy, Metric::Rms));
        let paper_max = paper.and_then(|p| p.errors(scenario, strategy, Metric::Max));
        let fold = |f: fn(&FlightRecord) -> f64, init: f64, op: fn(f64, f64) -> f64| {
            records.iter().map(|r| f(r)).fold(init, op)
        };
        Self {
            strategy,
            trials: records.len(),
            survived: records.iter().filter(|r| r.survived).count(),
            crashed: records.iter().filter(|r| r.crashed).count(),
            rms,
            max,
            rms_sd: axes_stat(records, |r| r.rms, sd),
            max_sd: axes_stat(records, |r| r.max, sd),
            paper_rms,
            paper_max,
            rms_ratio: paper_rms.map(|p| rms.ratio(p)),
            max_ratio: paper_max.map(|p| max.ratio(p)),
            detection: detection_summary(records, info),
            saturated_fraction: mean(
                &records
                    .iter()
                    .map(|r| r.saturated_steps as f64 / r.control_steps.max(1) as f64)
                    .collect::<Vec<_>>(),
            ),
            lowest_altitude_m: fold(|r| r.min_altitude_m, f64::INFINITY, f64::min),
            max_tilt_deg: fold(|r| r.max_tilt_deg, 0.0, f64::max),
            max_yaw_error_deg: fold(|r| r.max_yaw_error_deg, 0.0, f64::max),
            mean_trace_window,
        }
    }
}

impl Summary {
    /// Aggregates `flights` (any order; they are sorted) into the campaign's figures.
    /// `mean_trace_window(scenario, strategy)` gives the window statistics of the group's mean trace.
    pub fn build(
        campaign: CampaignInfo,
        mut flights: Vec<FlightRecord>,
        mean_trace_window: &dyn Fn(Scenario, StrategyKind) -> WindowBoxes,
        paper: Option<&PaperFigures>,
    ) -> Self {
        flights.sort_by_key(|r| r.key().order());
        let scenarios = campaign
            .scenarios
            .iter()
            .map(|&scenario| {
                let strategies: Vec<GroupSummary> = campaign
                    .strategies
                    .iter()
                    .map(|&strategy| {
                        let mine: Vec<&FlightRecord> = flights
                            .iter()
                            .filter(|r| r.scenario == scenario && r.strategy == strategy)
                            .collect();
                        GroupSummary::of(
                            scenario,
                            strategy,
                            &mine,
                            mean_trace_window(scenario, strategy),
                            &campaign,
                            paper,
                        )
                    })
                    .collect();
                let rankings = [Metric::Rms, Metric::Max]
                    .into_iter()
                    .map(|metric| {
                        let pick = |g: &GroupSummary| match metric {
                            Metric::Rms => (g.rms, g.paper_rms),
                            Metric::Max => (g.max, g.paper_max),
                        };
                        let ours = rank(&campaign.strategies, |k| {
                            strategies
                                .iter()
                                .find(|g| g.strategy == k)
                                .map_or(f64::NAN, |g| pick(g).0.sum())
                        });
                        let have_paper = strategies.iter().all(|g| pick(g).1.is_some());
                        let paper = have_paper.then(|| {
                            rank(&campaign.strategies, |k| {
                                strategies
                                    .iter()
                                    .find(|g| g.strategy == k)
                                    .and_then(|g| pick(g).1)
                                    .map_or(f64::NAN, Axes::sum)
                            })
                        });
                        Ranking {
                            metric: metric.name().to_string(),
                            agrees_with_paper: paper.as_ref().map(|p| *p == ours),
                            ours,
                            paper,
                        }
                    })
                    .collect();
                ScenarioSummary {
                    scenario,
                    paper_tables: PaperTables {
                        rms: paper.and_then(|p| p.table(scenario, Metric::Rms)),
                        max: paper.and_then(|p| p.table(scenario, Metric::Max)),
                    },
                    strategies,
                    rankings,
                }
            })
            .collect();
        Self {
            campaign,
            paper_reference: paper.map(|_| {
                format!(
                    "reference/{} and reference/{}",
                    super::paper::RESULTS_FILE,
                    super::paper::CPU_FILE
                )
            }),
            scenarios,
            flights,
        }
    }
}
