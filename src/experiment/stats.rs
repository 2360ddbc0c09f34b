//! Order statistics for the box-and-whisker plots (box = middle quartiles, whiskers = extremes,
//! mean and median marked) and the means over trials. The RMS comes from
//! [`crate::flight::metrics::WindowStats`], the same code that gives the flights' metrics.

use super::record::num;
use crate::flight::metrics::WindowStats;
use serde::{Deserialize, Serialize};

/// Five-number summary, mean and RMS of a sample.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct BoxStats {
    pub n: usize,
    #[serde(with = "num")]
    pub min: f64,
    /// First quartile (25 %).
    #[serde(with = "num")]
    pub q1: f64,
    #[serde(with = "num")]
    pub median: f64,
    /// Third quartile (75 %).
    #[serde(with = "num")]
    pub q3: f64,
    #[serde(with = "num")]
    pub max: f64,
    #[serde(with = "num")]
    pub mean: f64,
    #[serde(with = "num")]
    pub rms: f64,
    /// Largest absolute value.
    #[serde(with = "num")]
    pub max_abs: f64,
}

/// The `p` quantile (0..=1) of sorted values, linear between order statistics (numpy's
/// default, R's type 7). NaN for an empty sample.
pub fn quantile_sorted(sorted: &[f64], p: f64) -> f64 {
    match sorted.len() {
        0 => f64::NAN,
        1 => sorted[0],
        n => {
            let h = p.clamp(0.0, 1.0) * (n - 1) as f64;
            let lo = h.floor() as usize;
            let hi = (lo + 1).min(n - 1);
            sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
        }
    }
}

/// Arithmetic mean, summed in the given order (NaN for an empty sample).
pub fn mean(values: &[f64]) -> f64 {
    if values.is_empty() {
        f64::NAN
    } else {
        values.iter().sum::<f64>() / values.len() as f64
    }
}

/// Sample standard deviation (n - 1); 0 for fewer than two values.
pub fn sd(values: &[f64]) -> f64 {
    if values.len() < 2 {
        return 0.0;
    }
    let m = mean(values);
    (values.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / (values.len() - 1) as f64).sqrt()
}

impl BoxStats {
    pub fn of(values: &[f64]) -> Self {
        let mut sorted = values.to_vec();
        sorted.sort_by(f64::total_cmp);
        let mut w = WindowStats::default();
        for v in values {
            w.push(*v);
        }
        Self {
            n: values.len(),
            min: sorted.first().copied().unwrap_or(f64::NAN),
            q1: quantile_sorted(&sorted, 0.25),
            median: quantile_sorted(&sorted, 0.5),
            q3: quantile_sorted(&sorted, 0.75),
            max: sorted.last().copied().unwrap_or(f64::NAN),
            mean: mean(values),
            rms: w.rms(),
            max_abs: w.max(),
        }
    }
}

/// Statistics of the altitude z and the errors e_x, e_y over the metrics window.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct WindowBoxes {
    pub z: BoxStats,
    pub ex: BoxStats,
    pub ey: BoxStats,
    /// e_z too (not plotted by the paper).
    pub ez: BoxStats,
}
