//! The fused detector (`--fdi fused`, the default): every signal the HAL gives, each against
//! the **nominal** model (the airframe the controller has), never against the plant; several
//! faults at once.
//!
//! Three stages, each readable and tested alone:
//! 1. [`residual`]: per motor, the measured speed and current against the nominal motor model
//!    ([`model`]) driven by the commands; for the body, the thrust (accelerometers) and torques
//!    (a momentum observer on the gyro) against the wrench the modelled motor forces give.
//! 2. [`isolation`]: a bank of hypotheses - sets of up to four motors, each losing a share of
//!    its force since an onset - scored against the body residual by a generalized likelihood
//!    ratio (Willsky and Jones 1976), the candidates coming from the motors' own telemetry and
//!    from the motors that best explain the residual.
//! 3. [`decision`]: thrust loss (complete or partial, with its class) where the body and the
//!    telemetry agree, or where the body alone is clear; a sensor fault where a reading says
//!    failing and the body says the thrust is there; lost telemetry.
//!
//! After a thrust-loss decision the expected wrench no longer holds the motor: the residual
//! restarts (its bias kept) and a new alarm opens at once, so a loss that came with it, or
//! right after it, is measured from there.
//!
//! Allocation-free per step: fixed-size arrays and `nalgebra` fixed-size types only (the
//! returned `Vec` holds the step's decisions and allocates only when there is one).

pub mod decision;
mod forces;
pub mod isolation;
pub mod model;
mod observe;
pub mod refine;
pub mod residual;
pub mod sets;

use octoftc_hal::{Airframe, Level, MOTORS};

use super::{
    record, Detection, DetectionKind, Evidence, FaultClass, FdiConfig, FdiInput, FdiStatus,
};
use crate::allocation::effectiveness_matrix;
use decision::{Decision, DecisionSettings, MotorInputs, Verdict};
use isolation::{Bank, Isolation, IsolationSettings, MotorRows, Signatures};
use model::{MotorModels, LAGS};
use refine::{CurrentReading, Refiner};
use residual::{
    BodyObserver, BodyResidual, BodyScales, MotorResidual, Telemetry, TelemetryScales, Wrench,
};
use sets::SetFit;

pub use forces::pair_thrust;

/// Noise standard deviations by which a current band's floor must clear 0 for the reading to be
/// unclipped (3: a reading clipped by its noise alone about once in 700 samples).
const UNCLIPPED_SIGMAS: f64 = 3.0;

/// Whether motor residual `r`'s current sample may refine a declared partial loss (the caller
/// checks that its channel is trusted): a fresh new sample the model judges. The ESC's current
/// is unsigned, so a reading is clipped at 0 where the lagged current it reports may reach 0:
/// a sample taken while the model regenerated counts only where the band it should lie in
/// clears 0 by [`UNCLIPPED_SIGMAS`] of the noise `noise_a`. (A rotor whose command chatters
/// brakes for a few ms again and again without its lagged current coming near 0.)
fn refinement_sample(r: &MotorResidual, noise_a: f64) -> bool {
    let unclipped = r.current_lo >= UNCLIPPED_SIGMAS * noise_a;
    r.fresh && r.new_sample && r.current_known && (!r.regenerating || unclipped)
}

/// Fused FDI: current, speed and the body's motion against the nominal model.
#[derive(Debug, Clone)]
pub struct FusedFdi {
    config: FdiConfig,
    airframe: Airframe,
    /// Columns of the effectiveness matrix (thrust, roll, pitch, yaw per N of motor force, a
    /// healthy pair's coaxial efficiency included), and the same per N of free-air force.
    columns: [Wrench; MOTORS],
    arms: [Wrench; MOTORS],
    models: MotorModels,
    telemetry: Telemetry,
    body: BodyObserver,
    bank: Bank,
    decision: Decision,
    /// Declared partial losses refined from their motors' currents.
    refiner: Refiner,
    /// Each rotor's coaxial efficiency by its level (`fdi.coaxial_lower_ratio`): what a
    /// partial loss's share is read with.
    level_alpha: [f64; MOTORS],
    /// When the vehicle last got airborne, s.
    airborne_since_s: Option<f64>,
    /// Until then only thrust losses the telemetry corroborates are declared.
    settle_until_s: f64,
    /// Each motor's running evidence that the best set needs it rather than its coaxial
    /// partner: a CUSUM of its margin over the sets without it.
    pair_evidence: [f64; MOTORS],
    /// Each motor's last fresh speed sample (time s, speed rad/s) and the rotor's measured
    /// acceleration between its last two, rad/s^2.
    last_speed: [(f64, f64); MOTORS],
    measured_accel: [f64; MOTORS],
    /// The last step's residuals and isolation (diagnostics). The residuals are out of the
    /// struct while a step fills them in place: a kB-sized buffer kept, not rebuilt and
    /// copied in every step.
    residuals: Option<Box<Residuals>>,
    last_body: BodyResidual,
    /// The last step's isolation and what it was scored with, out of the struct within a
    /// step as the residuals are.
    scored: Option<Box<Scored>>,
    /// Largest share any healthy judged motor was fitted outside an alarm's decisions: the
    /// margin a fault-free flight leaves.
    peak_share: f64,
    status: FdiStatus,
    detections: Vec<Detection>,
}

impl FusedFdi {
    pub fn new(airframe: &Airframe, config: FdiConfig) -> Self {
        let b = effectiveness_matrix(airframe);
        let columns: [Wrench; MOTORS] =
            std::array::from_fn(|i| Wrench::new(b[(0, i)], b[(1, i)], b[(2, i)], b[(3, i)]));
        let arms = columns.map(|c| c / airframe.coaxial_efficiency);
        let c = &config;
        let models = MotorModels::new(
            airframe,
            c.slow_motor_time_constant_s,
            c.torque_limit_margin,
            c.current_sensor_time_constant_s,
            c.current_lag_margin,
        );
        let telemetry = Telemetry::new(TelemetryScales {
            timeout_s: c.telemetry_timeout_s,
            speed_noise_rad_s: c.speed_noise_rad_s,
            speed_share: c.speed_model_share,
            current_noise_a: c.current_noise_a,
            current_share: c.current_model_share,
            min_expected_current_a: c.min_expected_current_a,
            regeneration_hold_s: c.regeneration_hold_s,
            current_lag_s: c.current_sensor_time_constant_s,
            gain_time_constant_s: c.current_gain_time_constant_s,
            unloaded_cusum: c.unloaded_cusum,
            speed_doubt_samples: c.speed_doubt_samples,
        });
        let body = BodyObserver::new(
            BodyScales {
                bandwidth_rad_s: c.torque_observer_bandwidth_rad_s,
                filter_time_constant_s: c.torque_filter_time_constant_s,
                bias_time_constant_s: c.torque_bias_time_constant_s,
                sigma: [
                    c.thrust_scale_n,
                    c.torque_scale_roll_pitch_nm,
                    c.torque_scale_roll_pitch_nm,
                    c.torque_scale_yaw_nm,
                ],
                reaction_share: c.reaction_share,
            },
            airframe.inertia_kg_m2,
            airframe.mass_kg,
        );
        let bank = Bank::new(
            IsolationSettings {
                bandwidth_rad_s: c.torque_observer_bandwidth_rad_s,
                filter_time_constant_s: c.torque_filter_time_constant_s,
                current_lag_s: c.current_sensor_time_constant_s,
                current_lag_margin: c.current_lag_margin,
                alarm_chi2: c.alarm_chi2,
                onset_lead_s: c.onset_lead_s,
                quiet_s: c.alarm_quiet_s,
                penalty: c.set_penalty,
                max_alarm_s: c.alarm_max_s,
            },
            std::array::from_fn(|i| airframe.pair_of(i)),
        );
        let decision = Decision::new(DecisionSettings::from_config(c));
        let refiner = Refiner::new(c.current_sensor_time_constant_s);
        let [upper, lower] =
            forces::level_efficiencies(airframe.coaxial_efficiency, c.coaxial_lower_ratio);
        let level_alpha = std::array::from_fn(|i| match airframe.motors[i].level {
            Level::Top => upper,
            Level::Bottom => lower,
        });
        Self {
            refiner,
            level_alpha,
            columns,
            arms,
            models,
            telemetry,
            body,
            bank,
            decision,
            airborne_since_s: None,
            settle_until_s: f64::NEG_INFINITY,
            pair_evidence: [0.0; MOTORS],
            last_speed: [(f64::NAN, f64::NAN); MOTORS],
            measured_accel: [0.0; MOTORS],
            residuals: Some(Box::default()),
            last_body: BodyResidual::default(),
            scored: Some(Box::default()),
            peak_share: 0.0,
            status: FdiStatus::default(),
            detections: Vec::new(),
            config,
            airframe: airframe.clone(),
        }
    }

    pub fn status(&self) -> &FdiStatus {
        &self.status
    }

    pub fn detections(&self) -> &[Detection] {
        &self.detections
    }

    /// Largest share any healthy judged motor alone was fitted to, outside the warm-up (0
    /// before): the margin a fault-free flight leaves to the thresholds.
    pub fn peak_missing_share(&self) -> f64 {
        self.peak_share
    }

    /// The last step's body residual (thrust N, roll, pitch, yaw N m) and its uncertainty.
    pub fn body_residual(&self) -> &BodyResidual {
        &self.last_body
    }

    /// The last step's telemetry residuals.
    pub fn motor_residuals(&self) -> &[MotorResidual; MOTORS] {
        let res = self.residuals.as_ref();
        &res.expect("the residuals are out only within a step").motor
    }

    /// The last step's isolation.
    pub fn isolation(&self) -> &Isolation {
        &self.scored.as_ref().expect("out only within a step").iso
    }

    /// Which of the decision stage's conditions held for each motor in the last step
    /// ([`decision::flags`]).
    pub fn decision_flags(&self) -> [u32; MOTORS] {
        self.decision.motors.map(|m| m.flags)
    }

    /// Motor `i`'s learnt current gain.
    fn telemetry_gain(&self, i: usize) -> f64 {
        self.telemetry.gains()[i]
    }

    /// The torque part of the body residual, N m, body frame.
    pub fn torque_residual_nm(&self) -> [f64; 3] {
        let e = self.last_body.e;
        [e[1], e[2], e[3]]
    }

    /// One control step; returns the decisions taken in it.
    pub fn update(&mut self, input: &FdiInput) -> Vec<Detection> {
        // 1. The nominal motors under the commands sent.
        let stepped = self.advance_models(input);
        // The step's residuals are filled in place (a few kB: each move is a copy), every
        // part of them written anew.
        let mut res = self.residuals.take().unwrap_or_default();
        self.telemetry_residuals(input, &mut res.motor);
        // Forces and signatures.
        let expected = self.forces(&res.motor, &mut res.forces, &mut res.sig);
        let warming = self.track_airborne(input);
        res.body = self.observe_body(input, &res.motor, &res.forces, &expected, &res.sig, stepped);
        // 2. Isolation.
        let mut scored = self.scored.take().unwrap_or_default();
        self.isolate(input, &res, &mut scored);
        self.learn_body_bias(input, &res.body, &scored.iso, warming);
        self.track_peak_share(input.t, &scored.iso, warming);
        // 3. Decision.
        let mut verdicts = self.decide(input, &res, &scored, warming);
        self.read_partial_shares(&mut verdicts, &res.forces);
        // 4. Publication of the health, and the declared partial losses refined.
        let mut out = self.publish(input.t, &verdicts, &res, &scored.iso);
        self.refine(input, &res.motor, &mut out);
        self.residuals = Some(res);
        self.scored = Some(scored);
        out
    }

    /// Each declared partial loss's effectiveness refined from its motor's current
    /// ([`refine`]); a refined value is published as a new partial decision.
    fn refine(
        &mut self,
        input: &FdiInput,
        motor: &[MotorResidual; MOTORS],
        out: &mut Vec<Detection>,
    ) {
        let first = out.len();
        for i in 0..MOTORS {
            if !self.refiner.active(i) || self.status.failed[i] {
                continue;
            }
            let r = &motor[i];
            let usable = self.decision.motors[i].current_trusted
                && refinement_sample(r, self.config.current_noise_a);
            let reading = CurrentReading {
                residual_a: usable.then_some((r.current_residual_a, r.current_residual_std_a)),
                sample_s: r.sample_s,
                model_drag_a: self.telemetry_gain(i) * self.models.motors[i].drag_current_a(),
                effectiveness: self.status.effectiveness[i],
            };
            let Some(e) = self.refiner.step(i, input.dt, &reading) else {
                continue;
            };
            self.status.effectiveness[i] = e;
            self.status.estimate[i] = e;
            let b = &self.last_body;
            out.push(Detection {
                motor: i + 1,
                time_s: input.t,
                kind: DetectionKind::Partial,
                class: FaultClass::Partial,
                effectiveness: e,
                evidence: Evidence {
                    current_low: r.z_current_low > self.config.corroborated_z,
                    current_ratio: finite_or_zero(r.current_ratio),
                    torque_missing_ratio: 1.0 - e,
                    torque_residual_nm: [b.e[1], b.e[2], b.e[3]],
                    thrust_residual_n: finite_or_zero(b.e[0]),
                    ..Evidence::default()
                },
            });
        }
        let refined = out[first..].to_vec();
        record(&mut self.status, &mut self.detections, &refined);
    }

    /// Advances the nominal motor models under the commands sent; returns the loop steps
    /// they advanced by (more than one: the loop skipped steps).
    fn advance_models(&mut self, input: &FdiInput) -> usize {
        let t = input.t;
        let stepped = self.models.advance(
            t,
            input.dt,
            &input.command.speed_rad_s,
            &self.status.effectiveness,
        );
        if stepped > 1 {
            // The loop skipped steps (a stall on real devices): the body observer starts afresh
            // and warms up as it does leaving the ground; meanwhile only thrust losses the
            // telemetry corroborates are declared.
            self.settle_until_s = self.settle_until_s.max(t + self.config.torque_warmup_s);
        }
        stepped
    }

    /// Each motor's telemetry against its model (its current gain learnt only while the bank
    /// is quiet and the motor airborne and whole).
    fn telemetry_residuals(&mut self, input: &FdiInput, out: &mut [MotorResidual; MOTORS]) {
        let trusted: [(bool, bool); MOTORS] = std::array::from_fn(|i| {
            (
                self.decision.motors[i].current_trusted,
                self.decision.motors[i].rpm_trusted,
            )
        });
        let quiet = !self.bank.alarmed();
        let learn: [bool; MOTORS] = std::array::from_fn(|i| {
            input.airborne && quiet && !self.status.failed[i] && self.status.effectiveness[i] >= 1.0
        });
        let (t, dt, esc) = (input.t, input.dt, input.esc);
        self.telemetry
            .update(t, dt, esc, &self.models, &trusted, &learn, out);
    }

    /// Keeps when the vehicle got airborne; returns whether the body observer is still
    /// warming up after it.
    fn track_airborne(&mut self, input: &FdiInput) -> bool {
        let t = input.t;
        if !input.airborne {
            self.airborne_since_s = None;
        } else if self.airborne_since_s.is_none() {
            self.airborne_since_s = Some(t);
        }
        self.airborne_since_s
            .is_none_or(|s| t - s < self.config.torque_warmup_s)
    }

    /// Stage 2: the bank of hypotheses scored against the body residual (reset on the
    /// ground), into `scored`; an alarm that opens restarts the telemetry's load tests.
    fn isolate(&mut self, input: &FdiInput, res: &Residuals, scored: &mut Scored) {
        let body = &res.body;
        let judged = self.judged_motors(input, &res.forces);
        let (suspect_list, n_suspects) = self.ranked_suspects(&res.motor);
        let (corroborating, n_corroborating) =
            self.corroborating_motors(&res.motor, &suspect_list[..n_suspects]);
        // Written where the decision reads them, not moved in after the isolation.
        scored.rows = self.motor_rows(&res.motor);
        let was_alarmed = self.bank.alarmed();
        scored.iso = if input.airborne {
            self.bank.update(
                input.t,
                input.dt,
                &body.e,
                &body.sigma,
                if body.advanced { body.h } else { 0.0 },
                &res.sig,
                &scored.rows,
                &judged,
                &suspect_list[..n_suspects],
                &corroborating[..n_corroborating],
                &self.status.failed,
            )
        } else {
            self.bank.reset();
            Isolation::default()
        };
        if scored.iso.alarm && !was_alarmed {
            self.telemetry.restart_load_tests();
        }
        scored.judged = judged;
    }

    /// The motors the body may blame: airborne, healthy, asked for enough force.
    fn judged_motors(&self, input: &FdiInput, forces: &[[f64; MOTORS]; LAGS]) -> [bool; MOTORS] {
        let mean_force: [f64; MOTORS] =
            std::array::from_fn(|i| 0.5 * (forces[0][i] + forces[1][i]));
        std::array::from_fn(|i| {
            input.airborne
                && !self.status.failed[i]
                && mean_force[i] >= self.config.min_judged_force_n
        })
    }

    /// The healthy motors, suspects aside, whose current lies below its band by
    /// `fdi.partial_corroboration_z`, and their number: what corroborates a loss the body has
    /// found. A damaged propeller's current falls by its share of the drag current only, and
    /// through the sensor's lag; in a set of one level, whose members the body cannot tell
    /// apart, the motor with the smallest share would otherwise join the bank only once its
    /// reading passes `fdi.suspect_z`, after its set's deficit was put on the others.
    fn corroborating_motors(
        &self,
        motor: &[MotorResidual; MOTORS],
        suspects: &[usize],
    ) -> ([usize; MOTORS], usize) {
        let mut out = [0; MOTORS];
        let mut n = 0;
        for (i, r) in motor.iter().enumerate() {
            if !self.status.failed[i]
                && r.fresh
                && r.current_known
                && r.z_current_low >= self.config.partial_corroboration_z
                && !suspects.contains(&i)
            {
                out[n] = i;
                n += 1;
            }
        }
        (out, n)
    }

    /// The healthy motors whose telemetry says failing, most suspect first, and their number.
    fn ranked_suspects(&self, motor: &[MotorResidual; MOTORS]) -> ([usize; MOTORS], usize) {
        let mut suspects: [(f64, usize); MOTORS] = [(f64::NEG_INFINITY, 0); MOTORS];
        let mut n_suspects = 0;
        for i in 0..MOTORS {
            if !self.status.failed[i] && decision::suspect(&motor[i], &self.decision.s) {
                suspects[n_suspects] = (decision::suspicion(&motor[i]), i);
                n_suspects += 1;
            }
        }
        suspects[..n_suspects].sort_by(|a, b| b.0.total_cmp(&a.0));
        (std::array::from_fn(|k| suspects[k].1), n_suspects)
    }

    /// What the isolation reads of each motor's telemetry.
    fn motor_rows(&self, motor: &[MotorResidual; MOTORS]) -> [MotorRows; MOTORS] {
        let suspect_z = self.config.suspect_z;
        std::array::from_fn(|i| {
            let r = &motor[i];
            MotorRows {
                rotor_class: decision::rotor_slows(r, suspect_z),
                unloaded: r.fresh && r.speed_known && r.unloaded,
                speed_share: if r.speed_known {
                    r.speed_share
                } else {
                    f64::NAN
                },
                speed_share_std: r.speed_share_std,
                current_residual_a: if r.current_known {
                    r.current_residual_a
                } else {
                    f64::NAN
                },
                current_std_a: r.current_residual_std_a,
                sample_s: r.sample_s,
                drag_current_a: self.telemetry_gain(i) * self.models.motors[i].drag_current_a(),
            }
        })
    }

    /// The body observer learns its bias while airborne and quiet (faster while warming up).
    fn learn_body_bias(
        &mut self,
        input: &FdiInput,
        body: &BodyResidual,
        iso: &Isolation,
        warming: bool,
    ) {
        let cfg = &self.config;
        if input.airborne && (warming || !iso.alarm) && body.advanced {
            let tau = if warming {
                0.1 * cfg.torque_bias_time_constant_s
            } else {
                cfg.torque_bias_time_constant_s
            };
            self.body.learn_bias(body.h, tau);
        }
    }

    /// Keeps the largest share any motor alone was fitted outside the warm-up and settling.
    fn track_peak_share(&mut self, t: f64, iso: &Isolation, warming: bool) {
        if !warming {
            for i in 0..MOTORS {
                let (s, _) = iso.single[i];
                if s.is_finite() && s > self.peak_share && t >= self.settle_until_s {
                    self.peak_share = s;
                }
            }
        }
    }

    /// Stage 3: the decision's rules on the step's residuals and isolation; the verdicts.
    fn decide(
        &mut self,
        input: &FdiInput,
        res: &Residuals,
        scored: &Scored,
        warming: bool,
    ) -> Vec<Verdict> {
        let (t, dt) = (input.t, input.dt);
        let (motor, body, iso) = (&res.motor, &res.body, &scored.iso);
        let (rows, judged) = (&scored.rows, &scored.judged);
        let inputs: [MotorInputs; MOTORS] = std::array::from_fn(|i| MotorInputs {
            residual: &motor[i],
            failed: self.status.failed[i],
            judged: judged[i],
            effectiveness: self.status.effectiveness[i],
        });
        // On the body alone only once every motor's telemetry has had its say since the alarm
        // opened (a sample taken after it): a seized or braking rotor puts a reaction on the
        // body the model has not, and only its own telemetry shows which one it is.
        let caught_up = (0..MOTORS)
            .all(|i| self.status.failed[i] || !motor[i].fresh || motor[i].sample_s >= iso.opened_s);
        let body_allowed = !warming && t >= self.settle_until_s && caught_up;
        self.accumulate_pair_evidence(dt, iso);
        let cfg = &self.config;
        let pair_evidence = self.pair_evidence;
        let pair_margin = cfg.pair_margin;
        let bank = &self.bank;
        let failed = self.status.failed;
        // Motor i, and not its coaxial partner, lost the thrust: the best set beats every
        // scored set without i (its partner in its place among them) by the margin; or i's own
        // telemetry says so and the partner's says nothing.
        let s = self.decision.s;
        let pair_ok = |i: usize| -> bool {
            let j = self.airframe.pair_of(i);
            if decision::telemetry_says_lost(&motor[i], &s)
                && !decision::telemetry_says_lost(&motor[j], &s)
                && !decision::suspect(&motor[j], &s)
            {
                return true;
            }
            let mut without = iso.best_without[i];
            if !failed[j] && judged[j] && !iso.best.set.contains(j) && !iso.candidates.contains(j) {
                let swapped =
                    bank.fit_swapped(&iso.best.set, i, j, &body.e, &body.sigma, rows, &failed);
                without = without.max(swapped.score);
            }
            iso.best.score - without >= pair_margin || pair_evidence[i] >= cfg.pair_cusum
        };
        // The decision reads the body-only fit for members of the best set, which an alarm
        // alone has: without one it is not computed.
        let body_fit = if iso.alarm {
            bank.fit_body(&iso.best.set, &iso.residual, &body.sigma, &failed)
        } else {
            SetFit::default()
        };
        let mut verdicts: Vec<Verdict> = Vec::new();
        self.decision.update(
            dt,
            &inputs,
            iso,
            &body_fit,
            body_allowed,
            &pair_ok,
            &mut verdicts,
        );
        verdicts
    }

    /// Each motor's evidence that the best set needs it rather than its partner.
    fn accumulate_pair_evidence(&mut self, dt: f64, iso: &Isolation) {
        let cfg = &self.config;
        // A margin that one step's noise could give is no isolation; the same margin held
        // over steps is (the residual's filters make the steps' margins correlated, hence the
        // drift each step must beat).
        for i in 0..MOTORS {
            let margin = if iso.alarm && iso.best.set.contains(i) {
                iso.best.score - iso.best_without[i]
            } else {
                0.0
            };
            let steps = dt / 0.004;
            self.pair_evidence[i] =
                (self.pair_evidence[i] + (margin - cfg.pair_drift) * steps).max(0.0);
            if !iso.alarm {
                self.pair_evidence[i] = 0.0;
            }
        }
    }

    /// Each partial verdict's share read with its rotors' own coaxial efficiencies
    /// ([`forces::share_by_level`]): the fit's signatures are the symmetric model's, linear in
    /// the share, which a damaged rotor of a pair whose lower rotor loses more is not.
    fn read_partial_shares(&self, verdicts: &mut [Verdict], forces: &[[f64; MOTORS]; LAGS]) {
        let mean = |k: usize| 0.5 * (forces[0][k] + forces[1][k]);
        for v in verdicts
            .iter_mut()
            .filter(|v| v.kind == DetectionKind::Partial)
        {
            let (i, j) = (v.motor, self.airframe.pair_of(v.motor));
            let share = forces::share_by_level(
                v.share,
                self.airframe.coaxial_efficiency,
                self.level_alpha[i],
                self.level_alpha[j],
                mean(i),
                mean(j),
            );
            // What is left of the effectiveness the motor had, as the decision declares it.
            v.effectiveness = (self.status.effectiveness[i] * (1.0 - share)).clamp(0.0, 1.0);
            v.share = share;
        }
    }

    /// Publication of the health: the verdicts written into the status, and the step's
    /// residuals and isolation kept for diagnostics.
    fn publish(
        &mut self,
        t: f64,
        verdicts: &[Verdict],
        res: &Residuals,
        iso: &Isolation,
    ) -> Vec<Detection> {
        let out = self.apply(t, verdicts, &res.motor, &res.body, iso);
        self.last_body = res.body;
        out
    }

    /// Writes the verdicts into the status; a thrust loss restarts the residual.
    fn apply(
        &mut self,
        t: f64,
        verdicts: &[Verdict],
        motor: &[MotorResidual; MOTORS],
        body: &BodyResidual,
        iso: &Isolation,
    ) -> Vec<Detection> {
        let mut out = Vec::new();
        let mut thrust_loss = false;
        for v in verdicts {
            let i = v.motor;
            let r = &motor[i];
            let evidence = Evidence {
                current_low: r.current_known && r.z_current_low > self.config.corroborated_z,
                speed_off: r.speed_known
                    && (r.z_slow > self.config.corroborated_z
                        || r.z_fast > self.config.corroborated_z),
                torque_missing: v.share.is_finite()
                    && v.share > 0.0
                    && matches!(v.kind, DetectionKind::Failed | DetectionKind::Partial),
                current_ratio: finite_or_zero(r.current_ratio),
                speed_ratio: if r.speed_known && r.model_lo > 0.0 {
                    r.speed_rad_s / (0.5 * (r.model_lo + r.model_hi))
                } else {
                    0.0
                },
                torque_missing_ratio: finite_or_zero(if v.share.is_finite() {
                    v.share
                } else {
                    iso.single[i].0
                }),
                telemetry_stale: !r.fresh,
                torque_residual_nm: [body.e[1], body.e[2], body.e[3]],
                thrust_residual_n: finite_or_zero(body.e[0]),
            };
            match v.kind {
                DetectionKind::Failed => {
                    self.refiner.stop(i);
                    self.status.failed[i] = true;
                    self.status.effectiveness[i] = 0.0;
                    self.status.estimate[i] = 0.0;
                    self.decision.motors[i].failed_class = v.class;
                    self.decision.motors[i].failed_at_s = t;
                    thrust_loss = true;
                }
                DetectionKind::Partial => {
                    // An untrusted reading (a current sensor fault) says nothing of the drop.
                    let trusted = r.current_known && self.decision.motors[i].current_trusted;
                    let residual = trusted.then_some(r.current_residual_a);
                    let drop = self.bank.current_drop(i);
                    self.refiner
                        .declared(i, 1.0 - v.effectiveness, drop, residual);
                    self.status.effectiveness[i] = v.effectiveness;
                    self.status.estimate[i] = v.effectiveness;
                    thrust_loss = true;
                }
                _ => {}
            }
            out.push(Detection {
                motor: i + 1,
                time_s: t,
                kind: v.kind,
                class: v.class,
                effectiveness: v.effectiveness,
                evidence,
            });
        }
        if thrust_loss {
            // The residual goes on: what the declared motors left in it is kept as explained
            // (and decays), the other motors' evidence since the onset stays.
            self.settle_until_s = t + self.config.settle_after_decision_s;
            for v in verdicts {
                if matches!(v.kind, DetectionKind::Failed | DetectionKind::Partial) {
                    let partner = self.airframe.pair_of(v.motor);
                    let partner_too = verdicts
                        .iter()
                        .any(|w| w.motor == partner && matches!(w.kind, DetectionKind::Failed));
                    let share = if v.share.is_finite() { v.share } else { 1.0 };
                    self.bank
                        .freeze(v.motor, share.clamp(0.0, 1.0), partner_too);
                    self.decision.restart_counts_of(v.motor);
                    self.pair_evidence[v.motor] = 0.0;
                }
            }
        }
        record(&mut self.status, &mut self.detections, &out);
        out
    }
}

/// One step's residuals, handed from stage 1 to the isolation and the decision.
#[derive(Debug, Clone, Default)]
struct Residuals {
    motor: [MotorResidual; MOTORS],
    body: BodyResidual,
    /// Each motor's modelled force under each lag hypothesis, N.
    forces: [[f64; MOTORS]; LAGS],
    sig: Signatures,
}

/// The isolation of one step and what it was scored with that the decision reads again.
#[derive(Debug, Clone, Default)]
struct Scored {
    iso: Isolation,
    rows: [MotorRows; MOTORS],
    judged: [bool; MOTORS],
}

/// `sqrt(a^2 + b^2)`, the root sum of squares of two standard deviations; infinite when
/// either is (an unmeasured axis). libm's `hypot` guards against overflow these magnitudes
/// never reach, at several times the cost, and the detector takes it thousands of times a
/// step.
#[inline]
pub(crate) fn rss(a: f64, b: f64) -> f64 {
    if a.is_infinite() || b.is_infinite() {
        f64::INFINITY
    } else {
        (a * a + b * b).sqrt()
    }
}

fn finite_or_zero(v: f64) -> f64 {
    if v.is_finite() {
        v
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fresh judged sample whose model band is `[lo, lo + 0.5]` A.
    fn sample(lo: f64, regenerating: bool) -> MotorResidual {
        MotorResidual {
            fresh: true,
            new_sample: true,
            current_known: true,
            current_lo: lo,
            current_hi: lo + 0.5,
            regenerating,
            ..MotorResidual::default()
        }
    }

    #[test]
    fn a_chattering_rotor_s_reading_well_above_zero_refines_its_loss() {
        // The model brakes for a step, but the lagged current it should read is 2 A: 20
        // times the 0.1 A noise above the clip.
        assert!(refinement_sample(&sample(2.0, true), 0.1));
        assert!(refinement_sample(&sample(2.0, false), 0.1));
    }

    #[test]
    fn a_reading_that_may_be_clipped_at_zero_does_not_refine() {
        // 0.2 A above 0 while regenerating: two noise deviations, the clip may bind.
        assert!(!refinement_sample(&sample(0.2, true), 0.1));
        // Not regenerating, the sample counts (the band's floor says it is not clipped).
        assert!(refinement_sample(&sample(0.2, false), 0.1));
    }

    #[test]
    fn a_stale_or_repeated_sample_does_not_refine() {
        let stale = MotorResidual {
            fresh: false,
            ..sample(2.0, false)
        };
        let repeated = MotorResidual {
            new_sample: false,
            ..sample(2.0, false)
        };
        assert!(!refinement_sample(&stale, 0.1));
        assert!(!refinement_sample(&repeated, 0.1));
    }
}
