//! Stage 2: isolation. Which set of motors explains the body residual, and how much of each
//! motor's thrust is missing.
//!
//! The method is a generalized likelihood ratio test over a bank of hypotheses (Willsky and
//! Jones, "A generalized likelihood ratio approach to the detection and estimation of jumps in
//! linear systems", IEEE TAC 21(1), 1976): each hypothesis is a set `S` of motors that lost
//! the shares `theta_i` of their modelled force at an onset time `t0`. Under it the residual
//! is `e(t) = sum_{i in S} theta_i phi_i(t)`, where `phi_i` is motor i's **signature** (the
//! wrench it should be giving, with a minus sign: what the body misses) put through the
//! residual's own filter dynamics from `t0` on ([`super::residual::ResponseFilter`]), so the
//! estimate is right from the first steps after the onset instead of lagging the filters. The
//! shares are the bounded weighted least-squares fit (`0 <= theta <= 1`: no motor loses more
//! than all of its force); the statistic of a set is the reduction of the weighted squared
//! residual, `Lambda(S) = chi2(none) - chi2(S)`, less a penalty per motor (a set is preferred
//! to a smaller one only when the extra motor explains enough).
//!
//! A hypothesis predicts each candidate's own telemetry too, and is scored on it with the
//! body (the same weighted least squares, one row more per motor):
//! - a motor whose rotor turns slower than commanded (a stop, brake, seizure or desync: its
//!   **rotor** class) gives the thrust of its measured speed: its speed says the share lost,
//!   `1 - (w / w_model)^2`, which the body must show;
//! - a motor turning as commanded (its **propeller** class: lost, or damaged) draws the
//!   current of what drag is left: its current falls by `theta` times its drag current, seen
//!   through the current sensor's lag from the onset.
//!
//! The class of a candidate comes from its speed. A reading that says "lost" while the body
//! says the thrust is there is left to the decision stage (a sensor fault).
//!
//! The onset is estimated as the GLR estimates it, by maximising over it: when the change
//! detector opens an **alarm** (the residual's `chi2(none)` crossing `fdi.alarm_chi2`, or a
//! motor's own telemetry turning suspect), the signatures are replayed from a short history
//! under [`ONSETS`] onsets, 0 to 48 ms before that moment, and each step the onset under which
//! one motor explains the most of the residual is the one the sets are scored under. (A small
//! loss takes longer to cross the alarm than a large one, so no single lead fits both.)
//!
//! The bank is not all 163 sets of up to four motors: the candidates are the motors whose own
//! telemetry is suspect (slow, fast, low current, flat, stale), then those whose current
//! corroborates a loss (below its band by `fdi.partial_corroboration_z`), then the motors that
//! explain the residual alone better than the penalty, at most [`MAX_CANDIDATES`]; every
//! subset of up to four of them is scored. Symmetric sets (all four top, all four bottom, two
//! opposite pairs) leave almost no torque, only a thrust deficit, which the eight motors'
//! thrust columns share: their isolation rests on the candidates' own telemetry.
//!
//! Coaxial pairs: a motor whose partner keeps running hands it clean air (the controller's
//! model: efficiency alpha with both rotors turning, 1 alone), so its signature's thrust and
//! arm torques are `alpha F_i - (1 - alpha) F_j`; with the partner in the same set (or already
//! declared) the whole `alpha F_i` (or `F_i`) is missing.

use octoftc_hal::MOTORS;

use super::residual::{ResponseFilter, Wrench};
pub use super::sets::{fit_shares, CandidateSet, MotorRows, MotorSet, Row, SetFit};

/// Largest number of candidates the bank takes subsets of (8: 162 subsets of one to four).
pub const MAX_CANDIDATES: usize = 8;
/// Largest set size.
pub const MAX_SET: usize = 4;
/// Sensor-lag cases the current drops are tracked under: the nominal lag, and `1 -+
/// current_lag_margin` times it.
const LAG_CASES: usize = 3;
/// Steps of signature history kept for replay from the onset.
const REPLAY: usize = 16;
/// Onset hypotheses: 0, 2, ... 12 steps (0-48 ms at 250 Hz) before the alarm opened.
pub const ONSETS: usize = 7;
const ONSET_STEP: usize = 2;
/// Steps after the alarm opens over which the onset is chosen (40 ms at 250 Hz); after them
/// it is held, so that a later loss in the same alarm cannot move it.
const ONSET_CHOICE_STEPS: usize = 10;

/// The onset-aligned filtered signatures of one onset hypothesis.
#[derive(Debug, Clone, Copy, Default)]
struct Aligned {
    with_partner: [ResponseFilter; MOTORS],
    alone: [ResponseFilter; MOTORS],
}

impl Aligned {
    fn step(&mut self, sig: &Signatures, k: f64, tau: f64, h: f64) {
        for i in 0..MOTORS {
            self.with_partner[i].step(&sig.with_partner[i], k, tau, h);
            self.alone[i].step(&sig.alone[i], k, tau, h);
        }
    }
}

/// Each motor's signature in one step: what the body misses if it lost all of its force.
#[derive(Debug, Clone, Copy, Default)]
pub struct Signatures {
    /// With its partner turning (and handed clean air).
    pub with_partner: [Wrench; MOTORS],
    /// With its partner lost too (or declared before).
    pub alone: [Wrench; MOTORS],
}

/// What the isolation says in one step.
#[derive(Debug, Clone, Copy, Default)]
pub struct Isolation {
    /// An alarm is open (the residual or some telemetry left its normal range).
    pub alarm: bool,
    /// When the alarm's onset is taken to be, s.
    pub onset_s: f64,
    /// When the alarm opened (the residual left its normal range, or some telemetry turned
    /// suspect), s.
    pub opened_s: f64,
    /// `chi2` of the residual with no motor lost.
    pub chi2_none: f64,
    /// The best set (empty: no set beats "none").
    pub best: SetFit,
    /// Each motor alone: its fitted share and that share's standard deviation (NaN where the
    /// motor is not judged): how much of its thrust the body says it misses.
    pub single: [(f64, f64); MOTORS],
    /// The candidates scored.
    pub candidates: CandidateSet,
    /// For each motor, the share of its drag current its reading has lost against what a
    /// complete loss since the onset would have taken by now (NaN until that drop is a third
    /// of the drag current): a second estimate of the share, from the current alone.
    pub current_share: [f64; MOTORS],
    /// The body residual the sets are fitted to: the residual less what the motors declared
    /// in this alarm are known to leave in it (their signatures up to their decision, decaying
    /// through the residual's filters since).
    pub residual: Wrench,
    /// For each motor, the best score among the scored sets without it (NEG_INFINITY where
    /// every scored set holds it; 0, "none lost", is always a set without it): how much the
    /// best set needs that motor.
    pub best_without: [f64; MOTORS],
}

/// Standard deviation of the row an unloaded rotor adds (its share is 1): how surely a speed
/// on the bell's model means the whole propeller is gone.
const UNLOADED_STD: f64 = 0.2;

/// Settings of the isolation.
#[derive(Debug, Clone, Copy)]
pub struct IsolationSettings {
    pub bandwidth_rad_s: f64,
    pub filter_time_constant_s: f64,
    /// Time constant of the current sensor's lag, s (the model's).
    pub current_lag_s: f64,
    /// Relative uncertainty of that lag (enters the current rows' uncertainty).
    pub current_lag_margin: f64,
    /// `chi2(none)` that opens an alarm.
    pub alarm_chi2: f64,
    /// How far before the alarm the onset is taken, s.
    pub onset_lead_s: f64,
    /// An alarm with no suspect telemetry closes after the residual has stayed quiet this
    /// long, s.
    pub quiet_s: f64,
    /// Penalty per motor of a set.
    pub penalty: f64,
    /// An alarm with no suspect telemetry closes after this long whatever the residual (the
    /// bias then learns again: what no hypothesis turned into a decision by then is the
    /// airframe's, not a loss), s.
    pub max_alarm_s: f64,
}

/// What one alarm step's scoring reads: the residual the sets are fitted to, its weights,
/// each motor's telemetry rows, which motors may be blamed, the suspects and the dead.
struct Scoring<'a> {
    e: &'a Wrench,
    w: &'a Wrench,
    rows: &'a [MotorRows; MOTORS],
    judged: &'a [bool; MOTORS],
    suspects: &'a [usize],
    corroborating: &'a [usize],
    dead: &'a [bool; MOTORS],
}

#[derive(Debug, Clone, Copy, Default)]
struct Replayed {
    h: f64,
    sig: Signatures,
}

/// The hypothesis bank.
#[derive(Debug, Clone)]
pub struct Bank {
    s: IsolationSettings,
    /// Onset-aligned filtered signatures of each onset hypothesis, and the one the sets are
    /// scored under.
    aligned: [Aligned; ONSETS],
    chosen: usize,
    /// Steps since the alarm opened (the onset is chosen over the first
    /// [`ONSET_CHOICE_STEPS`], then held).
    since_open: usize,
    history: [Replayed; REPLAY],
    next: usize,
    stored: usize,
    alarm: bool,
    onset_s: f64,
    opened_s: f64,
    quiet_for: f64,
    /// How long the open alarm has had no suspect telemetry, s.
    unsupported_for: f64,
    /// Each motor's drag current seen through the current sensor's lag since the alarm's
    /// onset (what a lost propeller's reading has lost by now), A, under the nominal lag and
    /// under the lag `1 -+ current_lag_margin` times it ([`LAG_CASES`]), and its recent values
    /// with their times (telemetry is a latency old).
    drop: [[f64; MOTORS]; LAG_CASES],
    drop_history: [(f64, [[f64; MOTORS]; LAG_CASES]); REPLAY],
    drop_next: usize,
    /// Motors declared in this alarm: the part of the residual each one explains (its
    /// onset-aligned signature at its decision, times the share declared, decaying since
    /// through the residual's filters with no input: the model no longer expects it).
    frozen: [Option<ResponseFilter>; MOTORS],
    pair: [usize; MOTORS],
    /// Reset and unchanged since: a reset then has nothing to do (asked every ground step).
    clean: bool,
}

impl Bank {
    pub fn new(s: IsolationSettings, pair: [usize; MOTORS]) -> Self {
        Self {
            s,
            aligned: [Aligned::default(); ONSETS],
            chosen: 0,
            since_open: 0,
            history: [Replayed::default(); REPLAY],
            next: 0,
            stored: 0,
            alarm: false,
            onset_s: f64::NAN,
            opened_s: f64::NAN,
            quiet_for: 0.0,
            unsupported_for: 0.0,
            drop: [[0.0; MOTORS]; LAG_CASES],
            drop_history: [(f64::NEG_INFINITY, [[0.0; MOTORS]; LAG_CASES]); REPLAY],
            drop_next: 0,
            frozen: [None; MOTORS],
            pair,
            clean: false,
        }
    }

    /// Motor `i`'s drag current through the current sensor's nominal lag since the alarm's
    /// onset, A (0 without an alarm).
    pub fn current_drop(&self, i: usize) -> f64 {
        self.drop[0][i]
    }

    /// Whether an alarm is open.
    pub fn alarmed(&self) -> bool {
        self.alarm
    }

    /// Closes any alarm and forgets everything since its onset (on the ground).
    pub fn reset(&mut self) {
        if self.clean {
            return;
        }
        self.clean = true;
        self.alarm = false;
        self.quiet_for = 0.0;
        self.unsupported_for = 0.0;
        self.stored = 0;
        self.aligned = [Aligned::default(); ONSETS];
        self.chosen = 0;
        self.drop = [[0.0; MOTORS]; LAG_CASES];
        self.drop_history = [(f64::NEG_INFINITY, [[0.0; MOTORS]; LAG_CASES]); REPLAY];
        self.frozen = [None; MOTORS];
    }

    /// After motor `i` is declared with `share` of its force lost: what it left in the residual
    /// so far is kept, with that share, and decays from now; its own signature restarts (a
    /// partial loss declared is refined from here, a failed motor's is zero from now on).
    /// `partner_too`: its coaxial partner is declared in the same step.
    pub fn freeze(&mut self, i: usize, share: f64, partner_too: bool) {
        self.clean = false;
        let a = &self.aligned[self.chosen];
        let mut f = if partner_too || self.frozen[self.pair[i]].is_some() {
            a.alone[i]
        } else {
            a.with_partner[i]
        };
        f.first *= share;
        f.out *= share;
        self.frozen[i] = Some(match self.frozen[i] {
            // Declared again (a partial loss refined): both parts stay.
            Some(old) => ResponseFilter {
                first: old.first + f.first,
                out: old.out + f.out,
            },
            None => f,
        });
        for a in &mut self.aligned {
            a.with_partner[i] = ResponseFilter::default();
            a.alone[i] = ResponseFilter::default();
        }
    }

    /// After a decision: the body residual restarts, so its signatures start again now; the
    /// alarm stays open, and the current rows keep their onset (the currents are not
    /// restarted, and a loss that came with the decided one is still falling in them).
    pub fn restart_body(&mut self, t: f64) {
        self.clean = false;
        if !self.alarm {
            self.drop = [[0.0; MOTORS]; LAG_CASES];
            self.onset_s = t;
            self.opened_s = t;
        }
        self.alarm = true;
        self.quiet_for = 0.0;
        self.unsupported_for = 0.0;
        // The restart is the onset, exactly.
        self.aligned = [Aligned::default(); ONSETS];
        self.chosen = 0;
        self.since_open = ONSET_CHOICE_STEPS;
    }

    fn step_filters(&mut self, sig: &Signatures, h: f64) {
        let (k, tau) = (self.s.bandwidth_rad_s, self.s.filter_time_constant_s);
        for a in &mut self.aligned {
            a.step(sig, k, tau, h);
        }
    }

    /// The drop of motor `i`'s current at time `at` (a telemetry sample's) under the nominal
    /// lag, and half its spread over the lag's margin (the drop's uncertainty from the sensor's
    /// lag: large while the reading is still falling, none once it has settled), A.
    fn drop_at(&self, i: usize, at: f64) -> (f64, f64) {
        let mut best: Option<(f64, [f64; LAG_CASES])> = None;
        for (t, d) in &self.drop_history {
            if t.is_finite() && *t <= at + 1e-9 && best.is_none_or(|(bt, _)| *t > bt) {
                best = Some((*t, std::array::from_fn(|c| d[c][i])));
            }
        }
        best.map_or((0.0, 0.0), |(_, d)| (d[0], 0.5 * (d[1] - d[2]).abs()))
    }

    /// The sensor lag of each of [`LAG_CASES`], s.
    fn lags(&self) -> [f64; LAG_CASES] {
        let (tau, m) = (self.s.current_lag_s, self.s.current_lag_margin);
        [tau, tau * (1.0 - m), tau * (1.0 + m)]
    }

    /// Motor `i`'s own rows under a hypothesis that holds it lost.
    fn rows(&self, i: usize, rows: &[MotorRows; MOTORS]) -> [Option<Row>; 2] {
        let unloaded = rows[i].unloaded.then_some(Row {
            coef: 1.0,
            y: 1.0,
            w: 1.0 / (UNLOADED_STD * UNLOADED_STD),
        });
        [self.row(i, rows), unloaded]
    }

    /// Motor `i`'s speed or current row under a hypothesis that holds it lost.
    fn row(&self, i: usize, rows: &[MotorRows; MOTORS]) -> Option<Row> {
        let r = &rows[i];
        if r.rotor_class {
            (r.speed_share.is_finite() && r.speed_share_std > 0.0).then(|| Row {
                coef: 1.0,
                y: r.speed_share,
                w: 1.0 / (r.speed_share_std * r.speed_share_std),
            })
        } else if r.current_residual_a.is_finite() && r.current_std_a > 0.0 {
            let (d, lag_sd) = self.drop_at(i, r.sample_s);
            let sd = super::rss(r.current_std_a, lag_sd);
            Some(Row {
                coef: -d,
                y: r.current_residual_a,
                w: 1.0 / (sd * sd),
            })
        } else {
            None
        }
    }

    /// One step. `sig`: this step's signatures (stepped through the filters when the residual
    /// advanced by `h`); `rows`: each motor's telemetry; `judged[i]`: motor i may be blamed
    /// (healthy, asked for enough force); `suspects`: motors whose own telemetry is suspect,
    /// most suspect first; `corroborating`: the others whose current corroborates a loss
    /// (candidates after the suspects, never opening an alarm); `dead`: declared failed.
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        t: f64,
        dt: f64,
        e: &Wrench,
        sigma: &Wrench,
        h: f64,
        sig: &Signatures,
        rows: &[MotorRows; MOTORS],
        judged: &[bool; MOTORS],
        suspects: &[usize],
        corroborating: &[usize],
        dead: &[bool; MOTORS],
    ) -> Isolation {
        self.clean = false;
        let w = weights(sigma);
        if h > 0.0 {
            self.advance_signatures(sig, h);
        }
        let explained: Wrench = self.frozen.iter().flatten().map(|f| f.out).sum();
        let e = &(e - explained);
        let chi2_none = e.component_mul(&w).dot(e);
        let suspect = suspects.iter().any(|&i| judged[i]);
        if !self.alarm && (chi2_none >= self.s.alarm_chi2 || suspect) {
            self.open_alarm(t, rows);
        }
        let mut out = Isolation {
            alarm: self.alarm,
            onset_s: self.onset_s,
            opened_s: self.opened_s,
            residual: *e,
            chi2_none,
            single: [(f64::NAN, f64::NAN); MOTORS],
            current_share: [f64::NAN; MOTORS],
            ..Default::default()
        };
        if !self.alarm {
            return out;
        }
        self.step_current_drops(t, dt, rows);
        if self.closes_quiet(chi2_none, suspect, dt) {
            out.alarm = false;
            return out;
        }
        out.current_share = self.current_shares(rows);
        let scoring = Scoring {
            e,
            w: &w,
            rows,
            judged,
            suspects,
            corroborating,
            dead,
        };
        let choosing = self.choose_onset_by_single(&scoring);
        let ranked = self.fit_singles(&scoring, &mut out.single);
        let cand = Self::candidates(&scoring, ranked, self.s.penalty);
        out.candidates = cand;
        let best = self.score_subsets(&scoring, &cand, &mut out.best_without);
        let best = if choosing && best.set.len > 0 {
            self.choose_onset_by_best(&scoring, best)
        } else {
            best
        };
        // An alarm that neither telemetry nor any set of motors explains is the airframe's
        // (its bias learns it once the alarm closes); one a set explains stays open, with its
        // onset, until it is decided.
        self.unsupported_for = if suspect || best.score >= self.s.alarm_chi2 {
            0.0
        } else {
            self.unsupported_for + dt
        };
        out.best = best;
        out
    }

    /// Keeps this step's signatures for a replay from an onset and, in an alarm, steps the
    /// onset-aligned signatures and the declared motors' decaying parts through the filters.
    fn advance_signatures(&mut self, sig: &Signatures, h: f64) {
        self.history[self.next] = Replayed { h, sig: *sig };
        self.next = (self.next + 1) % REPLAY;
        self.stored = (self.stored + 1).min(REPLAY);
        if self.alarm {
            self.step_filters(sig, h);
            let (k, tau) = (self.s.bandwidth_rad_s, self.s.filter_time_constant_s);
            for f in self.frozen.iter_mut().flatten() {
                f.step(&Wrench::zeros(), k, tau, h);
            }
        }
    }

    /// Opens an alarm at `t`: its onset a lead before, the signatures replayed under each
    /// onset hypothesis, and the currents' drops as if they had fallen since the onset.
    fn open_alarm(&mut self, t: f64, rows: &[MotorRows; MOTORS]) {
        // Onset: replay the signatures under each onset hypothesis.
        self.alarm = true;
        self.quiet_for = 0.0;
        self.unsupported_for = 0.0;
        self.onset_s = t - self.s.onset_lead_s;
        self.opened_s = t;
        self.since_open = 0;
        self.frozen = [None; MOTORS];
        self.aligned = [Aligned::default(); ONSETS];
        let (k, tau) = (self.s.bandwidth_rad_s, self.s.filter_time_constant_s);
        for (o, a) in self.aligned.iter_mut().enumerate() {
            let steps = (o * ONSET_STEP).min(self.stored.saturating_sub(1));
            for back in (0..=steps).rev() {
                let r = self.history[(self.next + REPLAY - 1 - back) % REPLAY];
                a.step(&r.sig, k, tau, r.h);
            }
        }
        let mut back = 0.0;
        let mut steps = 0;
        while steps < self.stored && back < self.s.onset_lead_s - 1e-9 {
            back += self.history[(self.next + REPLAY - 1 - steps) % REPLAY].h;
            steps += 1;
        }
        // The currents have fallen for as long.
        for (c, lag) in self.lags().into_iter().enumerate() {
            let a = (back / lag).min(1.0);
            for i in 0..MOTORS {
                self.drop[c][i] = rows[i].drag_current_a * a;
            }
        }
    }

    /// Steps each motor's drag current through the current sensor's lag over `dt` and keeps
    /// it, stamped `t`, for the telemetry samples that are a latency old.
    fn step_current_drops(&mut self, t: f64, dt: f64, rows: &[MotorRows; MOTORS]) {
        for (c, lag) in self.lags().into_iter().enumerate() {
            let a = (dt / lag).min(1.0);
            for i in 0..MOTORS {
                self.drop[c][i] += (rows[i].drag_current_a - self.drop[c][i]) * a;
            }
        }
        self.drop_history[self.drop_next] = (t, self.drop);
        self.drop_next = (self.drop_next + 1) % REPLAY;
    }

    /// Counts how long the residual has stayed quiet and closes the alarm once it has stayed
    /// so long enough, or once nothing has supported it for too long; true if it closed.
    fn closes_quiet(&mut self, chi2_none: f64, suspect: bool, dt: f64) -> bool {
        if chi2_none < 0.25 * self.s.alarm_chi2 && !suspect {
            self.quiet_for += dt;
        } else {
            self.quiet_for = 0.0;
        }
        if self.quiet_for >= self.s.quiet_s || self.unsupported_for >= self.s.max_alarm_s {
            self.alarm = false;
            self.frozen = [None; MOTORS];
            return true;
        }
        false
    }

    /// Each propeller-class motor's share from its current alone (NaN until its drop is a
    /// third of its drag current).
    fn current_shares(&self, rows: &[MotorRows; MOTORS]) -> [f64; MOTORS] {
        let mut share = [f64::NAN; MOTORS];
        for i in 0..MOTORS {
            let r = &rows[i];
            if r.current_residual_a.is_finite() && !r.rotor_class {
                let (d, _) = self.drop_at(i, r.sample_s);
                if d > 0.0 && d >= r.drag_current_a / 3.0 {
                    share[i] = -r.current_residual_a / d;
                }
            }
        }
        share
    }

    /// While the onset is being chosen (the first steps of the alarm), picks the onset under
    /// which one motor alone explains the most of the residual; true while choosing.
    fn choose_onset_by_single(&mut self, st: &Scoring) -> bool {
        // The onset under which one motor alone explains the most of the residual.
        let mut best_onset = (f64::NEG_INFINITY, self.chosen);
        let choosing = self.since_open < ONSET_CHOICE_STEPS;
        self.since_open += 1;
        for (o, a) in self.aligned.iter().enumerate().filter(|_| choosing) {
            for i in 0..MOTORS {
                if !st.judged[i] {
                    continue;
                }
                let phi = if st.dead[self.pair[i]] {
                    a.alone[i].out
                } else {
                    a.with_partner[i].out
                };
                let (_, _, red) = fit_shares(&[phi], st.e, st.w, &[[None; 2]]);
                if red > best_onset.0 {
                    best_onset = (red, o);
                }
            }
        }
        self.chosen = best_onset.1;
        choosing
    }

    /// Fits each judged motor alone: its share on the body only into `single`, and its
    /// reduction with its own rows (returned with the motor, to rank the candidates).
    fn fit_singles(
        &self,
        st: &Scoring,
        single: &mut [(f64, f64); MOTORS],
    ) -> [(f64, usize); MOTORS] {
        // Each motor alone: on the body only (what the decision stage reads to tell a wrong
        // reading from a loss), and with its own row (to rank the candidates).
        let mut ranked: [(f64, usize); MOTORS] = [(f64::NEG_INFINITY, 0); MOTORS];
        for i in 0..MOTORS {
            ranked[i].1 = i;
            if !st.judged[i] {
                continue;
            }
            let phi = self.column(i, false, st.dead);
            let (th, sd, _) = fit_shares(&[phi], st.e, st.w, &[[None; 2]]);
            single[i] = (th[0], sd[0]);
            let (_, _, red) = fit_shares(&[phi], st.e, st.w, &[self.rows(i, st.rows)]);
            ranked[i].0 = red;
        }
        ranked
    }

    /// The candidates: the judged suspects, the judged motors whose current corroborates a
    /// loss, then the judged motors whose fit alone beats the penalty, best first.
    fn candidates(st: &Scoring, mut ranked: [(f64, usize); MOTORS], penalty: f64) -> CandidateSet {
        let mut cand = CandidateSet::default();
        for &i in st.suspects.iter().chain(st.corroborating) {
            if st.judged[i] {
                cand.add(i);
            }
        }
        ranked.sort_by(|a, b| b.0.total_cmp(&a.0));
        for &(red, i) in &ranked {
            if red > penalty && st.judged[i] {
                cand.add(i);
            }
        }
        cand
    }

    /// Scores every subset of up to [`MAX_SET`] candidates and returns the best; for each
    /// candidate, the best score of the sets without it goes into `best_without`.
    fn score_subsets(
        &self,
        st: &Scoring,
        cand: &CandidateSet,
        best_without: &mut [f64; MOTORS],
    ) -> SetFit {
        let mut best = SetFit::default();
        // "None lost" scores 0 and holds no motor.
        *best_without = [0.0; MOTORS];
        let n = cand.len;
        for mask in 1u32..(1 << n) {
            if mask.count_ones() as usize > MAX_SET {
                continue;
            }
            let Some(set) = self.subset(cand, mask, st.suspects) else {
                continue;
            };
            let fit = self.fit(&set, st.e, st.w, st.rows, st.dead);
            for k in 0..n {
                let i = cand.motors[k];
                if !set.contains(i) && fit.score > best_without[i] {
                    best_without[i] = fit.score;
                }
            }
            if fit.score > best.score {
                best = fit;
            }
        }
        best
    }

    /// The candidates of `mask`, or None where it holds both rotors of a coaxial pair and
    /// their telemetry does not say both are suspect.
    fn subset(&self, cand: &CandidateSet, mask: u32, suspects: &[usize]) -> Option<MotorSet> {
        let mut set = MotorSet::default();
        let mut pairs_ok = true;
        for k in 0..cand.len {
            if mask & (1 << k) != 0 {
                let i = cand.motors[k];
                // Both rotors of a coaxial pair share their thrust and arm torques and
                // differ in yaw only: a set holds both only where each one's own
                // telemetry says so.
                if set.contains(self.pair[i])
                    && !(suspects.contains(&i) && suspects.contains(&self.pair[i]))
                {
                    pairs_ok = false;
                }
                set.push(i);
            }
        }
        pairs_ok.then_some(set)
    }

    /// Re-chooses the onset as the one under which the best set fits best, and returns that
    /// set's fit under it.
    fn choose_onset_by_best(&mut self, st: &Scoring, best: SetFit) -> SetFit {
        // While the onset is being chosen, the best set's own fit picks it among the onsets
        // (the single-motor fits above picked the one its scoring started from).
        let keep = self.chosen;
        let mut top = (best.score, keep);
        for o in 0..ONSETS {
            if o == keep {
                continue;
            }
            self.chosen = o;
            let f = self.fit(&best.set, st.e, st.w, st.rows, st.dead);
            if f.score > top.0 {
                top = (f.score, o);
            }
        }
        self.chosen = top.1;
        if top.1 != keep {
            self.fit(&best.set, st.e, st.w, st.rows, st.dead)
        } else {
            best
        }
    }

    /// The onset-aligned filtered signature of motor `i`, the partner's clean air included
    /// unless `partner_in_set` or the partner is declared.
    fn column(&self, i: usize, partner_in_set: bool, dead: &[bool; MOTORS]) -> Wrench {
        let a = &self.aligned[self.chosen];
        if partner_in_set || dead[self.pair[i]] {
            a.alone[i].out
        } else {
            a.with_partner[i].out
        }
    }

    /// The fit and score of one set, with each motor's own row.
    pub fn fit(
        &self,
        set: &MotorSet,
        e: &Wrench,
        w: &Wrench,
        rows: &[MotorRows; MOTORS],
        dead: &[bool; MOTORS],
    ) -> SetFit {
        let mut phi = [Wrench::zeros(); MAX_SET];
        let mut own = [[None; 2]; MAX_SET];
        for (k, i) in set.iter().enumerate() {
            phi[k] = self.column(i, set.contains(self.pair[i]), dead);
            own[k] = self.rows(i, rows);
        }
        let (theta, std, red) = fit_shares(&phi[..set.len], e, w, &own[..set.len]);
        SetFit {
            set: *set,
            theta,
            theta_std: std,
            reduction: red,
            score: red - self.s.penalty * set.len as f64,
            saturated: [false; MAX_SET],
        }
    }

    /// The fit of `set` on the body alone (no telemetry rows): each motor's share as the body
    /// sees it.
    pub fn fit_body(
        &self,
        set: &MotorSet,
        e: &Wrench,
        sigma: &Wrench,
        dead: &[bool; MOTORS],
    ) -> SetFit {
        let w = weights(sigma);
        let mut phi = [Wrench::zeros(); MAX_SET];
        for (k, i) in set.iter().enumerate() {
            phi[k] = self.column(i, set.contains(self.pair[i]), dead);
        }
        let n = set.len;
        let (theta, std, red) = fit_shares(&phi[..n], e, &w, &[[None; 2]; MAX_SET][..n]);
        // The pull of the residual left along each column at the fitted shares.
        let mut saturated = [false; MAX_SET];
        let mut left = *e;
        for k in 0..n {
            left -= phi[k] * theta[k];
        }
        for k in 0..n {
            let wp = phi[k].component_mul(&w);
            let info = wp.dot(&phi[k]);
            if info > 0.0 && theta[k] >= 1.0 - 1e-9 {
                let pull = wp.dot(&left) / info.sqrt();
                saturated[k] = pull > 2.0;
            }
        }
        SetFit {
            set: *set,
            theta,
            theta_std: std,
            reduction: red,
            score: red - self.s.penalty * n as f64,
            saturated,
        }
    }

    /// The fit of `set` with `i` replaced by `j` (to compare a motor with its partner).
    #[allow(clippy::too_many_arguments)]
    pub fn fit_swapped(
        &self,
        set: &MotorSet,
        i: usize,
        j: usize,
        e: &Wrench,
        sigma: &Wrench,
        rows: &[MotorRows; MOTORS],
        dead: &[bool; MOTORS],
    ) -> SetFit {
        let mut s2 = MotorSet::default();
        for m in set.iter() {
            s2.push(if m == i { j } else { m });
        }
        self.fit(&s2, e, &weights(sigma), rows, dead)
    }
}

/// Weights `1/sigma^2` of the body axes (0 for an unmeasured axis).
fn weights(sigma: &Wrench) -> Wrench {
    sigma.map(|s| {
        if s.is_finite() && s > 0.0 {
            1.0 / (s * s)
        } else {
            0.0
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn w() -> Wrench {
        Wrench::new(1.0 / 0.01, 1.0 / 0.0009, 1.0 / 0.0009, 1.0 / 3.6e-5)
    }

    #[test]
    fn a_residual_that_is_one_column_gives_that_share() {
        let phi = Wrench::new(-1.7, -0.28, -0.28, 0.054);
        let e = phi * 0.6;
        let (th, sd, red) = fit_shares(&[phi], &e, &w(), &[[None; 2]]);
        assert!((th[0] - 0.6).abs() < 1e-9, "{th:?}");
        assert!(sd[0] > 0.0 && sd[0] < 0.05);
        let chi2 = e.component_mul(&w()).dot(&e);
        assert!((red - chi2).abs() < 1e-6 * chi2, "all of it explained");
    }

    #[test]
    fn shares_are_bounded_to_the_whole_force() {
        // Twice the column: at most all of the motor's force is missing.
        let phi = Wrench::new(-1.7, -0.28, -0.28, 0.054);
        let (th, _, _) = fit_shares(&[phi], &(phi * 2.0), &w(), &[[None; 2]]);
        assert_eq!(th[0], 1.0);
        let (th, _, red) = fit_shares(&[phi], &(phi * -1.0), &w(), &[[None; 2]]);
        assert_eq!(th[0], 0.0);
        assert_eq!(red, 0.0);
    }

    #[test]
    fn the_four_top_motors_separate_on_the_four_axes() {
        // Top motors 2, 4, 6, 8 (0-based 1, 3, 5, 7): roll, pitch and yaw signs of eq. 3
        // (+-1 each): their four columns are independent, so all four lost at once are told
        // apart from the body alone, and a residual of three of them gives zero to the fourth.
        let d = 0.23 * std::f64::consts::FRAC_1_SQRT_2 * 0.85;
        let col = |roll: f64, pitch: f64, yaw: f64| -> Wrench {
            -Wrench::new(1.7, roll * d * 2.0, pitch * d * 2.0, yaw * 0.054)
        };
        let c = [
            col(-1.0, -1.0, 1.0),
            col(-1.0, 1.0, -1.0),
            col(1.0, 1.0, 1.0),
            col(1.0, -1.0, -1.0),
        ];
        let e = c[0] + c[1] + c[2] + c[3];
        let (th, _, _) = fit_shares(&c, &e, &w(), &[[None; 2]; 4]);
        for t in th {
            assert!((t - 1.0).abs() < 1e-6, "{th:?}");
        }
        let e = c[0] + c[1] + c[2];
        let (th, _, _) = fit_shares(&c, &e, &w(), &[[None; 2]; 4]);
        assert!((th[0] - 1.0).abs() < 1e-6 && th[3].abs() < 1e-6, "{th:?}");
    }

    #[test]
    fn candidates_are_the_suspects_then_the_corroborated_then_the_best_explainers() {
        let (e, w) = (Wrench::zeros(), w());
        let rows = [MotorRows::default(); MOTORS];
        let mut judged = [true; MOTORS];
        judged[6] = false;
        let dead = [false; MOTORS];
        let st = Scoring {
            e: &e,
            w: &w,
            rows: &rows,
            judged: &judged,
            suspects: &[3, 1],
            corroborating: &[5, 6],
            dead: &dead,
        };
        // Motor 0 explains the residual alone beyond the penalty (9), motor 2 not.
        let mut ranked = [(f64::NEG_INFINITY, 0); MOTORS];
        for (i, r) in ranked.iter_mut().enumerate() {
            *r = (0.0, i);
        }
        ranked[0].0 = 30.0;
        ranked[2].0 = 5.0;
        let c = Bank::candidates(&st, ranked, 9.0);
        // Motor 6 corroborates but may not be blamed (not judged).
        assert_eq!(&c.motors[..c.len], &[3, 1, 5, 0]);
    }

    /// A bank with the paper's current sensor lag (0.311 s) and a 30 % margin on it.
    fn bank() -> Bank {
        Bank::new(
            IsolationSettings {
                bandwidth_rad_s: 25.0,
                filter_time_constant_s: 0.02,
                current_lag_s: 0.311,
                current_lag_margin: 0.3,
                alarm_chi2: 25.0,
                onset_lead_s: 0.0,
                quiet_s: 0.1,
                penalty: 9.0,
                max_alarm_s: 0.3,
            },
            [1, 0, 3, 2, 5, 4, 7, 6],
        )
    }

    #[test]
    fn the_current_rows_lag_uncertainty_is_large_while_the_reading_falls_and_none_once_settled() {
        // 5 A of drag current lost at 0: its reading falls as 1 - exp(-t / tau), with tau
        // anywhere in 0.311 * [0.7, 1.3].
        let mut b = bank();
        let rows = [MotorRows {
            drag_current_a: 5.0,
            ..MotorRows::default()
        }; MOTORS];
        b.open_alarm(0.0, &rows);
        let dt = 0.004;
        let mut t = 0.0;
        let closed = |tau: f64, t: f64| 5.0 * (1.0 - (-t / tau).exp());
        for step in 1..=500 {
            t = step as f64 * dt;
            b.step_current_drops(t, dt, &rows);
            let (d, sd) = b.drop_at(0, t);
            // The nominal drop follows the closed form (a first-order step, to the
            // discretisation), the spread is half the gap between the slow and fast lags.
            assert!((d - closed(0.311, t)).abs() < 0.02, "t {t}: {d}");
            let gap = 0.5 * (closed(0.311 * 0.7, t) - closed(0.311 * 1.3, t));
            assert!((sd - gap).abs() < 0.02, "t {t}: {sd} against {gap}");
            if step == 12 {
                // Early (48 ms): about the margin times the drop, as a fixed 30 % would say.
                assert!(sd > 0.25 * d && sd < 0.4 * d, "{sd} of {d}");
            }
        }
        // After six time constants the lag no longer matters.
        let (d, sd) = b.drop_at(0, t);
        assert!(d > 4.95 && sd < 0.05, "{d} +- {sd}");
    }
}
