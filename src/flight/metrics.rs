//! Tracking-error metrics over a time window (the paper's Tables 7-10: RMS and max of the
//! position errors over 17-45 s).

use serde::{Deserialize, Serialize};

/// RMS and largest absolute value of a signal over a window.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WindowStats {
    sum_sq: f64,
    max_abs: f64,
    n: u64,
}

impl WindowStats {
    pub fn push(&mut self, v: f64) {
        if v.is_finite() {
            self.sum_sq += v * v;
            self.max_abs = self.max_abs.max(v.abs());
        } else {
            self.max_abs = f64::INFINITY;
        }
        self.n += 1;
    }

    pub fn rms(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            (self.sum_sq / self.n as f64).sqrt()
        }
    }

    pub fn max(&self) -> f64 {
        self.max_abs
    }

    pub fn count(&self) -> u64 {
        self.n
    }
}

/// Metrics of e_x, e_y, e_z (m).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct AxisErrors {
    pub ex: f64,
    pub ey: f64,
    pub ez: f64,
}

/// Position-error statistics over a window.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ErrorWindow {
    pub start_s: f64,
    pub end_s: f64,
    axes: [WindowStats; 3],
}

impl ErrorWindow {
    pub fn new(start_s: f64, end_s: f64) -> Self {
        Self {
            start_s,
            end_s,
            axes: Default::default(),
        }
    }

    /// Adds a sample of error `e = position - reference` at time `t` if `t` is in the window.
    pub fn push(&mut self, t: f64, e: [f64; 3]) {
        if t >= self.start_s && t <= self.end_s {
            for (s, v) in self.axes.iter_mut().zip(e) {
                s.push(v);
            }
        }
    }

    pub fn rms(&self) -> AxisErrors {
        AxisErrors {
            ex: self.axes[0].rms(),
            ey: self.axes[1].rms(),
            ez: self.axes[2].rms(),
        }
    }

    pub fn max(&self) -> AxisErrors {
        AxisErrors {
            ex: self.axes[0].max(),
            ey: self.axes[1].max(),
            ez: self.axes[2].max(),
        }
    }

    pub fn samples(&self) -> u64 {
        self.axes[0].count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rms_of_a_sine_over_whole_periods_is_amplitude_over_root_two() {
        let mut w = ErrorWindow::new(1.0, 3.0);
        for k in 0..=4000 {
            let t = k as f64 * 0.001;
            let v = 0.2 * (std::f64::consts::TAU * t).sin();
            w.push(t, [v, 0.1, -0.3]);
        }
        let rms = w.rms();
        assert!((rms.ex - 0.2 / 2f64.sqrt()).abs() < 1e-3, "{rms:?}");
        assert!((rms.ey - 0.1).abs() < 1e-12 && (rms.ez - 0.3).abs() < 1e-12);
        let max = w.max();
        assert!((max.ex - 0.2).abs() < 1e-6 && (max.ez - 0.3).abs() < 1e-12);
        assert_eq!(w.samples(), 2001);
    }

    #[test]
    fn samples_outside_the_window_do_not_count() {
        let mut w = ErrorWindow::new(17.0, 45.0);
        w.push(16.99, [5.0; 3]);
        w.push(45.01, [5.0; 3]);
        w.push(20.0, [0.1; 3]);
        assert_eq!(w.max().ex, 0.1);
    }

    #[test]
    fn a_nan_error_is_an_infinite_max_not_a_silent_zero() {
        let mut w = ErrorWindow::new(0.0, 1.0);
        w.push(0.5, [f64::NAN, 0.0, 0.0]);
        assert!(w.max().ex.is_infinite());
    }
}
