//! The FDI's parameters (`[fdi]` of the configuration) and their validation.

use serde::{Deserialize, Serialize};

/// FDI parameters (`[fdi]` of the configuration; the first three keys are the paper's).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FdiConfig {
    /// A drop of measured current below `(1 - ratio)` of expected means a complete failure.
    /// Paper: 0.8 (an 80 % drop).
    pub current_drop_ratio: f64,
    /// Paper mode: decision delay after the injection, s. Paper: 0.5.
    pub detection_delay_s: f64,
    /// Time the paper's measured current took to reach zero after a stop, s (Fig. 3): 1.0.
    /// Informative; the sensor model below is what the detector uses.
    pub current_settle_s: f64,
    /// How long the drop must last before a complete failure is declared, s. 0.02 s: the
    /// current sensor's lag (0.31 s) already puts the 80 % crossing at 0.5 s after a stop,
    /// so the decision lands at about the paper's 0.5 s; 0.02 s (two telemetry samples) keeps
    /// a single noise sample from deciding, and noise (1 % of the current) is far from an 80 %
    /// drop anyway.
    pub confirmation_time_s: f64,
    /// Time constant of the measured current's response, s: the model of the current sensor
    /// (0.31 s reproduces Fig. 3: down 80 % at 0.5 s, ~4 % at 1 s).
    pub current_sensor_time_constant_s: f64,
    /// Below this expected current a motor is not judged (idle, or commanded off), A.
    pub min_expected_current_a: f64,
    /// Estimated effectiveness below which a partial fault is declared.
    pub partial_threshold: f64,
    /// How long the estimate must stay below the partial threshold, s.
    pub partial_confirmation_s: f64,
    /// Time constant of the effectiveness estimate's low-pass, s.
    pub estimate_time_constant_s: f64,
    /// A rotor turning at this fraction of its commanded (modelled) speed or more is running as
    /// commanded: a vanished current is then a current-sensor fault, not a motor failure. An
    /// unpowered rotor freewheels down, so half a second after a failure it is well below.
    pub running_speed_ratio: f64,
    /// Fused detector: ESC telemetry older than this is not evidence, and a motor whose samples
    /// stay older is reported `telemetry_lost`, s. Default 0.1: ten periods of the 100 Hz
    /// telemetry (DShot/BLHeli telemetry is 50-1000 Hz), so one or two lost frames do not count.
    pub telemetry_timeout_s: f64,
    /// Fused detector: the slowest motor time constant the model allows for, s (its "slow"
    /// hypothesis; the "fast" one is the airframe's nominal time constant). Default 0.06:
    /// twice the nominal 30 ms, the mismatch the issue measured on the realistic plant.
    pub slow_motor_time_constant_s: f64,
    /// Fused detector: relative uncertainty of the torque the ESC's current limit allows (the
    /// fast hypothesis `1 + m` times the nominal, the slow one `1 - m`). Default 0.3: the motor
    /// torque constant (a few per cent between samples) and the rotor inertia (its nominal
    /// figure is itself an estimate, +-20 %) together.
    pub torque_limit_margin: f64,
    /// Fused detector: relative uncertainty of the current sensor's time constant
    /// (`current_sensor_time_constant_s`, the paper's one sensor). Default 0.3: ESC boards
    /// and firmwares filter their current readings differently and say nothing of it.
    pub current_lag_margin: f64,
    /// Fused detector: noise of a speed reading, rad/s. Default 3: eRPM telemetry's ~2 rad/s
    /// and its 100-eRPM quantum (1.5 rad/s with 7 pole pairs) together.
    pub speed_noise_rad_s: f64,
    /// Fused detector: share of the modelled speed a healthy motor's speed loop may miss it by
    /// outside the two hypotheses. Default 0.03.
    pub speed_model_share: f64,
    /// Fused detector: noise of a current reading after the learnt gain, A. Default 0.1:
    /// twice the ~0.05 A of a shunt amplifier with a 10-bit converter, for quantisation and
    /// the small offset the gain cannot take out.
    pub current_noise_a: f64,
    /// Fused detector: share of the expected current a healthy motor may miss it by once its
    /// gain is learnt (model error within the band). Default 0.06.
    pub current_model_share: f64,
    /// Fused detector: threshold of the CUSUM that tells a rotor turning as its bell alone would
    /// (its propeller lost: it follows its command within a few milliseconds) from one turning
    /// within the loaded band, in units of log-likelihood ratio. Default 12: three or four
    /// telemetry samples that fit the bell clearly better; a loaded rotor whose chattering
    /// command sends the bell's model across its speed now and then stays far below.
    pub unloaded_cusum: f64,
    /// Fused detector: time constant of each motor's learnt current gain (measured over
    /// expected, learnt while nothing is suspect), s. Default 3: slow beside any decision.
    pub current_gain_time_constant_s: f64,
    /// Fused detector: bandwidth K of the body-torque observer (a momentum observer: the
    /// residual is `K (I w - integral of the expected torque)`, a first-order filter of the
    /// torque the body misses, with no differentiation of the gyro), rad/s; the thrust
    /// residual goes through the same first-order filter. Default 25: a 40 ms time constant,
    /// about the motors' own lag (30 ms nominal, 60 ms in the realistic world).
    pub torque_observer_bandwidth_rad_s: f64,
    /// Fused detector: time constant of the second low-pass on the body residual, s.
    /// Default 0.02: cuts the observer's white-noise feedthrough by ~3 at 250 Hz while adding
    /// 20 ms to the decision.
    pub torque_filter_time_constant_s: f64,
    /// Fused detector: time constant of the slow estimate of the body residual's bias (centre
    /// of gravity offset, mass, coaxial losses, motor spread, all of which the controller's
    /// integrators carry anyway), s; learnt only while no alarm is open, ten times faster in
    /// the warm-up after take-off. Default 2.
    pub torque_bias_time_constant_s: f64,
    /// Fused detector: standard deviation of the roll/pitch torque residual in fault-free
    /// flight (noise, inertia and lag mismatch), N m. Default 0.03 (10 % of one motor's hover
    /// roll torque).
    pub torque_scale_roll_pitch_nm: f64,
    /// Fused detector: the same for yaw, N m. Default 0.006 (10 % of one motor's hover drag
    /// torque, 0.054 N m): yaw is what tells the two motors of a coaxial pair apart.
    pub torque_scale_yaw_nm: f64,
    /// Fused detector: the same for the thrust residual (accelerometers), N. Default 0.2.
    pub thrust_scale_n: f64,
    /// Fused detector: share of the net reaction torque of the modelled rotors'
    /// accelerations (`sum s_i I_r w_i'`, through the residual's filters) that counts as the
    /// yaw residual's uncertainty. The reaction is real but its timing rests on the rotors'
    /// unknown lag and torque limit, so it is not in the expected yaw: a saturated controller
    /// whose commands jump between 0 and full speed puts the current limit's 0.5 N m on the
    /// body, ten times a drag torque. Default 0.5.
    pub reaction_share: f64,
    /// Fused detector: share of a lone rotor's force (its coaxial partner declared) that is
    /// uncertain in the body residual: clean air gives it `1 / alpha` more in the model, but
    /// while the partner still spins down it gives less, and a lower rotor (in its partner's
    /// wake, it lost most) gains more than an upper one. Default 0.1: a lower rotor at 0.75 of
    /// the upper's efficiency gains 1.28 alone, an upper one 1.09, against the model's
    /// `1 / 0.85` = 1.18 (the upper/lower split of coaxial stands, Coleman 1997).
    pub lone_rotor_share: f64,
    /// Fused detector: the body residual's chi-square (four axes, each in units of its
    /// standard deviation) that opens an alarm, the onset of the isolation's hypotheses.
    /// Default 25.
    pub alarm_chi2: f64,
    /// Fused detector: how long before the alarm opens the onset of a loss is taken, s
    /// (the residual's filters take that long to cross the alarm). Default 0.008.
    pub onset_lead_s: f64,
    /// Fused detector: an alarm with nothing suspect closes after the residual has stayed
    /// under a quarter of `alarm_chi2` this long, s. Default 0.1.
    pub alarm_quiet_s: f64,
    /// Fused detector: an alarm with no suspect telemetry closes after this long whatever the
    /// residual, s (what no hypothesis turned into a decision by then is the airframe's, and
    /// the bias learns it). Default 0.3.
    pub alarm_max_s: f64,
    /// Fused detector: chi-square penalty per motor of a hypothesis set: a larger set wins
    /// only when each motor explains this much more of the residual. Default 9 (three
    /// standard deviations).
    pub set_penalty: f64,
    /// Fused detector: a motor's telemetry is suspect (a candidate of the isolation) this many
    /// standard deviations off the model. Default 4.
    pub suspect_z: f64,
    /// Fused detector: a motor's current corroborates a partial loss the body has placed on
    /// it (in the best set, told from its coaxial partner) this many standard deviations below
    /// its band. Default 2: the body has already rejected the healthy hypothesis, so the
    /// reading confirms rather than detects (two standard deviations, as the fits' lower
    /// bounds).
    pub partial_corroboration_z: f64,
    /// Fused detector: the telemetry corroborates a thrust loss (or says a sensor is wrong)
    /// this many standard deviations off the model. Default 6.
    pub corroborated_z: f64,
    /// Fused detector: share of a motor's force the body must miss (less two standard
    /// deviations of the fit) for a thrust loss its own telemetry corroborates. Default 0.3.
    pub loss_share_corroborated: f64,
    /// Fused detector: the same for a thrust loss on the body alone. Default 0.6.
    pub loss_share_body: f64,
    /// Fused detector: share (less two standard deviations) above which a share that settles
    /// below `complete_share` is a partial loss. Default 0.1.
    pub partial_min_share: f64,
    /// Fused detector: a share at least this is a complete loss; one that settles below it
    /// (and above the decision thresholds) is a partial loss. Default 0.85.
    pub complete_share: f64,
    /// Fused detector: for a thrust loss on the body alone, by how much (chi-square) the best
    /// set must beat the one with the motor's coaxial partner in its place (the two differ
    /// in yaw only). Default 25.
    pub pair_margin: f64,
    /// Fused detector: what each control step's margin of a set over the best set without a
    /// motor must beat for that motor's evidence against its coaxial partner to build up
    /// (chi-square per 4 ms step). Default 4.
    pub pair_drift: f64,
    /// Fused detector: the built-up evidence (chi-square, steps of 4 ms) at which a motor is
    /// told from its coaxial partner even though no single step's margin reaches
    /// `pair_margin`: a small margin held for long (a partial loss, whose yaw is a fraction of
    /// a drag torque and whose current falls slowly). Default 60.
    pub pair_cusum: f64,
    /// Fused detector: how long a thrust loss's conditions must hold, s. Default 0.012: three
    /// control steps at 250 Hz (a single noisy step does not decide).
    pub loss_confirmation_s: f64,
    /// Fused detector: how long a share below `complete_share` must stay within 0.1 of itself
    /// to be declared a partial loss, s. Default 0.05 (the estimate is refined from the
    /// current once the sensor has settled).
    pub partial_settle_s: f64,
    /// Fused detector: the same for a motor whose own speed says it still turns its propeller
    /// (`loaded`: a damaged propeller, not a lost one whose share is still rising to the
    /// whole), s. Default 0.012, as `loss_confirmation_s`.
    pub partial_settle_loaded_s: f64,
    /// Fused detector: the lower rotor's coaxial efficiency over the upper's that a partial
    /// loss's share is read with, the pair's mean kept at the airframe's
    /// `coaxial_efficiency`. Default 0.8: the middle of the 0.7-0.9 estimate the realistic
    /// world draws each flight's from (the lower rotor works in the upper's contracted wake:
    /// Coleman 1997, NASA TP-3675; Leishman, *Principles of Helicopter Aerodynamics*); 1 reads
    /// it with the paper's model (alpha on both rotors).
    pub coaxial_lower_ratio: f64,
    /// Fused detector: the body says a motor gives its thrust when its fitted share plus two
    /// standard deviations is below this. Default 0.25.
    pub body_ok_share: f64,
    /// Fused detector: how long a sensor must disagree while the body says the thrust is
    /// there before it is declared faulty, s. Default 0.3: not urgent (nothing is done about
    /// it), and longer than any thrust loss takes to show in the body.
    pub sensor_fault_confirmation_s: f64,
    /// Fused detector: fresh current readings in a row repeating the last one exactly that
    /// make it a flat line (a stuck sensor). Default 10: with 0.05 A of noise in 0.01 A
    /// steps a live reading repeats with probability ~0.06, ten in a row ~1e-12.
    pub current_flatline_samples: u32,
    /// Fused detector: the same for the speed reading. Default 20: a live eRPM reading (2
    /// rad/s of noise in 1.5 rad/s steps) repeats with probability ~0.2, twenty in a row
    /// ~1e-13.
    pub speed_flatline_samples: u32,
    /// Fused detector: fresh speed readings in a row repeating the last one exactly after which
    /// the reading is no speed evidence of a loss until it moves again (the flat line above
    /// still waits to call it a sensor fault). Default 4: a live reading repeats four times
    /// in a row with probability ~0.2^4 = 2e-3, a stuck one always, and a stuck reading above
    /// a rotor slowed by the controller looks like an unloaded (damaged) propeller.
    pub speed_doubt_samples: u32,
    /// Fused detector: a motor whose modelled force is below this is not judged by the body
    /// (a motor asked for almost nothing has almost nothing to lose, and the body cannot see
    /// it), N. Default 0.5.
    pub min_judged_force_n: f64,
    /// Fused detector: for this long after take-off the body residual's bias settles ten
    /// times faster and only thrust losses the telemetry corroborates are declared (leaving
    /// the ground, the integrators settle on the plant's offsets), s. Default 1.0.
    pub torque_warmup_s: f64,
    /// Fused detector: after a thrust-loss decision, how long only thrust losses the
    /// telemetry corroborates are declared (the reconfigured allocation, the raised gains and
    /// a lone partner's clean air move the residual), s. Default 0: none.
    pub settle_after_decision_s: f64,
    /// Fused detector: a current sample taken within this long of a step where the nominal
    /// motor model regenerated (its shaft torque `I_r w' + Kt w^2` negative, under either
    /// hypothesis) is no evidence (the ESC's unsigned telemetry reads 0 while a healthy motor
    /// brakes down), s. Default 0.012 (three 250 Hz steps either side of the sample's time).
    pub regeneration_hold_s: f64,
}

impl Default for FdiConfig {
    fn default() -> Self {
        Self {
            current_drop_ratio: 0.8,
            detection_delay_s: 0.5,
            current_settle_s: 1.0,
            confirmation_time_s: 0.02,
            current_sensor_time_constant_s: 0.311,
            min_expected_current_a: 1.0,
            partial_threshold: 0.85,
            partial_confirmation_s: 1.0,
            estimate_time_constant_s: 0.5,
            running_speed_ratio: 0.9,
            telemetry_timeout_s: 0.1,
            slow_motor_time_constant_s: 0.06,
            torque_limit_margin: 0.3,
            current_lag_margin: 0.3,
            speed_noise_rad_s: 3.0,
            speed_model_share: 0.015,
            current_noise_a: 0.1,
            current_model_share: 0.06,
            unloaded_cusum: 12.0,
            current_gain_time_constant_s: 3.0,
            torque_observer_bandwidth_rad_s: 25.0,
            torque_filter_time_constant_s: 0.02,
            torque_bias_time_constant_s: 2.0,
            torque_scale_roll_pitch_nm: 0.012,
            torque_scale_yaw_nm: 0.018,
            thrust_scale_n: 0.2,
            reaction_share: 0.5,
            lone_rotor_share: 0.1,
            alarm_chi2: 25.0,
            onset_lead_s: 0.008,
            alarm_quiet_s: 0.1,
            alarm_max_s: 0.3,
            set_penalty: 9.0,
            suspect_z: 4.0,
            partial_corroboration_z: 2.0,
            corroborated_z: 6.0,
            loss_share_corroborated: 0.3,
            loss_share_body: 0.6,
            partial_min_share: 0.1,
            complete_share: 0.85,
            pair_margin: 25.0,
            pair_drift: 4.0,
            pair_cusum: 60.0,
            loss_confirmation_s: 0.012,
            partial_settle_s: 0.05,
            partial_settle_loaded_s: 0.012,
            coaxial_lower_ratio: 0.8,
            body_ok_share: 0.25,
            sensor_fault_confirmation_s: 0.3,
            current_flatline_samples: 10,
            speed_flatline_samples: 20,
            speed_doubt_samples: 4,
            min_judged_force_n: 0.5,
            torque_warmup_s: 1.0,
            settle_after_decision_s: 0.0,
            regeneration_hold_s: 0.012,
        }
    }
}

impl FdiConfig {
    pub fn validate(&self) -> Result<(), String> {
        let checks = [
            ("current_drop_ratio", self.current_drop_ratio, 0.0, 1.0),
            ("detection_delay_s", self.detection_delay_s, 0.0, 60.0),
            ("current_settle_s", self.current_settle_s, 0.0, 60.0),
            ("confirmation_time_s", self.confirmation_time_s, 0.0, 60.0),
            (
                "current_sensor_time_constant_s",
                self.current_sensor_time_constant_s,
                1e-4,
                60.0,
            ),
            (
                "min_expected_current_a",
                self.min_expected_current_a,
                0.0,
                1000.0,
            ),
            ("partial_threshold", self.partial_threshold, 0.0, 1.0),
            (
                "partial_confirmation_s",
                self.partial_confirmation_s,
                0.0,
                60.0,
            ),
            (
                "estimate_time_constant_s",
                self.estimate_time_constant_s,
                1e-4,
                60.0,
            ),
            // 0 would call every stopped rotor "still turning": no failure ever declared.
            ("running_speed_ratio", self.running_speed_ratio, 0.2, 0.99),
            ("telemetry_timeout_s", self.telemetry_timeout_s, 1e-3, 60.0),
            (
                "slow_motor_time_constant_s",
                self.slow_motor_time_constant_s,
                1e-3,
                10.0,
            ),
            ("torque_limit_margin", self.torque_limit_margin, 0.0, 0.9),
            ("current_lag_margin", self.current_lag_margin, 0.0, 0.9),
            ("speed_noise_rad_s", self.speed_noise_rad_s, 1e-3, 1000.0),
            ("speed_model_share", self.speed_model_share, 0.0, 1.0),
            ("current_noise_a", self.current_noise_a, 1e-4, 100.0),
            ("current_model_share", self.current_model_share, 0.0, 1.0),
            ("unloaded_cusum", self.unloaded_cusum, 0.1, 1e6),
            (
                "current_gain_time_constant_s",
                self.current_gain_time_constant_s,
                0.01,
                1000.0,
            ),
            (
                "torque_observer_bandwidth_rad_s",
                self.torque_observer_bandwidth_rad_s,
                0.1,
                1000.0,
            ),
            (
                "torque_filter_time_constant_s",
                self.torque_filter_time_constant_s,
                0.0,
                10.0,
            ),
            (
                "torque_bias_time_constant_s",
                self.torque_bias_time_constant_s,
                0.01,
                1000.0,
            ),
            (
                "torque_scale_roll_pitch_nm",
                self.torque_scale_roll_pitch_nm,
                1e-6,
                100.0,
            ),
            ("torque_scale_yaw_nm", self.torque_scale_yaw_nm, 1e-6, 100.0),
            ("thrust_scale_n", self.thrust_scale_n, 1e-6, 1000.0),
            ("reaction_share", self.reaction_share, 0.0, 100.0),
            ("lone_rotor_share", self.lone_rotor_share, 0.0, 10.0),
            ("alarm_chi2", self.alarm_chi2, 1.0, 1e6),
            ("onset_lead_s", self.onset_lead_s, 0.0, 0.05),
            ("alarm_quiet_s", self.alarm_quiet_s, 0.0, 60.0),
            ("alarm_max_s", self.alarm_max_s, 0.0, 60.0),
            ("set_penalty", self.set_penalty, 0.0, 1e6),
            ("suspect_z", self.suspect_z, 0.5, 1000.0),
            (
                "partial_corroboration_z",
                self.partial_corroboration_z,
                0.5,
                1000.0,
            ),
            ("corroborated_z", self.corroborated_z, 0.5, 1000.0),
            (
                "loss_share_corroborated",
                self.loss_share_corroborated,
                0.0,
                1.0,
            ),
            ("loss_share_body", self.loss_share_body, 0.0, 1.0),
            ("partial_min_share", self.partial_min_share, 0.0, 1.0),
            ("complete_share", self.complete_share, 0.0, 1.0),
            ("pair_margin", self.pair_margin, 0.0, 1e6),
            ("pair_drift", self.pair_drift, 0.0, 1e6),
            ("pair_cusum", self.pair_cusum, 0.0, 1e9),
            ("loss_confirmation_s", self.loss_confirmation_s, 0.0, 60.0),
            ("partial_settle_s", self.partial_settle_s, 0.0, 60.0),
            (
                "partial_settle_loaded_s",
                self.partial_settle_loaded_s,
                0.0,
                60.0,
            ),
            ("coaxial_lower_ratio", self.coaxial_lower_ratio, 0.1, 1.0),
            ("body_ok_share", self.body_ok_share, 0.0, 1.0),
            (
                "sensor_fault_confirmation_s",
                self.sensor_fault_confirmation_s,
                0.0,
                60.0,
            ),
            (
                "current_flatline_samples",
                f64::from(self.current_flatline_samples),
                2.0,
                1e6,
            ),
            (
                "speed_flatline_samples",
                f64::from(self.speed_flatline_samples),
                2.0,
                1e6,
            ),
            (
                "speed_doubt_samples",
                f64::from(self.speed_doubt_samples),
                1.0,
                1e6,
            ),
            ("min_judged_force_n", self.min_judged_force_n, 0.0, 1000.0),
            ("torque_warmup_s", self.torque_warmup_s, 0.0, 60.0),
            (
                "settle_after_decision_s",
                self.settle_after_decision_s,
                0.0,
                60.0,
            ),
            ("regeneration_hold_s", self.regeneration_hold_s, 0.0, 10.0),
        ];
        for (name, v, lo, hi) in checks {
            if !v.is_finite() || v < lo || v > hi {
                return Err(format!(
                    "fdi.{name}: must be a number in [{lo}, {hi}], got {v}"
                ));
            }
        }
        if self.suspect_z > self.corroborated_z {
            return Err(format!(
                "fdi.suspect_z ({}) <= fdi.corroborated_z ({}) must hold",
                self.suspect_z, self.corroborated_z
            ));
        }
        if self.loss_share_corroborated > self.loss_share_body {
            return Err(format!(
                "fdi.loss_share_corroborated ({}) <= fdi.loss_share_body ({}) must hold",
                self.loss_share_corroborated, self.loss_share_body
            ));
        }
        Ok(())
    }
}
