//! After a partial loss is declared: its effectiveness refined from the motor's own current.
//!
//! The decision's share comes from the body and the current together while the current sensor
//! is still falling (its lag, 0.31 s, is most of the decision time), so it can be off by a
//! tenth or two, and a symmetric set leaves the body no way to tell the motors' shares apart.
//! The current tells each motor's share alone once the sensor has caught up: a damaged
//! propeller draws `e Kt w^2 / Km` of drag current where a whole one draws `Kt w^2 / Km`.
//!
//! The nominal model runs with the declared effectiveness `e_d`, so the reading's residual
//! against it is, with `D` the healthy drag current, `A` the sensor's lagged response since
//! the loss's onset and `B` since the model took `e_d`:
//!
//! `r = -(1 - e) D A + (1 - e_d) D B`,
//!
//! which gives each fresh sample's estimate `1 - e = ((1 - e_d) D B - r) / (D A)`. Both lagged
//! drag currents are tracked here through the nominal lag, the healthy one from the onset
//! (seeded with the bank's drop at the decision) and the model's own removal from its first
//! partial decision on. The estimate is the mean of the decision's share and the samples,
//! each weighted by its inverse variance: the decision's as [`PRIOR_STD`], a sample's its
//! residual's uncertainty over the healthy drop. A sample counts once the reading has fallen
//! at least half way (`A >= 1/2`) and only if it tells the share to [`MAX_SAMPLE_STD`]: an
//! allocator that all but idles the damaged motor leaves it a drag current of a few tenths of
//! an ampere, which says nothing. The estimate is published when it moves by
//! [`PUBLISH_STEP`] or more.

use octoftc_hal::MOTORS;

/// Standard deviation of the decision's share: what the decisions' errors 1 s after the loss
/// spread over on the tuning seeds (median 0.05, 85th percentile 0.1).
pub const PRIOR_STD: f64 = 0.1;
/// A sample whose share is more uncertain than this is not used.
pub const MAX_SAMPLE_STD: f64 = 0.25;
/// A refined effectiveness is published when it differs by this much from the declared one.
pub const PUBLISH_STEP: f64 = 0.03;
/// Share of the healthy drag current the reading must have fallen by since the onset before
/// its samples count (the estimate divides by it).
const MIN_RESPONSE: f64 = 0.5;
/// Smallest share the reading's drop at the decision is divided by (a declared share near 0
/// says nothing of the drop).
const MIN_SEED_SHARE: f64 = 0.05;
/// Bounds of a refined effectiveness: a partial loss stays partial (a complete one is the
/// decision stage's to declare; a motor the current finds all but whole stays at the
/// upper bound, still declared).
const BOUNDS: [f64; 2] = [0.05, 0.95];

/// One motor's refinement state.
#[derive(Debug, Clone, Copy, Default)]
struct Track {
    active: bool,
    /// The healthy drag current through the nominal lag since the onset, A.
    healthy_drop_a: f64,
    /// What the model has removed of it since it took the declared effectiveness, A.
    model_drop_a: f64,
    /// The healthy drag current the last step (the drop's target), A.
    drag_a: f64,
    /// The declared share, and the samples' weighted sum and weight.
    prior_share: f64,
    sum: f64,
    weight: f64,
    last_sample_s: f64,
}

/// The refinement of every declared partial loss.
#[derive(Debug, Clone)]
pub struct Refiner {
    lag_s: f64,
    tracks: [Track; MOTORS],
}

/// One motor's inputs in one step.
#[derive(Debug, Clone, Copy)]
pub struct CurrentReading {
    /// A trusted, fresh current sample with its residual against the model and that
    /// residual's standard deviation, and its time.
    pub residual_a: Option<(f64, f64)>,
    pub sample_s: f64,
    /// The model's present drag current (at the effectiveness it runs with), gain-corrected, A.
    pub model_drag_a: f64,
    /// The effectiveness the model runs with.
    pub effectiveness: f64,
}

impl Refiner {
    /// `lag_s`: the current sensor's nominal time constant.
    pub fn new(lag_s: f64) -> Self {
        Self {
            lag_s,
            tracks: [Track::default(); MOTORS],
        }
    }

    /// Motor `i` was declared partial with `share` lost; `bank_drop_a`: the bank's drop of its
    /// current since the alarm's onset (the healthy drag current through the lag), and
    /// `residual_a` the reading's residual against the healthy model at the decision, used
    /// when this is its first partial decision.
    ///
    /// The bank's drop is right for a loss that began at the alarm's onset. A loss that began
    /// later in an alarm kept open (failures a fraction of a second apart) has fallen less:
    /// the reading shows `share * drop`, so the drop is taken no larger than `-residual /
    /// share` (else the first samples read the share too small, by the ratio of the two).
    pub fn declared(&mut self, i: usize, share: f64, bank_drop_a: f64, residual_a: Option<f64>) {
        let t = &mut self.tracks[i];
        if !t.active {
            let mut drop = bank_drop_a.max(0.0);
            if let Some(r) = residual_a.filter(|r| r.is_finite()) {
                drop = drop.min((-r).max(0.0) / share.max(MIN_SEED_SHARE));
            }
            *t = Track {
                active: true,
                healthy_drop_a: drop,
                last_sample_s: f64::NEG_INFINITY,
                ..Track::default()
            };
        }
        // A new decision is a new prior; the samples so far were read against the old one.
        t.prior_share = share.clamp(0.0, 1.0);
        t.sum = 0.0;
        t.weight = 0.0;
    }

    /// Motor `i` failed completely or was handed back: nothing to refine.
    pub fn stop(&mut self, i: usize) {
        self.tracks[i] = Track::default();
    }

    /// One step of `dt` for motor `i`; returns a refined effectiveness to publish, if any.
    pub fn step(&mut self, i: usize, dt: f64, r: &CurrentReading) -> Option<f64> {
        let t = &mut self.tracks[i];
        if !t.active || r.effectiveness <= 0.0 {
            return None;
        }
        // The healthy drag current behind the model's present one.
        t.drag_a = r.model_drag_a / r.effectiveness;
        let a = (dt / self.lag_s).min(1.0);
        t.healthy_drop_a += (t.drag_a - t.healthy_drop_a) * a;
        t.model_drop_a += ((1.0 - r.effectiveness) * t.drag_a - t.model_drop_a) * a;
        let (res, res_std) = r.residual_a?;
        // A new sample only (NaN times and deviations compare false: no sample).
        let new = r.sample_s > t.last_sample_s;
        let usable = res.is_finite() && res_std > 0.0;
        if !new || !usable {
            return None;
        }
        t.last_sample_s = r.sample_s;
        if t.drag_a <= 0.0 || t.healthy_drop_a < MIN_RESPONSE * t.drag_a {
            return None;
        }
        let sd = res_std / t.healthy_drop_a;
        if sd > MAX_SAMPLE_STD {
            return None;
        }
        let share = (t.model_drop_a - res) / t.healthy_drop_a;
        let w = 1.0 / (sd * sd);
        t.sum += w * share;
        t.weight += w;
        let w0 = 1.0 / (PRIOR_STD * PRIOR_STD);
        let mean = (w0 * t.prior_share + t.sum) / (w0 + t.weight);
        let e = (1.0 - mean).clamp(BOUNDS[0], BOUNDS[1]);
        ((e - r.effectiveness).abs() >= PUBLISH_STEP).then_some(e)
    }

    /// Whether motor `i`'s declared partial loss is being refined.
    pub fn active(&self, i: usize) -> bool {
        self.tracks[i].active
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LAG: f64 = 0.311;
    const DT: f64 = 0.004;

    /// A motor whose healthy drag current is `d` A loses `1 - e` of its propeller at 0; the
    /// decision at `t_d` declares `e_d`. The reading's residual against the model follows the
    /// sensor's first-order lag (hand-computed closed forms, 100 Hz samples); returns the
    /// effectiveness published last by `until`.
    fn run(e: f64, e_d: f64, t_d: f64, until: f64, d: f64) -> f64 {
        run_in_alarm(e, e_d, t_d, until, d, 0.0, false)
    }

    /// As [`run`] in an alarm opened at `alarm_s` (at or before the loss at 0: the bank's
    /// drop is since then), the reading's residual at the decision passed if `residual`.
    fn run_in_alarm(
        e: f64,
        e_d: f64,
        t_d: f64,
        until: f64,
        d: f64,
        alarm_s: f64,
        residual: bool,
    ) -> f64 {
        let mut f = Refiner::new(LAG);
        let lagged = |since: f64, t: f64| 1.0 - (-(t - since).max(0.0) / LAG).exp();
        let mut published = e_d;
        let mut t = 0.0;
        let mut declared = false;
        let mut next_sample = 0.0;
        while t < until {
            t += DT;
            if !declared && t >= t_d {
                let at_decision = -(1.0 - e) * d * lagged(0.0, t);
                let r = residual.then_some(at_decision);
                f.declared(0, 1.0 - e_d, d * lagged(alarm_s, t), r);
                declared = true;
                published = e_d;
            }
            if !declared {
                continue;
            }
            // The model ran with e_d since t_d, and with what was published since.
            let residual = -(1.0 - e) * d * lagged(0.0, t) + (1.0 - e_d) * d * lagged(t_d, t);
            let sample = t >= next_sample;
            if sample {
                next_sample += 0.01;
            }
            let reading = CurrentReading {
                residual_a: sample.then_some((residual, 0.3)),
                sample_s: t,
                model_drag_a: e_d * d,
                effectiveness: e_d,
            };
            if let Some(p) = f.step(0, DT, &reading) {
                published = p;
            }
        }
        published
    }

    #[test]
    fn an_optimistic_decision_is_refined_to_the_loss_the_current_shows() {
        // Declared 0.55 left, 0.4 left in truth: by 1 s the estimate is within 0.05.
        let e = run(0.4, 0.55, 0.25, 1.0, 5.0);
        assert!((e - 0.4).abs() < 0.05, "refined to {e}");
    }

    #[test]
    fn a_loss_late_in_an_open_alarm_is_read_from_its_own_onset() {
        // The alarm opened 0.6 s before this loss (another failure): the bank's drop at the
        // decision, 0.2 s after the loss, is 93 % of the drag current, the reading's 47 %.
        // Declared right (0.4 left), it stays within 0.05 of it at 1 s.
        let e = run_in_alarm(0.4, 0.4, 0.2, 1.0, 5.0, -0.6, true);
        assert!((e - 0.4).abs() < 0.05, "refined to {e}");
    }

    #[test]
    fn the_bank_s_drop_is_kept_when_the_reading_has_fallen_as_far() {
        // A loss at the alarm's onset, declared too optimistic (0.55 left, 0.4 in truth): the
        // reading has fallen further than the declared share says, so the bank's drop stands
        // and the estimate comes down as without the reading.
        let with = run_in_alarm(0.4, 0.55, 0.25, 1.0, 5.0, 0.0, true);
        let without = run_in_alarm(0.4, 0.55, 0.25, 1.0, 5.0, 0.0, false);
        assert_eq!(with, without);
        assert!((with - 0.4).abs() < 0.05, "refined to {with}");
    }

    #[test]
    fn a_pessimistic_decision_is_refined_up() {
        let e = run(0.6, 0.45, 0.25, 1.0, 5.0);
        assert!((e - 0.6).abs() < 0.05, "refined to {e}");
    }

    #[test]
    fn a_right_decision_is_left_alone() {
        let e = run(0.5, 0.5, 0.25, 2.0, 5.0);
        assert_eq!(e, 0.5);
    }

    #[test]
    fn nothing_is_refined_before_the_reading_has_fallen_half_way() {
        // 0.2 s after the onset the lag has shown 47 % of the drop: no sample counts yet.
        let e = run(0.3, 0.6, 0.1, 0.2, 5.0);
        assert_eq!(e, 0.6);
    }

    #[test]
    fn an_idled_motor_s_readings_are_not_used() {
        // 0.5 A of healthy drag current: a sample tells the share to 0.6, no better.
        let e = run(0.3, 0.6, 0.25, 2.0, 0.5);
        assert_eq!(e, 0.6);
    }

    #[test]
    fn a_motor_not_declared_is_not_refined() {
        let mut f = Refiner::new(LAG);
        let r = CurrentReading {
            residual_a: Some((-3.0, 0.3)),
            sample_s: 1.0,
            model_drag_a: 5.0,
            effectiveness: 1.0,
        };
        assert_eq!(f.step(0, DT, &r), None);
        assert!(!f.active(0));
    }
}
