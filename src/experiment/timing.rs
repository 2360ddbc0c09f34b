//! Computation time of the controllers, the analogue of the paper's Table 11: the time the
//! controller step itself takes over the metrics window, measured inside each flight around the
//! call (`FlightReport::controller_cpu_s`, `controller_step_s`).
//!
//! These are wall-clock times of the flight's thread (a proxy for its CPU time: each flight runs
//! on one thread, one thread per core), so they are not deterministic: they go to `timing.json`,
//! never to `summary.json`. Per-step times are kept as a histogram with 64 logarithmic bins per
//! octave (median and p99 to within 1.1 %), which merges exactly across shards.

use super::paper::PaperFigures;
use super::record::FlightKey;
use crate::flight::FlightReport;
use crate::ftc::StrategyKind;
use octoftc_mission::Scenario;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

const BINS_PER_OCTAVE: f64 = 64.0;
/// Times at or below this fall in bin 0, s.
const FLOOR_S: f64 = 1e-9;

/// Histogram of per-step times on logarithmic bins.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct StepHistogram {
    /// `(bin, count)` for the non-empty bins, by bin.
    bins: Vec<(u32, u64)>,
}

fn bin_of(d: f64) -> u32 {
    if d.is_nan() || d <= FLOOR_S {
        0
    } else {
        ((d / FLOOR_S).log2() * BINS_PER_OCTAVE)
            .floor()
            .min(u32::MAX as f64 - 2.0) as u32
            + 1
    }
}

fn bin_center(b: u32) -> f64 {
    if b == 0 {
        FLOOR_S
    } else {
        FLOOR_S * ((b as f64 - 0.5) / BINS_PER_OCTAVE).exp2()
    }
}

impl StepHistogram {
    pub fn of(times_s: &[f64]) -> Self {
        let mut m = BTreeMap::new();
        for d in times_s {
            *m.entry(bin_of(*d)).or_insert(0u64) += 1;
        }
        Self {
            bins: m.into_iter().collect(),
        }
    }

    pub fn merge(&mut self, other: &StepHistogram) {
        let mut m: BTreeMap<u32, u64> = self.bins.iter().copied().collect();
        for (b, c) in &other.bins {
            *m.entry(*b).or_insert(0) += c;
        }
        self.bins = m.into_iter().collect();
    }

    pub fn count(&self) -> u64 {
        self.bins.iter().map(|(_, c)| c).sum()
    }

    /// The `p` quantile (0..=1), as the centre of its bin; None when empty.
    pub fn quantile(&self, p: f64) -> Option<f64> {
        let n = self.count();
        if n == 0 {
            return None;
        }
        let rank = ((p.clamp(0.0, 1.0) * n as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (b, c) in &self.bins {
            seen += c;
            if seen >= rank {
                return Some(bin_center(*b));
            }
        }
        self.bins.last().map(|(b, _)| bin_center(*b))
    }
}

/// Controller time of one flight.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FlightTiming {
    pub scenario: Scenario,
    pub strategy: StrategyKind,
    pub trial: usize,
    /// Controller time summed over the metrics window, s.
    pub controller_s: f64,
    /// Control steps in the window.
    pub steps: u64,
    pub step_histogram: StepHistogram,
}

impl FlightTiming {
    pub fn from_report(r: &FlightReport, trial: usize) -> Self {
        Self {
            scenario: r.scenario,
            strategy: r.strategy,
            trial,
            controller_s: r.controller_cpu_s,
            steps: r.controller_step_s.len() as u64,
            step_histogram: StepHistogram::of(&r.controller_step_s),
        }
    }

    pub fn key(&self) -> FlightKey {
        FlightKey {
            scenario: self.scenario,
            strategy: self.strategy,
            trial: self.trial,
        }
    }
}

/// Table 11 for one strategy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StrategyTiming {
    pub strategy: StrategyKind,
    pub flights: usize,
    /// Controller time over the metrics window, mean per flight, s.
    #[serde(with = "super::record::num")]
    pub window_s_mean: f64,
    pub step_median_s: Option<f64>,
    pub step_p99_s: Option<f64>,
    /// `window_s_mean` over Multiplexing's.
    pub ratio_to_multiplexing: Option<f64>,
    /// `step_median_s` over Multiplexing's (robust to the few long steps and to preemption).
    pub median_ratio_to_multiplexing: Option<f64>,
    /// The paper's Table 11, s.
    pub paper_s: Option<f64>,
    pub paper_ratio_to_multiplexing: Option<f64>,
}

/// Contents of `timing.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TimingSummary {
    pub note: String,
    pub per_strategy: Vec<StrategyTiming>,
    pub flights: Vec<FlightTiming>,
}

pub const TIMING_NOTE: &str = "Wall-clock time of the controller step on the flight's own thread, summed over the metrics window; \
measured inside each run on this machine, with flights running in parallel (one per core). Not deterministic: kept out of summary.json.";

impl TimingSummary {
    /// Pools the flights by strategy (over the scenarios, as Table 11 does).
    pub fn of(
        mut flights: Vec<FlightTiming>,
        strategies: &[StrategyKind],
        paper: Option<&PaperFigures>,
    ) -> Self {
        flights.sort_by_key(|f| f.key().order());
        let paper_s = |k: StrategyKind| paper.and_then(|p| p.cpu_s(k));
        let mut per_strategy: Vec<StrategyTiming> = strategies
            .iter()
            .map(|&k| {
                let mine: Vec<&FlightTiming> = flights.iter().filter(|f| f.strategy == k).collect();
                let mut h = StepHistogram::default();
                for f in &mine {
                    h.merge(&f.step_histogram);
                }
                let total: f64 = mine.iter().map(|f| f.controller_s).sum();
                StrategyTiming {
                    strategy: k,
                    flights: mine.len(),
                    window_s_mean: if mine.is_empty() {
                        f64::NAN
                    } else {
                        total / mine.len() as f64
                    },
                    step_median_s: h.quantile(0.5),
                    step_p99_s: h.quantile(0.99),
                    ratio_to_multiplexing: None,
                    median_ratio_to_multiplexing: None,
                    paper_s: paper_s(k),
                    paper_ratio_to_multiplexing: match (
                        paper_s(k),
                        paper_s(StrategyKind::Multiplexing),
                    ) {
                        (Some(a), Some(b)) if b > 0.0 => Some(a / b),
                        _ => None,
                    },
                }
            })
            .collect();
        let base = per_strategy
            .iter()
            .find(|s| s.strategy == StrategyKind::Multiplexing)
            .map(|s| s.window_s_mean)
            .filter(|b| b.is_finite() && *b > 0.0);
        let base_median = per_strategy
            .iter()
            .find(|s| s.strategy == StrategyKind::Multiplexing)
            .and_then(|s| s.step_median_s)
            .filter(|b| *b > 0.0);
        for s in &mut per_strategy {
            s.ratio_to_multiplexing = base.map(|b| s.window_s_mean / b).filter(|r| r.is_finite());
            s.median_ratio_to_multiplexing = base_median.zip(s.step_median_s).map(|(b, m)| m / b);
        }
        Self {
            note: TIMING_NOTE.to_string(),
            per_strategy,
            flights,
        }
    }
}
