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

/// Estimate of a constant disturbance acceleration on one subsystem, for the laws to cancel:
/// `d_hat' = gamma s`, bounded. The paper's law rejects a disturbance only while it is below the
/// switching gain K (then `s` settles inside the boundary layer); a larger one (a centre of
/// gravity 1 cm off, inertia and thrust coefficients off their model) leaves a steady error
/// `(d - K) / k`. With `x'' = f + g u + d`, `u = (nu - d_hat - K sat(s/eps)) / g`, the function
/// `V = s^2/2 + (d - d_hat)^2 / (2 gamma)` has `V' = -K s sat(s/eps) <= 0`: the estimate takes
/// the constant part of `d` and the switching term keeps its whole margin for what changes.
/// Inside the boundary layer `d - d_hat` decays with time constant `K / (eps gamma)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DisturbanceTrim {
    gamma: f64,
    limit: f64,
    value: f64,
}

impl DisturbanceTrim {
    /// A trim for a subsystem with `gains`, settling in `time_constant_s` inside the boundary
    /// layer, bounded by `limit_ratio` times the switching gain. A time constant of 0 (or a
    /// limit of 0) is no trim: the paper's law exactly.
    pub fn new(gains: &SmcGains, time_constant_s: f64, limit_ratio: f64) -> Self {
        let gamma = if time_constant_s > 0.0 && gains.epsilon > 0.0 {
            gains.switching / (gains.epsilon * time_constant_s)
        } else {
            0.0
        };
        Self {
            gamma,
            limit: (limit_ratio * gains.switching).max(0.0),
            value: 0.0,
        }
    }

    /// The estimate, in the subsystem's acceleration units.
    pub fn value(&self) -> f64 {
        self.value
    }

    pub fn reset(&mut self) {
        self.value = 0.0;
    }

    /// Advances the estimate with the sliding variable `s`; held when `adapt` is false (on the
    /// ground, or while the axis cannot be allocated).
    pub fn update(&mut self, s: f64, dt: f64, adapt: bool) -> f64 {
        if adapt && s.is_finite() {
            self.value = (self.value + self.gamma * s * dt).clamp(-self.limit, self.limit);
        }
        self.value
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

    fn roll_gains() -> SmcGains {
        SmcGains {
            lambda: 5.0,
            k: 4.0,
            switching: 5.0,
            epsilon: 0.15,
        }
    }

    /// `x'' = u + d` under the law `u = -lambda e' - k e - d_hat - K sat(s/eps)` from rest at the
    /// reference; returns the final error and the trim.
    fn fly_axis(d: f64, trim: &mut DisturbanceTrim, seconds: f64) -> (f64, f64) {
        let g = roll_gains();
        let mut surface = IntegralSurface::new(g.lambda, g.k);
        let (mut x, mut v, dt) = (0.0, 0.0, 0.001);
        for _ in 0..(seconds / dt) as usize {
            let s = surface.update(x, v, dt, true).s;
            let d_hat = trim.update(s, dt, true);
            let u = -g.lambda * v - g.k * x - d_hat - g.switching * sat(s / g.epsilon);
            v += (u + d) * dt;
            x += v * dt;
        }
        (x, trim.value())
    }

    #[test]
    fn a_disturbance_beyond_the_switching_gain_leaves_the_papers_law_off_its_reference() {
        // d = 7 > K = 5: the steady error of the law without trim is (d - K) / k = 0.5.
        let (e, _) = fly_axis(
            7.0,
            &mut DisturbanceTrim::new(&roll_gains(), 0.0, 1.0),
            20.0,
        );
        assert!((e - 0.5).abs() < 0.02, "{e}");
    }

    #[test]
    fn the_trim_takes_a_constant_disturbance_beyond_the_switching_gain() {
        let mut trim = DisturbanceTrim::new(&roll_gains(), 1.0, 1.0);
        let (e, d_hat) = fly_axis(7.0, &mut trim, 20.0);
        assert!(e.abs() < 1e-3, "error {e}");
        // It takes the part of d beyond what the switching term gives inside its layer.
        assert!(d_hat > 2.0 && d_hat <= 5.0, "trim {d_hat}");
    }

    #[test]
    fn the_trim_is_bounded_and_held() {
        let mut trim = DisturbanceTrim::new(&roll_gains(), 0.1, 0.5);
        for _ in 0..10_000 {
            trim.update(10.0, 0.01, true);
        }
        assert_eq!(trim.value(), 2.5);
        trim.update(-10.0, 0.01, false);
        trim.update(f64::NAN, 0.01, true);
        assert_eq!(trim.value(), 2.5);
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
