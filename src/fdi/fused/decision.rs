//! Stage 3: decision. From the isolation's best set and each motor's own telemetry: which
//! motors lost thrust, of which class, how much of it (a partial loss), and which readings are
//! wrong while the motor is fine (a sensor fault, never acted on).
//!
//! - **Thrust loss** of a motor of the best set: its fitted share, less two of its standard
//!   deviations, at least `fdi.loss_share_corroborated` with its own telemetry agreeing (the
//!   rotor slower than commanded, or its current well below what it should draw), or at least
//!   `fdi.loss_share_body` on the body alone (no fresh telemetry, or none that tells yet) with
//!   the set clearly better than the one with its coaxial partner in its place (the two differ
//!   only in yaw) - held for `fdi.loss_confirmation_s`.
//!   - class `rotor_stopped` when the rotor turns slower than commanded (stop, brake, seize,
//!     desync): a complete loss, whatever share the body shows yet (an unpowered rotor slows
//!     over a second and still gives thrust meanwhile);
//!   - otherwise `prop_loss` (turning as commanded) or `thrust_loss` (no telemetry to tell):
//!     complete when the share reaches `fdi.complete_share`; a share that settles below it for
//!     `fdi.partial_settle_s` is a **partial** loss, its effectiveness `1 - share`
//!     (`fdi.partial_settle_loaded_s` for a rotor still seen turning its propeller at its
//!     speed, drawing current, of which the body alone says part of the force is left); on a
//!     motor declared partial already, a share at the whole force while its own readings
//!     still say it turns its propeller decides nothing (the deficit of its set's motors not
//!     declared yet lands on it).
//! - **Sensor fault**: a reading that says the motor is failing (current low, speed off, or a
//!   flat line) for `fdi.sensor_fault_confirmation_s` while the body says the rotor gives its
//!   thrust (its share, plus two standard deviations, below `fdi.body_ok_share`) and the other
//!   reading agrees with the command. Only the body can tell a wrong reading from a real loss,
//!   so no sensor verdict is given on a motor the body cannot see (asked for too little).
//! - **Telemetry lost**: no fresh sample for `fdi.telemetry_timeout_s`; reported once, the
//!   motor kept and judged on the body alone.

use octoftc_hal::MOTORS;

use super::isolation::{Isolation, SetFit};
use super::residual::MotorResidual;
use crate::fdi::{DetectionKind, FaultClass};

/// Thresholds of the decision stage (from [`crate::fdi::FdiConfig`]).
#[derive(Debug, Clone, Copy)]
pub struct DecisionSettings {
    pub suspect_z: f64,
    pub partial_corroboration_z: f64,
    pub corroborated_z: f64,
    pub current_gone_ratio: f64,
    pub loss_share_corroborated: f64,
    pub loss_share_body: f64,
    pub partial_min_share: f64,
    pub complete_share: f64,
    pub loss_confirmation_s: f64,
    pub partial_settle_s: f64,
    pub partial_settle_loaded_s: f64,
    pub body_ok_share: f64,
    pub sensor_fault_confirmation_s: f64,
    pub current_flatline_samples: u32,
    pub speed_flatline_samples: u32,
}

impl DecisionSettings {
    pub fn from_config(c: &crate::fdi::FdiConfig) -> Self {
        Self {
            suspect_z: c.suspect_z,
            partial_corroboration_z: c.partial_corroboration_z,
            corroborated_z: c.corroborated_z,
            current_gone_ratio: 1.0 - c.current_drop_ratio,
            loss_share_corroborated: c.loss_share_corroborated,
            loss_share_body: c.loss_share_body,
            partial_min_share: c.partial_min_share,
            complete_share: c.complete_share,
            loss_confirmation_s: c.loss_confirmation_s,
            partial_settle_s: c.partial_settle_s,
            partial_settle_loaded_s: c.partial_settle_loaded_s,
            body_ok_share: c.body_ok_share,
            sensor_fault_confirmation_s: c.sensor_fault_confirmation_s,
            current_flatline_samples: c.current_flatline_samples,
            speed_flatline_samples: c.speed_flatline_samples,
        }
    }
}

/// What the decision stage keeps of one motor.
#[derive(Debug, Clone, Copy)]
pub struct MotorVerdict {
    pub loss_for: f64,
    pub partial_for: f64,
    /// The share when the partial count started (it must settle).
    pub partial_ref: f64,
    pub current_fault_for: f64,
    pub speed_fault_for: f64,
    pub current_trusted: bool,
    pub rpm_trusted: bool,
    pub stale_reported: bool,
    pub failed_class: FaultClass,
    pub failed_at_s: f64,
    /// Which conditions held in the last step (diagnostics, [`flags`]).
    pub flags: u32,
}

/// Bits of [`MotorVerdict::flags`].
pub mod flags {
    pub const IN_BEST: u32 = 1;
    pub const JUDGED: u32 = 2;
    pub const BODY_SAYS_OK: u32 = 4;
    pub const SLOW: u32 = 8;
    pub const LOW: u32 = 16;
    pub const PAIR_OK: u32 = 32;
    pub const BODY_ALLOWED: u32 = 64;
    pub const LOWER: u32 = 128;
    pub const BODY_LOWER: u32 = 256;
    pub const WHOLE: u32 = 512;
    pub const COMPLETE: u32 = 1024;
    pub const PARTIAL: u32 = 2048;
}

impl Default for MotorVerdict {
    fn default() -> Self {
        Self {
            loss_for: 0.0,
            partial_for: 0.0,
            partial_ref: f64::NAN,
            current_fault_for: 0.0,
            speed_fault_for: 0.0,
            current_trusted: true,
            rpm_trusted: true,
            stale_reported: false,
            failed_class: FaultClass::RotorStopped,
            failed_at_s: f64::NEG_INFINITY,
            flags: 0,
        }
    }
}

/// One decision of a step, before it is written into the status.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Verdict {
    pub motor: usize,
    pub kind: DetectionKind,
    pub class: FaultClass,
    /// Effectiveness left (0 for a complete loss; the motor's present one for a sensor
    /// verdict).
    pub effectiveness: f64,
    /// The share of its force the body missed (NaN: not in the fit).
    pub share: f64,
}

/// Whether the motor's telemetry says it is failing (and so is a candidate of the isolation).
pub fn suspect(r: &MotorResidual, s: &DecisionSettings) -> bool {
    r.fresh
        && ((r.speed_known && (r.z_slow > s.suspect_z || r.z_fast > s.suspect_z))
            || (r.current_known && r.z_current_low > s.suspect_z)
            || r.current_flat >= s.current_flatline_samples
            || r.speed_flat >= s.speed_flatline_samples)
}

/// How strongly the telemetry says so (for ranking candidates).
pub fn suspicion(r: &MotorResidual) -> f64 {
    let mut z: f64 = 0.0;
    if r.speed_known {
        z = z.max(r.z_slow).max(r.z_fast);
    }
    if r.current_known {
        z = z.max(r.z_current_low);
    }
    z
}

/// The rotor turns `z` standard deviations slower than its slowest plausible model, and
/// slower than its bell alone would (a rotor that lost its propeller follows a falling command
/// faster than the model): it slows whatever its command.
pub fn rotor_slows(r: &MotorResidual, z: f64) -> bool {
    r.fresh && r.speed_known && r.z_slow >= z && r.z_below_bell >= z && !r.unloaded
}

/// The motor's own telemetry says it lost its thrust: slow, current low, or unloaded.
pub fn telemetry_says_lost(r: &MotorResidual, s: &DecisionSettings) -> bool {
    slow(r, s) || current_low(r, s)
}

fn slow(r: &MotorResidual, s: &DecisionSettings) -> bool {
    rotor_slows(r, s.corroborated_z)
}

/// The current says the thrust is lost: far below the band, or all but gone; or the rotor
/// turns faster than its fast hypothesis allows (a rotor that lost its propeller follows its
/// command with the bell's inertia alone, a seventh of the rotor's).
fn current_low(r: &MotorResidual, s: &DecisionSettings) -> bool {
    r.fresh
        && ((r.current_known && (r.z_current_low > s.corroborated_z || current_gone(r, s)))
            || (r.speed_known && r.unloaded))
}

/// The current is all but gone (the paper's 80 % drop): below that share of the least a
/// healthy motor could draw now. Measured against the band's low edge, not its middle: while
/// the command falls fast, one motor hypothesis brakes (regenerates) and a healthy ESC's
/// unsigned reading is then rightly 0; and not while the reading is `recovering` from such a
/// regeneration (the sensor's filtered current still climbing back from below 0).
fn current_gone(r: &MotorResidual, s: &DecisionSettings) -> bool {
    r.current_known && !r.recovering && r.current_a < s.current_gone_ratio * r.current_lo
}

/// Everything the decision stage reads of one step, per motor.
#[derive(Debug, Clone, Copy)]
pub struct MotorInputs<'a> {
    pub residual: &'a MotorResidual,
    /// Declared failed already.
    pub failed: bool,
    /// May be blamed by the body (healthy, asked for enough force).
    pub judged: bool,
    /// Declared effectiveness.
    pub effectiveness: f64,
}

/// The decision stage.
#[derive(Debug, Clone)]
pub struct Decision {
    pub s: DecisionSettings,
    pub motors: [MotorVerdict; MOTORS],
}

impl Decision {
    pub fn new(s: DecisionSettings) -> Self {
        Self {
            s,
            motors: [MotorVerdict::default(); MOTORS],
        }
    }

    /// One step. `body`: the body-only fit of the isolation's best set (each member's share
    /// as the body alone sees it); `body_allowed`: propeller-class losses the current does not
    /// corroborate may be declared (not while warming up after take-off, nor just after a
    /// decision); `pair_ok(i)`: the best set beats the one with motor i's partner in its place
    /// by `fdi.pair_margin` (or its pair evidence has built up). Appends the step's verdicts to `out`.
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        dt: f64,
        inputs: &[MotorInputs; MOTORS],
        iso: &Isolation,
        body: &SetFit,
        body_allowed: bool,
        pair_ok: &dyn Fn(usize) -> bool,
        out: &mut Vec<Verdict>,
    ) {
        let s = self.s;
        let rules = Rules {
            s,
            dt,
            iso,
            body,
            body_allowed,
            pair_ok,
        };
        // Members of the best set whose loss holds this step but is not confirmed yet: the
        // hypothesis is the set, so when one of them is confirmed the rest go with it (a
        // staggered reconfiguration, one motor of a symmetric set at a time, asks the others
        // for more while they give nothing).
        let mut pending: [Option<(FaultClass, f64)>; MOTORS] = [None; MOTORS];
        let mut set_confirmed = false;
        for i in 0..MOTORS {
            let inp = inputs[i];
            if inp.failed {
                continue;
            }
            let r = inp.residual;
            let v = &mut self.motors[i];
            rules.telemetry_lost(v, i, &inp, out);
            let m = MotorStep {
                i,
                inp,
                r,
                is_slow: slow(r, &s),
                is_low: current_low(r, &s),
                in_best: iso.alarm.then(|| iso.best.share_of(i)).flatten(),
            };
            // Thrust loss.
            let mut loss = rules.thrust_loss(v, &m);
            // A motor declared partial whose own speed says it has all but stopped lost the
            // rest of its thrust too. The body need not show it: the declared share already
            // explains most of the deficit, and the refinement never reaches zero.
            if inp.effectiveness < 1.0 && rules.stopped(v, &m) {
                loss.complete = true;
            }
            let Loss {
                complete, share, ..
            } = loss;
            v.loss_for = if complete { v.loss_for + dt } else { 0.0 };
            let class = loss_class(r, m.is_slow, &s);
            if complete && v.loss_for < s.loss_confirmation_s {
                pending[i] = Some((class, share));
            }
            if complete && v.loss_for >= s.loss_confirmation_s {
                set_confirmed = true;
                out.push(Verdict {
                    motor: i,
                    kind: DetectionKind::Failed,
                    class,
                    effectiveness: 0.0,
                    share,
                });
                v.partial_for = 0.0;
                continue;
            }
            if rules.partial_loss(v, &m, loss, class, out) {
                continue;
            }
            rules.sensor_faults(v, &m, out);
        }
        if set_confirmed {
            self.declare_the_rest_of_the_set(&pending, out);
        }
    }

    /// The set's rule: once one member's loss is confirmed, the members whose loss held this
    /// step but was not confirmed yet are declared with it (unless decided on this step).
    fn declare_the_rest_of_the_set(
        &mut self,
        pending: &[Option<(FaultClass, f64)>; MOTORS],
        out: &mut Vec<Verdict>,
    ) {
        let first = out.len();
        for (i, p) in pending.iter().enumerate() {
            if let Some((class, share)) = *p {
                if out[..first].iter().any(|v| v.motor == i) {
                    continue;
                }
                self.motors[i].partial_for = 0.0;
                out.push(Verdict {
                    motor: i,
                    kind: DetectionKind::Failed,
                    class,
                    effectiveness: 0.0,
                    share,
                });
            }
        }
    }

    /// Forgets motor `i`'s running counts (after a decision on it).
    pub fn restart_counts_of(&mut self, i: usize) {
        let v = &mut self.motors[i];
        v.loss_for = 0.0;
        v.partial_for = 0.0;
        v.partial_ref = f64::NAN;
    }
}

/// Class of a loss: a rotor that turns suspectly slower than its model is slowing (a stop or
/// brake not yet corroborated: its current went first); a lost propeller's rotor is on the
/// fast side (unloaded, it follows its command with the bell's inertia alone).
fn loss_class(r: &MotorResidual, is_slow: bool, s: &DecisionSettings) -> FaultClass {
    if is_slow || (r.fresh && r.speed_known && r.z_slow >= s.suspect_z && r.z_slow > r.z_fast) {
        FaultClass::RotorStopped
    } else if r.fresh && r.speed_known {
        FaultClass::PropLoss
    } else {
        FaultClass::ThrustLoss
    }
}

/// What the rules of one step read for every motor.
struct Rules<'a> {
    s: DecisionSettings,
    dt: f64,
    iso: &'a Isolation,
    body: &'a SetFit,
    body_allowed: bool,
    pair_ok: &'a dyn Fn(usize) -> bool,
}

/// What the rules read of one motor in one step.
struct MotorStep<'a> {
    i: usize,
    inp: MotorInputs<'a>,
    r: &'a MotorResidual,
    /// Its telemetry says the rotor slows whatever its command ([`slow`]).
    is_slow: bool,
    /// Its current says the thrust is lost ([`current_low`]).
    is_low: bool,
    /// Its share and standard deviation in the best set, while the alarm is open.
    in_best: Option<(f64, f64)>,
}

/// A member of the best set as the fits see it.
#[derive(Debug, Clone, Copy)]
struct MemberFit {
    /// Its fitted share.
    theta: f64,
    /// The share less two standard deviations.
    lower: f64,
    /// The body-only fit's share less two standard deviations.
    body_lower: f64,
    /// The body alone cannot explain what is missing with this set.
    set_short: bool,
}

/// The thrust-loss rule's outcome for one motor in one step.
#[derive(Debug, Clone, Copy)]
struct Loss {
    complete: bool,
    partial: bool,
    /// Its fitted shares say a partial loss (body and fit, less two standard deviations),
    /// whatever the pair and the telemetry say yet: the estimate's settling is timed from
    /// here, alongside the other conditions rather than after them.
    settling: bool,
    /// Its share in the best set (NaN: not in it).
    share: f64,
    /// The body alone says less than the whole force is missing (its fit less than
    /// `fdi.complete_share` by two standard deviations): not a propeller lost.
    body_partial: bool,
}

impl Rules<'_> {
    /// Telemetry lost: said once per outage.
    fn telemetry_lost(
        &self,
        v: &mut MotorVerdict,
        i: usize,
        inp: &MotorInputs,
        out: &mut Vec<Verdict>,
    ) {
        let r = inp.residual;
        if !r.fresh {
            if !v.stale_reported {
                v.stale_reported = true;
                out.push(Verdict {
                    motor: i,
                    kind: DetectionKind::TelemetryLost,
                    class: FaultClass::TelemetryLost,
                    effectiveness: inp.effectiveness,
                    share: f64::NAN,
                });
            }
        } else {
            v.stale_reported = false;
        }
    }

    /// The rotor is stopping, by its own trusted readings: slower than its slowest model, and
    /// either with no more than `1 - fdi.complete_share` of its modelled thrust left or drawing
    /// all but no current (an unpowered rotor coasting down; a damaged propeller draws its
    /// share of the drag current and turns faster, not slower).
    fn stopped(&self, v: &MotorVerdict, m: &MotorStep) -> bool {
        let r = m.r;
        v.rpm_trusted
            && r.fresh
            && r.speed_known
            && m.is_slow
            && (r.speed_share >= self.s.complete_share
                || (v.current_trusted && current_gone(r, &self.s)))
    }

    /// Thrust loss of a member of the best set: whether it holds this step, complete or
    /// partial, and the conditions that held (into `v.flags`).
    fn thrust_loss(&self, v: &mut MotorVerdict, m: &MotorStep) -> Loss {
        let s = &self.s;
        let mut complete = false;
        let mut partial = false;
        let mut settling = false;
        let mut share = f64::NAN;
        let mut body_partial = false;
        if let Some((theta, sd)) = m.in_best {
            share = theta;
            let lower = theta - 2.0 * sd;
            // The body alone must not say the thrust is there (a wrong reading); for a
            // propeller loss it must itself show the thrust missing (the telemetry says
            // which motor, the body how much).
            let (tb, sb) = self.body.share_of(m.i).unwrap_or((f64::NAN, f64::NAN));
            // The body alone cannot explain what is missing with this set: some motor is
            // left out of it, and the body alone cannot say this one is in.
            let set_short = self
                .body
                .saturated
                .iter()
                .take(self.body.set.len)
                .any(|s| *s);
            let body_says_ok = tb + 2.0 * sb < s.body_ok_share;
            body_partial = tb + 2.0 * sb < s.complete_share;
            let body_lower = tb - 2.0 * sb;
            let mut f = flags::IN_BEST;
            f |= if m.inp.judged { flags::JUDGED } else { 0 };
            f |= if body_says_ok { flags::BODY_SAYS_OK } else { 0 };
            f |= if m.is_slow { flags::SLOW } else { 0 };
            f |= if m.is_low { flags::LOW } else { 0 };
            f |= if self.body_allowed {
                flags::BODY_ALLOWED
            } else {
                0
            };
            if m.inp.judged && !body_says_ok {
                if m.is_slow {
                    complete = lower >= s.loss_share_corroborated;
                    f |= if complete { flags::LOWER } else { 0 };
                } else {
                    let fit = MemberFit {
                        theta,
                        lower,
                        body_lower,
                        set_short,
                    };
                    let (c, p, pf) = self.propeller_loss(v, m, fit);
                    complete = c;
                    partial = p;
                    settling =
                        fit.lower >= s.partial_min_share && fit.body_lower >= s.partial_min_share;
                    f |= pf;
                }
            }
            f |= if complete { flags::COMPLETE } else { 0 };
            f |= if partial { flags::PARTIAL } else { 0 };
            v.flags = f;
        } else {
            v.flags = 0;
        }
        Loss {
            complete,
            partial,
            settling,
            share,
            body_partial,
        }
    }

    /// Thrust loss of a member whose rotor does not slow (a propeller's class): complete,
    /// partial, and the flags of the conditions that held.
    fn propeller_loss(&self, v: &MotorVerdict, m: &MotorStep, fit: MemberFit) -> (bool, bool, u32) {
        let s = &self.s;
        let r = m.r;
        let mut complete = false;
        let mut partial = false;
        let mut f = 0;
        let paired = (self.pair_ok)(m.i);
        f |= if paired { flags::PAIR_OK } else { 0 };
        // On the body alone only for a motor whose own telemetry cannot speak
        // (none fresh, or both readings declared faulty): one that can must
        // say so itself (a symmetric set leaves the body only a thrust
        // deficit any four motors could explain).
        let mute = !r.fresh || (!v.current_trusted && !v.rpm_trusted);
        // A damaged propeller's current falls by its share of the drag
        // current only: a smaller drop than a lost one's says it too.
        // It corroborates a loss the body has placed on this motor and not on its partner:
        // the healthy hypothesis is already rejected by the body, so the reading need only
        // lie clearly below the band (`fdi.partial_corroboration_z`), not raise suspicion
        // alone (`fdi.suspect_z`).
        let current_says_partial = r.fresh
            && v.current_trusted
            && r.current_known
            && r.z_current_low >= s.partial_corroboration_z;
        if paired && (self.body_allowed || m.is_low) {
            let floor = if m.is_low {
                s.loss_share_corroborated
            } else {
                s.loss_share_body
            };
            // Complete: the body says so and the rotor has not been seen to
            // turn as a loaded one does (a damaged propeller still loads it),
            // or it runs unloaded, or its current is all but gone (the paper's
            // 80 % drop: a damaged propeller still draws its share of the drag
            // current).
            let whole =
                (fit.theta >= s.complete_share && !r.loaded) || r.unloaded || current_gone(r, s);
            f |= if fit.lower >= floor { flags::LOWER } else { 0 };
            f |= if fit.body_lower >= s.partial_min_share {
                flags::BODY_LOWER
            } else {
                0
            };
            f |= if whole { flags::WHOLE } else { 0 };
            let own_say = m.is_low || (mute && !fit.set_short);
            complete =
                own_say && fit.lower >= floor && fit.body_lower >= s.partial_min_share && whole;
            partial = !complete
                && (m.is_low || current_says_partial || (mute && !fit.set_short))
                && fit.lower >= s.partial_min_share
                && fit.body_lower >= s.partial_min_share;
        }
        (complete, partial, f)
    }

    /// Partial loss: a share below the complete one that has settled for
    /// `fdi.partial_settle_s` is declared once the loss holds (complete if it settled at the
    /// whole force). The settling is timed while the fits say a loss, so that it runs alongside
    /// the pair's and the telemetry's evidence. True when a verdict was given.
    fn partial_loss(
        &self,
        v: &mut MotorVerdict,
        m: &MotorStep,
        loss: Loss,
        class: FaultClass,
        out: &mut Vec<Verdict>,
    ) -> bool {
        let s = &self.s;
        let share = loss.share;
        // (A partial loss holds only where the shares say one: `partial` implies `settling`.)
        if loss.settling {
            // Partial if it settles below the complete share, complete if at or above it: a
            // share that crosses it has not settled into either.
            let crossed = (share >= s.complete_share) != (v.partial_ref >= s.complete_share);
            if !v.partial_ref.is_finite() || (share - v.partial_ref).abs() > 0.1 || crossed {
                v.partial_ref = share;
                v.partial_for = 0.0;
            }
            v.partial_for += self.dt;
            // A rotor seen turning its propeller at its speed (not behind its slowest model,
            // as an unpowered one coasting down soon is), of which the body alone says part
            // of the force is left, has a damaged one: its share need not wait out a lost
            // propeller's rise to the whole (the fit's current rows lag the body).
            let damaged =
                m.r.loaded && m.r.z_slow <= 0.0 && loss.body_partial && !current_gone(m.r, s);
            let settle = if damaged {
                s.partial_settle_loaded_s
            } else {
                s.partial_settle_s
            };
            if loss.partial && v.partial_for >= settle {
                v.partial_for = 0.0;
                v.partial_ref = f64::NAN;

                // A loss that settles at the whole force is a complete one. On a motor
                // declared partial already whose rotor is still seen turning its propeller
                // (loaded, not unloaded, drawing its current), the body's share is more than
                // its own: the deficit of its set's motors not declared yet lands on it, and
                // nothing is decided until they are or its own readings say the propeller is
                // gone (its refinement follows its current meanwhile). A motor not declared
                // yet is declared failed, as a lost propeller is: a propeller held at a small
                // effectiveness could never be told from one lost.
                let whole = share >= s.complete_share;
                let own_whole = !m.r.loaded || m.r.unloaded || current_gone(m.r, s);
                if whole && !own_whole && m.inp.effectiveness < 1.0 {
                    return false;
                }
                let left = (m.inp.effectiveness * (1.0 - share)).clamp(0.0, 1.0);
                out.push(Verdict {
                    motor: m.i,
                    kind: if whole {
                        DetectionKind::Failed
                    } else {
                        DetectionKind::Partial
                    },
                    class: if whole { class } else { FaultClass::Partial },
                    effectiveness: if whole { 0.0 } else { left },
                    share,
                });
                return true;
            }
        } else {
            v.partial_for = 0.0;
            v.partial_ref = f64::NAN;
        }
        false
    }

    /// Sensor faults: a reading says failing, the body says the thrust is there.
    fn sensor_faults(&self, v: &mut MotorVerdict, m: &MotorStep, out: &mut Vec<Verdict>) {
        let s = &self.s;
        let (r, inp, dt) = (m.r, &m.inp, self.dt);
        let (single, single_sd) = self.iso.single[m.i];
        // On the body's motion alone (the best set's fit without the telemetry rows): a
        // reading that says failing pulls the fit with its own row towards a loss, and must
        // not be what vouches against itself.
        let body_ok = inp.judged
            && single.is_finite()
            && single + 2.0 * single_sd < s.body_ok_share
            && (m.in_best.is_none()
                || self
                    .body
                    .share_of(m.i)
                    .is_none_or(|(tb, sb)| tb + 2.0 * sb < s.body_ok_share));
        let current_says = v.current_trusted
            && r.fresh
            && ((r.current_known && r.z_current_low > s.corroborated_z)
                || r.current_flat >= s.current_flatline_samples);
        let speed_says = v.rpm_trusted
            && r.fresh
            && ((r.speed_known && (r.z_slow > s.corroborated_z || r.z_fast > s.corroborated_z))
                || r.speed_flat >= s.speed_flatline_samples);
        v.current_fault_for = if r.regenerating && !current_says {
            v.current_fault_for
        } else if current_says && body_ok && !m.is_slow {
            v.current_fault_for + dt
        } else {
            0.0
        };
        v.speed_fault_for = if speed_says && body_ok && !m.is_low {
            v.speed_fault_for + dt
        } else {
            0.0
        };
        if v.current_fault_for >= s.sensor_fault_confirmation_s && v.current_fault_for > 0.0 {
            v.current_trusted = false;
            v.current_fault_for = 0.0;
            out.push(Verdict {
                motor: m.i,
                kind: DetectionKind::CurrentSensorFault,
                class: FaultClass::CurrentSensorFault,
                effectiveness: inp.effectiveness,
                share: single,
            });
        } else if v.speed_fault_for >= s.sensor_fault_confirmation_s && v.speed_fault_for > 0.0 {
            v.rpm_trusted = false;
            v.speed_fault_for = 0.0;
            out.push(Verdict {
                motor: m.i,
                kind: DetectionKind::RpmSensorFault,
                class: FaultClass::RpmSensorFault,
                effectiveness: inp.effectiveness,
                share: single,
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::isolation::MotorSet;
    use super::*;
    use crate::fdi::FdiConfig;

    const DT: f64 = 0.004;

    fn settings() -> DecisionSettings {
        DecisionSettings::from_config(&FdiConfig::default())
    }

    /// A motor whose fresh telemetry agrees with its model: speed and current known, nothing
    /// off.
    fn healthy() -> MotorResidual {
        MotorResidual {
            fresh: true,
            new_sample: true,
            speed_known: true,
            current_known: true,
            current_ratio: 1.0,
            ..Default::default()
        }
    }

    /// A rotor turning `z` standard deviations below its slowest model and below its bell.
    fn slowing(z: f64) -> MotorResidual {
        MotorResidual {
            z_slow: z,
            z_below_bell: z,
            ..healthy()
        }
    }

    /// An isolation whose alarm is open with `members` lost by the shares given (standard
    /// deviation `sd`), and each motor alone fitted `single`.
    fn isolation(members: &[(usize, f64)], sd: f64, single: f64) -> (Isolation, SetFit) {
        let mut set = MotorSet::default();
        let mut fit = SetFit::default();
        for (k, (m, th)) in members.iter().enumerate() {
            set.motors[k] = *m;
            fit.theta[k] = *th;
            fit.theta_std[k] = sd;
        }
        set.len = members.len();
        fit.set = set;
        let iso = Isolation {
            alarm: !members.is_empty(),
            best: fit,
            single: [(single, sd); MOTORS],
            current_share: [f64::NAN; MOTORS],
            ..Default::default()
        };
        (iso, fit)
    }

    fn inputs<'a>(
        r: &'a [MotorResidual; MOTORS],
        failed: &[bool; MOTORS],
    ) -> [MotorInputs<'a>; MOTORS] {
        std::array::from_fn(|i| MotorInputs {
            residual: &r[i],
            failed: failed[i],
            judged: true,
            effectiveness: if failed[i] { 0.0 } else { 1.0 },
        })
    }

    /// The decision stage with the failed mask the detector keeps.
    struct Harness {
        d: Decision,
        failed: [bool; MOTORS],
    }

    impl Harness {
        fn new(s: DecisionSettings) -> Self {
            Self {
                d: Decision::new(s),
                failed: [false; MOTORS],
            }
        }

        /// Runs `steps` steps of the same evidence, marking the motors declared failed as
        /// the detector does; the verdicts of each step.
        fn run(
            &mut self,
            r: &[MotorResidual; MOTORS],
            iso: &Isolation,
            body: &SetFit,
            steps: usize,
        ) -> Vec<Vec<Verdict>> {
            (0..steps)
                .map(|_| {
                    let mut out = Vec::new();
                    let inp = inputs(r, &self.failed);
                    self.d
                        .update(DT, &inp, iso, body, true, &|_| true, &mut out);
                    for v in &out {
                        if v.kind == DetectionKind::Failed {
                            self.failed[v.motor] = true;
                        }
                    }
                    out
                })
                .collect()
        }

        /// Every verdict of `run`, in order.
        fn decided(
            &mut self,
            r: &[MotorResidual; MOTORS],
            iso: &Isolation,
            body: &SetFit,
            steps: usize,
        ) -> Vec<Verdict> {
            self.run(r, iso, body, steps)
                .into_iter()
                .flatten()
                .collect()
        }
    }

    /// One step of the decision stage with the pair test's answer `paired` for every motor.
    fn step_paired(
        d: &mut Decision,
        r: &[MotorResidual; MOTORS],
        iso: &Isolation,
        body: &SetFit,
        paired: bool,
    ) -> Vec<Verdict> {
        let mut out = Vec::new();
        let inp = inputs(r, &[false; MOTORS]);
        d.update(DT, &inp, iso, body, true, &|_| paired, &mut out);
        out
    }

    #[test]
    fn a_reading_recovering_from_regeneration_is_not_a_current_gone() {
        // All but 0 against a band floor of 2 A: gone (below the 80 % drop), unless the model
        // regenerated within the sensor's time constant (the reading may still be climbing
        // back from below 0).
        let s = DecisionSettings::from_config(&FdiConfig::default());
        let mut r = MotorResidual {
            current_known: true,
            current_a: 0.05,
            current_lo: 2.0,
            current_hi: 3.0,
            ..MotorResidual::default()
        };
        assert!(current_gone(&r, &s));
        r.recovering = true;
        assert!(!current_gone(&r, &s));
        // A reading of its share of the drag current is not gone either way.
        r.recovering = false;
        r.current_a = 1.2;
        assert!(!current_gone(&r, &s));
    }

    #[test]
    fn a_motor_declared_partial_whose_rotor_stops_is_declared_failed() {
        let s = settings();
        let mut d = Decision::new(s);
        // Motor 3 declared at 0.4 (the body's deficit explained, no alarm open): its rotor now
        // turns at a twentieth of its modelled speed, far below the band.
        let mut r = [healthy(); MOTORS];
        r[2] = MotorResidual {
            speed_share: 1.0 - 0.05 * 0.05,
            current_a: 4.0,
            current_lo: 5.0,
            ..slowing(40.0)
        };
        let (iso, body) = isolation(&[], 0.05, 0.0);
        let run = |d: &mut Decision, r: &[MotorResidual; MOTORS], steps: usize| {
            let mut out: Vec<Verdict> = Vec::new();
            for _ in 0..steps {
                // Declared failed as the detector marks it.
                let failed = out.iter().any(|v| v.kind == DetectionKind::Failed);
                let inp: [MotorInputs; MOTORS] = std::array::from_fn(|i| MotorInputs {
                    residual: &r[i],
                    failed: i == 2 && failed,
                    judged: true,
                    effectiveness: if i == 2 { 0.4 } else { 1.0 },
                });
                d.update(DT, &inp, &iso, &body, true, &|_| true, &mut out);
            }
            out
        };
        let steps = (s.loss_confirmation_s / DT).ceil() as usize + 1;
        let out = run(&mut d, &r, steps);
        assert_eq!(out.len(), 1, "{out:?}");
        assert_eq!((out[0].motor, out[0].kind), (2, DetectionKind::Failed));
        assert_eq!(out[0].class, FaultClass::RotorStopped);
        // Turning at 60 % of its modelled speed (64 % of the thrust gone) and drawing a
        // loaded current: still partial.
        let mut d = Decision::new(s);
        r[2].speed_share = 1.0 - 0.6 * 0.6;
        r[2].current_a = 0.8 * r[2].current_lo;
        assert!(r[2].current_a > s.current_gone_ratio * r[2].current_lo);
        assert!(run(&mut d, &r, 10 * steps).is_empty());
        // The same speed with its current all but gone: coasting unpowered, failed.
        let mut d = Decision::new(s);
        r[2].current_a = 0.5 * s.current_gone_ratio * r[2].current_lo;
        let out = run(&mut d, &r, steps);
        assert_eq!(
            (out.len(), out[0].kind),
            (1, DetectionKind::Failed),
            "{out:?}"
        );
    }

    /// A propeller damaged by half: speed as commanded, the current `z` standard deviations
    /// below its band (the body says half the force is missing).
    fn damaged(z: f64) -> MotorResidual {
        MotorResidual {
            z_current_low: z,
            current_ratio: 0.8,
            current_a: 4.0,
            current_lo: 5.0,
            ..healthy()
        }
    }

    #[test]
    fn a_partial_loss_whose_share_settled_before_its_pair_was_told_is_declared_when_it_is() {
        let s = settings();
        let mut r = [healthy(); MOTORS];
        // Three standard deviations below the band: corroborates (2) without being
        // suspect alone (4).
        r[5] = damaged(3.0);
        assert!(s.partial_corroboration_z < 3.0 && 3.0 < s.suspect_z);
        let (iso, body) = isolation(&[(5, 0.5)], 0.05, 0.5);
        let mut d = Decision::new(s);
        // The share holds at 0.5 for longer than the settling time while the pair test has
        // not told motor 6 from motor 5 yet: nothing is declared.
        let settle = (s.partial_settle_s / DT).ceil() as usize + 2;
        for _ in 0..settle {
            assert!(step_paired(&mut d, &r, &iso, &body, false).is_empty());
        }
        // The step it is told, the settled share is declared.
        let out = step_paired(&mut d, &r, &iso, &body, true);
        assert_eq!(out.len(), 1, "{out:?}");
        assert_eq!((out[0].motor, out[0].kind), (5, DetectionKind::Partial));
        assert!((out[0].effectiveness - 0.5).abs() < 1e-9);
    }

    /// The verdicts of `steps` steps of the same evidence with every pair told.
    fn verdicts_over(
        d: &mut Decision,
        r: &[MotorResidual; MOTORS],
        iso: &Isolation,
        body: &SetFit,
        steps: usize,
    ) -> Vec<(usize, Verdict)> {
        (0..steps)
            .flat_map(|k| {
                step_paired(d, r, iso, body, true)
                    .into_iter()
                    .map(move |v| (k, v))
            })
            .collect()
    }

    /// Motor 6 with its current corroborating a loss and its speed test saying loaded, and
    /// the body putting all of its force missing.
    fn loaded_with_whole_share() -> ([MotorResidual; MOTORS], Isolation, SetFit) {
        let mut r = [healthy(); MOTORS];
        r[5] = damaged(3.0);
        r[5].loaded = true;
        let (iso, body) = isolation(&[(5, 1.0)], 0.02, 1.0);
        (r, iso, body)
    }

    #[test]
    fn a_whole_share_on_a_motor_not_declared_yet_is_a_lost_propeller_even_seen_loaded() {
        // Its speed test restarted at the alarm: a propeller held at 0.15 could never be told
        // from one lost, so it is declared failed.
        let (r, iso, body) = loaded_with_whole_share();
        let mut d = Decision::new(settings());
        let out = verdicts_over(&mut d, &r, &iso, &body, 100);
        assert!(!out.is_empty(), "declared");
        let (_, v) = out[0];
        assert_eq!(
            (v.motor, v.kind, v.class),
            (5, DetectionKind::Failed, FaultClass::PropLoss)
        );
    }

    #[test]
    fn a_motor_declared_partial_and_still_loaded_is_not_declared_failed_on_a_whole_share() {
        // Declared at 0.56 left; the set's fit now puts the whole of what is left missing.
        let (r, iso, body) = loaded_with_whole_share();
        let mut d = Decision::new(settings());
        let mut out = Vec::new();
        for _ in 0..100 {
            let inp: [MotorInputs; MOTORS] = std::array::from_fn(|i| MotorInputs {
                residual: &r[i],
                failed: false,
                judged: true,
                effectiveness: if i == 5 { 0.56 } else { 1.0 },
            });
            d.update(DT, &inp, &iso, &body, true, &|_| true, &mut out);
        }
        assert!(out.is_empty(), "{out:?}");
    }

    #[test]
    fn a_damaged_propeller_seen_loaded_is_declared_after_the_short_settling() {
        let s = settings();
        assert!(s.partial_settle_loaded_s < s.partial_settle_s);
        let mut r = [healthy(); MOTORS];
        r[5] = damaged(3.0);
        let (iso, body) = isolation(&[(5, 0.5)], 0.05, 0.5);
        // Its speed says nothing of its load: the share must hold for `partial_settle_s`.
        let mut d = Decision::new(s);
        let (k, v) = verdicts_over(&mut d, &r, &iso, &body, 100)[0];
        assert_eq!(v.kind, DetectionKind::Partial);
        // Steps of DT summed up to the settling time (within one step of rounding).
        let settle = |t: f64, k: usize| (k + 1) as f64 * DT >= t - 1e-9 && (k as f64) * DT < t;
        assert!(settle(s.partial_settle_s, k), "declared at step {k}");
        // Seen loaded: `partial_settle_loaded_s`.
        r[5].loaded = true;
        let mut d = Decision::new(s);
        let (k, v) = verdicts_over(&mut d, &r, &iso, &body, 100)[0];
        assert_eq!(v.kind, DetectionKind::Partial);
        assert!(settle(s.partial_settle_loaded_s, k), "declared at step {k}");
    }

    #[test]
    fn a_current_within_two_sigma_of_its_band_does_not_corroborate_a_partial_loss() {
        let s = settings();
        let mut r = [healthy(); MOTORS];
        r[5] = damaged(1.5);
        let (iso, body) = isolation(&[(5, 0.5)], 0.05, 0.5);
        let mut d = Decision::new(s);
        for _ in 0..100 {
            assert!(step_paired(&mut d, &r, &iso, &body, true).is_empty());
        }
    }

    #[test]
    fn a_share_that_crosses_the_complete_share_settles_again_before_a_partial_is_declared() {
        let s = settings();
        let mut r = [healthy(); MOTORS];
        r[5] = damaged(3.0);
        // Still loaded (a damaged propeller, not a lost one): a share at 0.9 is no complete
        // loss yet.
        r[5].loaded = true;
        let (iso_hi, body_hi) = isolation(&[(5, 0.9)], 0.02, 0.9);
        let (iso_lo, body_lo) = isolation(&[(5, 0.82)], 0.02, 0.82);
        let mut d = Decision::new(s);
        // (The body alone does not leave part of the force: the full settling applies.)
        let settle = (s.partial_settle_s / DT).ceil() as usize;
        // 0.9 held for most of the settling time, then 0.82 (within 0.1 of it, but on the
        // partial side): the settling starts again there.
        let hi = settle - 3;
        for _ in 0..hi {
            assert!(step_paired(&mut d, &r, &iso_hi, &body_hi, true).is_empty());
        }
        let mut first = None;
        for k in 0..2 * settle {
            let out = step_paired(&mut d, &r, &iso_lo, &body_lo, true);
            if !out.is_empty() && first.is_none() {
                first = Some(k);
                assert_eq!(out[0].kind, DetectionKind::Partial, "{out:?}");
            }
        }
        let k = first.expect("declared");
        assert!(
            k + 1 >= settle,
            "declared {} steps after the crossing",
            k + 1
        );
    }

    #[test]
    fn a_zero_current_is_a_sensor_fault_when_the_body_alone_says_the_thrust_is_there() {
        let s = settings();
        let mut r = [healthy(); MOTORS];
        // The reading is 0: its own row pulls the set's fit to 0.9 lost, the body alone
        // fits 0 +- 0.05.
        r[5] = MotorResidual {
            z_current_low: 20.0,
            current_ratio: 0.0,
            current_a: 0.0,
            current_lo: 6.0,
            ..healthy()
        };
        let (iso, _) = isolation(&[(5, 0.9)], 0.05, 0.0);
        let (_, body) = isolation(&[(5, 0.0)], 0.05, 0.0);
        let mut d = Decision::new(s);
        let steps = (s.sensor_fault_confirmation_s / DT).ceil() as usize + 2;
        let out: Vec<Verdict> = (0..steps)
            .flat_map(|_| step_paired(&mut d, &r, &iso, &body, true))
            .collect();
        assert_eq!(out.len(), 1, "{out:?}");
        assert_eq!(
            (out[0].motor, out[0].kind),
            (5, DetectionKind::CurrentSensorFault)
        );
    }

    #[test]
    fn a_slowing_rotor_the_body_misses_is_a_stopped_rotor_after_the_confirmation() {
        let s = settings();
        let mut r = [healthy(); MOTORS];
        r[5] = slowing(2.0 * s.corroborated_z);
        // The body misses 60 % of motor 6's force, +-5 %: 0.5 above the 0.3 floor.
        let (iso, body) = isolation(&[(5, 0.6)], 0.05, 0.6);
        let mut d = Harness::new(s);
        let steps = (s.loss_confirmation_s / DT).ceil() as usize + 1;
        let out = d.run(&r, &iso, &body, steps);
        let decided: Vec<_> = out.iter().flatten().collect();
        assert_eq!(decided.len(), 1, "{decided:?}");
        assert_eq!(decided[0].motor, 5);
        assert_eq!(decided[0].kind, DetectionKind::Failed);
        assert_eq!(decided[0].class, FaultClass::RotorStopped);
        // Not before the confirmation time has passed.
        let first = out.iter().position(|v| !v.is_empty()).unwrap();
        assert!((first + 1) as f64 * DT >= s.loss_confirmation_s);
    }

    #[test]
    fn a_slow_reading_the_body_does_not_confirm_is_no_thrust_loss() {
        // The same slow reading with the body seeing motor 6's thrust all there (share 0 +-
        // 2 %): no loss; after the sensor confirmation time, an rpm sensor fault.
        let s = settings();
        let mut r = [healthy(); MOTORS];
        r[5] = slowing(2.0 * s.corroborated_z);
        let (iso, body) = isolation(&[], 0.02, 0.0);
        let mut d = Harness::new(s);
        let steps = (s.sensor_fault_confirmation_s / DT).ceil() as usize + 2;
        let decided = d.decided(&r, &iso, &body, steps);
        assert_eq!(decided.len(), 1, "{decided:?}");
        assert_eq!(decided[0].kind, DetectionKind::RpmSensorFault);
        assert_eq!(decided[0].effectiveness, 1.0, "the motor is kept");
    }

    #[test]
    fn a_dead_current_sensor_on_a_rotor_giving_its_thrust_is_a_sensor_fault() {
        let s = settings();
        let mut r = [healthy(); MOTORS];
        r[2] = MotorResidual {
            current_ratio: 0.0,
            z_current_low: 3.0 * s.corroborated_z,
            ..healthy()
        };
        let (iso, body) = isolation(&[], 0.02, 0.01);
        let mut d = Harness::new(s);
        let steps = (s.sensor_fault_confirmation_s / DT).ceil() as usize + 2;
        let decided = d.decided(&r, &iso, &body, steps);
        assert_eq!(decided.len(), 1, "{decided:?}");
        assert_eq!(decided[0].motor, 2);
        assert_eq!(decided[0].kind, DetectionKind::CurrentSensorFault);
    }

    #[test]
    fn a_zero_current_is_gone_only_when_no_motor_hypothesis_brakes() {
        let s = settings();
        // The command fell fast: the slow hypothesis brakes (its unsigned band reaches 0), the
        // fast one has settled on 3 A. A healthy ESC reads 0 while braking: no evidence.
        let braking = MotorResidual {
            current_a: 0.0,
            current_lo: 0.0,
            current_hi: 3.0,
            current_ratio: 0.0,
            ..healthy()
        };
        assert!(!current_low(&braking, &s));
        // Both hypotheses draw at least 2 A: a reading of a tenth of that is the 80 % drop.
        let gone = MotorResidual {
            current_a: 0.2,
            current_lo: 2.0,
            current_hi: 3.0,
            current_ratio: 0.08,
            ..healthy()
        };
        assert!(current_low(&gone, &s));
    }

    #[test]
    fn the_members_of_a_set_are_declared_together() {
        // Four top rotors lost at once; three slow already, the fourth's evidence one step
        // younger. When the first three are confirmed the fourth goes with them.
        let s = settings();
        let mut r = [healthy(); MOTORS];
        for i in [1, 3, 5, 7] {
            r[i] = slowing(2.0 * s.corroborated_z);
        }
        let set = [(1, 0.7), (3, 0.7), (5, 0.7), (7, 0.7)];
        let (iso, body) = isolation(&set, 0.05, 0.7);
        let mut d = Harness::new(s);
        // Motor 8's evidence starts a step later.
        let mut late = r;
        late[7] = healthy();
        let mut out = d.run(&late, &iso, &body, 1);
        let steps = (s.loss_confirmation_s / DT).ceil() as usize + 1;
        out.extend(d.run(&r, &iso, &body, steps));
        let step_of = |m: usize| out.iter().position(|v| v.iter().any(|x| x.motor == m));
        let first = step_of(1).expect("motor 2 declared");
        for m in [3, 5, 7] {
            assert_eq!(step_of(m), Some(first), "motor {} with the others", m + 1);
        }
        assert_eq!(out.iter().flatten().count(), 4);
    }

    #[test]
    fn a_propeller_candidate_whose_telemetry_says_nothing_is_not_declared_on_the_body_alone() {
        // The body misses a symmetric set's thrust that any four motors could explain; the
        // candidates' speeds and currents are as commanded: no complete loss.
        let s = settings();
        let r = [healthy(); MOTORS];
        let set = [(0, 1.0), (2, 1.0), (4, 1.0), (6, 1.0)];
        let (iso, body) = isolation(&set, 0.05, 1.0);
        let mut d = Harness::new(s);
        let decided: Vec<_> = d
            .run(&r, &iso, &body, 50)
            .into_iter()
            .flatten()
            .filter(|v| v.kind == DetectionKind::Failed)
            .collect();
        assert!(decided.is_empty(), "{decided:?}");
    }

    #[test]
    fn lost_telemetry_is_reported_once_per_outage() {
        let s = settings();
        let mut r = [healthy(); MOTORS];
        r[4].fresh = false;
        let (iso, body) = isolation(&[], 0.02, 0.0);
        let mut d = Harness::new(s);
        let decided: Vec<_> = d.run(&r, &iso, &body, 20).into_iter().flatten().collect();
        assert_eq!(decided.len(), 1, "{decided:?}");
        assert_eq!(decided[0].kind, DetectionKind::TelemetryLost);
        assert_eq!(decided[0].motor, 4);
    }
}
