//! The integral sliding manifold shared by all strategies (eq. 24):
//! `s = e' + lambda e + k \int e dt - lambda e0 - e0'`, with `e = x - x_d` (eq. 25).
//! The `e0` terms put the system on the manifold at the first sample, so there is no reaching
//! phase at engagement.

/// Sliding-mode gains of one subsystem.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmcGains {
    /// Surface slope lambda, 1/s.
    pub lambda: f64,
    /// Surface integral gain k, 1/s^2.
    pub k: f64,
    /// Switching gain K (units of the subsystem's acceleration).
    pub switching: f64,
    /// Boundary layer epsilon of `sat(s/eps)`.
    pub epsilon: f64,
}

/// Saturation function `sat(v)`: v clipped to [-1, 1] (the boundary-layer substitute for sign).
pub fn sat(v: f64) -> f64 {
    v.clamp(-1.0, 1.0)
}

/// Error-state of one subsystem at one step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SurfaceSample {
    /// Tracking error e = x - x_d.
    pub e: f64,
    /// Error rate e' = x' - x_d'.
    pub de: f64,
    /// Sliding variable s.
    pub s: f64,
}

/// One integral sliding surface with its memory (integral of e and the engagement errors).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IntegralSurface {
    lambda: f64,
    k: f64,
    integral: f64,
    engaged: Option<(f64, f64)>,
}

impl IntegralSurface {
    pub fn new(lambda: f64, k: f64) -> Self {
        Self {
            lambda,
            k,
            integral: 0.0,
            engaged: None,
        }
    }

    /// Forgets the integral and the engagement errors (next update engages afresh).
    pub fn reset(&mut self) {
        self.integral = 0.0;
        self.engaged = None;
    }

    /// Integral of the error so far, error-units x s.
    pub fn integral(&self) -> f64 {
        self.integral
    }

    /// Advances the surface by `dt` with error `e` and error rate `de`. When `integrate` is false
    /// the integral is held (anti-windup while the demand cannot be allocated).
    pub fn update(&mut self, e: f64, de: f64, dt: f64, integrate: bool) -> SurfaceSample {
        let (e0, de0) = *self.engaged.get_or_insert((e, de));
        if integrate && e.is_finite() {
            self.integral += e * dt;
        }
        let s = de + self.lambda * e + self.k * self.integral - self.lambda * e0 - de0;
        SurfaceSample { e, de, s }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn surface_starts_at_zero_whatever_the_initial_error() {
        let mut s = IntegralSurface::new(3.0, 3.0);
        let out = s.update(0.7, -0.2, 0.01, true);
        assert!(out.s.abs() < 0.03, "{}", out.s);
    }

    #[test]
    fn surface_of_a_still_offset_accumulates_the_integral() {
        let mut s = IntegralSurface::new(3.0, 2.0);
        s.update(0.0, 0.0, 0.01, true);
        let mut last = 0.0;
        for _ in 0..100 {
            last = s.update(0.1, 0.0, 0.01, true).s;
        }
        // lambda e + k * (0.1 * 1 s) = 0.3 + 0.2
        assert!((last - 0.5).abs() < 1e-9, "{last}");
    }

    #[test]
    fn held_integral_does_not_grow() {
        let mut s = IntegralSurface::new(1.0, 1.0);
        for _ in 0..10 {
            s.update(1.0, 0.0, 0.1, false);
        }
        assert_eq!(s.integral(), 0.0);
    }
}
