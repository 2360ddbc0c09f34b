//! Behaviour of the fused FDI (`--fdi fused`, the default) in closed loop: the controller flies
//! the simulator's realistic world (plant drawn per seed, sensor biases, vibration, telemetry
//! latency and dropouts, wind and gusts); the detector knows only the nominal airframe.
//! Thresholds were tuned on seeds 1001-1040 (`tests/fdi_measure.rs`); these tests accept on
//! seeds 1 and up.

mod fdi_common;

use fdi_common::{fly, stats, Outcome, Setup};
use octoftc::fdi::{DetectionKind, FaultClass};
use octoftc_mission::Scenario;
use octoftc_sim::{Fault, MotorFailure};

/// Acceptance seeds (apart from the tuning seeds 1001+).
const SEEDS: std::ops::RangeInclusive<u64> = 1..=8;
const FAIL_AT_S: f64 = 12.0;
const MOTOR: usize = 6;

fn fail(seed: u64, failure: MotorFailure) -> Outcome {
    fly(&Setup::hover(seed, 15.0).with_fault(
        FAIL_AT_S,
        Fault::MotorFailure {
            motor: MOTOR,
            failure,
        },
    ))
}

/// Latency of the failure decision on `MOTOR`, asserting that no other motor was declared.
fn latency(o: &Outcome, seed: u64) -> f64 {
    let failed: Vec<_> = o
        .detections
        .iter()
        .filter(|d| d.kind == DetectionKind::Failed)
        .collect();
    assert!(
        failed.iter().all(|d| d.motor == MOTOR),
        "seed {seed}: a healthy motor declared failed: {failed:?}"
    );
    let d = failed
        .first()
        .unwrap_or_else(|| panic!("seed {seed}: the failure was missed: {:?}", o.detections));
    d.time_s - FAIL_AT_S
}

#[test]
fn a_lost_propeller_is_declared_a_thrust_loss() {
    let mut prop_loss = 0;
    for seed in SEEDS {
        let o = fail(seed, MotorFailure::PropLoss);
        // The first thrust-loss decision: on the motor, soon, leaving at most a quarter of its
        // thrust (a partial verdict whose share settled just under the complete one, from
        // the plant's coaxial losses the detector does not know, is still one; read with the
        // levels' coaxial efficiencies, such a share leaves an upper rotor a few hundredths
        // more than the fit's linear reading: seed 7, 0.175 -> 0.211).
        let d = o
            .detections
            .iter()
            .find(|d| matches!(d.kind, DetectionKind::Failed | DetectionKind::Partial))
            .unwrap_or_else(|| panic!("seed {seed}: missed: {:?}", o.detections));
        assert_eq!(d.motor, MOTOR, "seed {seed}: {d:?}");
        assert!(d.time_s - FAIL_AT_S <= 0.25, "seed {seed}: {d:?}");
        assert!(d.effectiveness <= 0.25, "seed {seed}: {d:?}");
        assert!(d.evidence.torque_missing, "seed {seed}: {d:?}");
        prop_loss += usize::from(matches!(
            d.class,
            FaultClass::PropLoss | FaultClass::Partial
        ));
    }
    // The rotor still turns as commanded: the class says the propeller is gone (or, for
    // the partial verdict, damaged).
    assert!(
        prop_loss >= SEEDS.count() - 1,
        "{prop_loss} of {}",
        SEEDS.count()
    );
}

#[test]
fn a_braked_motor_is_declared_within_a_tenth_of_a_second() {
    let mut l: Vec<f64> = SEEDS
        .map(|seed| latency(&fail(seed, MotorFailure::Brake), seed))
        .collect();
    let (median, _, max) = stats(&mut l);
    assert!(median <= 0.1, "median {median:.3} s, max {max:.3} s");
}

#[test]
fn a_seized_motor_is_declared_within_a_tenth_of_a_second() {
    let mut l: Vec<f64> = SEEDS
        .map(|seed| latency(&fail(seed, MotorFailure::Seize), seed))
        .collect();
    let (median, _, max) = stats(&mut l);
    assert!(median <= 0.1, "median {median:.3} s, max {max:.3} s");
}

#[test]
fn a_stopped_motor_is_declared_within_a_quarter_second() {
    let mut classes = Vec::new();
    let mut l: Vec<f64> = SEEDS
        .map(|seed| {
            let o = fail(seed, MotorFailure::Stop);
            classes.push(o.detections[0].class);
            latency(&o, seed)
        })
        .collect();
    let (median, _, max) = stats(&mut l);
    assert!(median <= 0.25, "median {median:.3} s, max {max:.3} s");
    assert!(
        classes.iter().all(|c| *c == FaultClass::RotorStopped),
        "{classes:?}"
    );
}

#[test]
fn a_dead_current_sensor_is_not_a_motor_failure() {
    for seed in SEEDS.take(4) {
        let o = fly(&Setup::hover(seed, 16.0)
            .with_fault(FAIL_AT_S, Fault::CurrentSensorZero { motor: MOTOR }));
        assert!(
            o.detections.iter().all(|d| d.kind != DetectionKind::Failed),
            "seed {seed}: {:?}",
            o.detections
        );
        let d = o
            .detections
            .iter()
            .find(|d| d.kind == DetectionKind::CurrentSensorFault)
            .unwrap_or_else(|| panic!("seed {seed}: not reported: {:?}", o.detections));
        assert_eq!((d.motor, d.class), (MOTOR, FaultClass::CurrentSensorFault));
        assert!(
            d.evidence.current_low && !d.evidence.torque_missing,
            "{d:?}"
        );
    }
}

#[test]
fn a_stuck_rpm_sensor_is_not_a_motor_failure() {
    for seed in SEEDS.take(4) {
        let mut s =
            Setup::hover(seed, 30.0).with_fault(FAIL_AT_S, Fault::RpmSensorStuck { motor: MOTOR });
        // The square moves the commands away from the stuck reading.
        s.scenario = Scenario::Square;
        let o = fly(&s);
        assert!(
            o.detections
                .iter()
                .all(|d| d.kind != DetectionKind::Failed && d.kind != DetectionKind::Partial),
            "seed {seed}: {:?}",
            o.detections
        );
        assert!(
            o.detections
                .iter()
                .all(|d| d.kind == DetectionKind::RpmSensorFault && d.motor == MOTOR),
            "seed {seed}: {:?}",
            o.detections
        );
    }
}

#[test]
fn lost_telemetry_is_reported_and_a_later_thrust_loss_is_still_found_from_the_body() {
    for seed in SEEDS.take(4) {
        let o = fly(&Setup::hover(seed, 17.0)
            .with_fault(FAIL_AT_S, Fault::EscTelemetryLost { motor: MOTOR })
            .with_fault(
                14.0,
                Fault::MotorFailure {
                    motor: MOTOR,
                    failure: MotorFailure::PropLoss,
                },
            ));
        let kinds: Vec<_> = o.detections.iter().map(|d| (d.motor, d.kind)).collect();
        assert_eq!(
            kinds,
            [
                (MOTOR, DetectionKind::TelemetryLost),
                (MOTOR, DetectionKind::Failed)
            ],
            "seed {seed}: {:?}",
            o.detections
        );
        let lost = &o.detections[0];
        assert!(lost.time_s - FAIL_AT_S <= 0.15, "{lost:?}");
        let failed = &o.detections[1];
        assert_eq!(failed.class, FaultClass::ThrustLoss);
        assert!(failed.evidence.telemetry_stale && failed.evidence.torque_missing);
        assert!(failed.time_s - 14.0 <= 0.25, "{failed:?}");
    }
}

#[test]
fn fault_free_gusty_flights_bring_no_decision() {
    for seed in 1..=10 {
        for scenario in Scenario::ALL {
            let mut s = Setup::hover(seed, 50.0);
            s.scenario = scenario;
            let o = fly(&s);
            assert!(
                o.detections.is_empty(),
                "seed {seed} {scenario:?}: {:?}",
                o.detections
            );
        }
    }
}

/// Seeds of the successive-failure test: apart from the tuning seeds (1001 on) and from the
/// campaign's acceptance seeds (1-100), so the fix it checks was not chosen on them.
const SEQUENCE_SEEDS: std::ops::RangeInclusive<u64> = 201..=204;

/// The paper's four top motors, 1-based, and when each fails, s.
const PAPER_SEQUENCE: [(usize, f64); 4] = [(6, 18.28), (2, 25.8), (4, 32.8), (8, 40.8)];

#[test]
fn the_papers_four_top_motor_losses_are_each_declared_once_and_no_healthy_motor_is() {
    // Braking and seizing motors are where the controller's answer (a command chattering
    // between 0 and full speed on the motors left) used to be taken for further failures.
    for failure in [MotorFailure::Brake, MotorFailure::Seize, MotorFailure::Stop] {
        for seed in SEQUENCE_SEEDS {
            let mut s = Setup::hover(seed, 45.0);
            for (motor, t) in PAPER_SEQUENCE {
                s = s.with_fault(t, Fault::MotorFailure { motor, failure });
            }
            let o = fly(&s);
            let failed: Vec<_> = o
                .detections
                .iter()
                .filter(|d| d.kind != DetectionKind::TelemetryLost)
                .map(|d| (d.motor, d.kind, d.time_s))
                .collect();
            assert_eq!(
                failed.len(),
                PAPER_SEQUENCE.len(),
                "{failure:?} seed {seed}: {failed:?}"
            );
            for ((motor, t), (m, kind, at)) in PAPER_SEQUENCE.iter().zip(&failed) {
                assert_eq!(
                    (*m, *kind),
                    (*motor, DetectionKind::Failed),
                    "{failure:?} seed {seed}: {failed:?}"
                );
                assert!(
                    (*t..*t + 0.5).contains(at),
                    "{failure:?} seed {seed}: motor {m} declared at {at} s: {failed:?}"
                );
            }
        }
    }
}

#[test]
fn lost_propellers_are_declared_and_a_partner_blamed_first_is_handed_back_within_a_quarter_second()
{
    // Which rotor of a coaxial pair lost its propeller only yaw tells at first (rpm is as
    // commanded, the current sensor lags 0.31 s); when yaw points at the partner, the lost
    // propeller's current gives it away once it falls under 60 % of what it should draw.
    let airframe = octoftc_hal::Airframe::paper();
    for seed in 301..=340 {
        let mut s = Setup::hover(seed, 50.0);
        for (motor, t) in PAPER_SEQUENCE {
            s = s.with_fault(
                t,
                Fault::MotorFailure {
                    motor,
                    failure: MotorFailure::PropLoss,
                },
            );
        }
        let o = fly(&s);
        assert!(!o.crashed && o.max_error_m < 1.0, "seed {seed}: {o:?}");
        let failed: Vec<_> = o
            .detections
            .iter()
            .filter(|d| d.kind == DetectionKind::Failed)
            .collect();
        // The first three losses are declared within 0.75 s. (After them the allocator all
        // but idles the last top rotor, to balance yaw: losing its propeller then loses no
        // thrust, and there is nothing to see until it is asked for some. The third may be
        // chattering near idle too, asked for a few tenths of a newton, when it is lost: it is
        // declared once it is asked for a real share, on seed 315 0.56 s after.)
        for (motor, t) in &PAPER_SEQUENCE[..3] {
            assert!(
                failed
                    .iter()
                    .any(|d| d.motor == *motor && (*t..*t + 0.75).contains(&d.time_s)),
                "seed {seed}: motor {motor} not declared within 0.75 s: {failed:?}"
            );
        }
        for d in failed
            .iter()
            .filter(|d| !PAPER_SEQUENCE.iter().any(|p| p.0 == d.motor))
        {
            // A healthy rotor declared: its partner must take the decision over, soon.
            let partner = airframe.pair_of(d.motor - 1) + 1;
            let back = failed
                .iter()
                .find(|b| b.motor == partner && b.time_s > d.time_s && b.time_s - d.time_s <= 0.25);
            assert!(
                back.is_some(),
                "seed {seed}: {d:?} never handed back: {failed:?}"
            );
        }
    }
}

#[test]
fn three_lost_propellers_leave_their_healthy_partners_flying() {
    // While a rotor that lost its propeller spins up (its load gone) the reaction of its
    // acceleration masks the drag the yaw misses, and the yaw alone can point at the partner.
    // The two rotors' own signals tell them apart: the unloaded one turns above its model and
    // draws less current, the partner draws what it should. At the end of each flight the
    // declared set is the lost one.
    for seed in 341..=360 {
        let mut s = Setup::hover(seed, 40.0);
        for (motor, t) in &PAPER_SEQUENCE[..3] {
            s = s.with_fault(
                *t,
                Fault::MotorFailure {
                    motor: *motor,
                    failure: MotorFailure::PropLoss,
                },
            );
        }
        let o = fly(&s);
        assert!(!o.crashed, "seed {seed}");
        let mut lost: Vec<usize> = o.final_failed.clone();
        lost.sort_unstable();
        let mut truth: Vec<usize> = PAPER_SEQUENCE[..3].iter().map(|p| p.0).collect();
        truth.sort_unstable();
        assert_eq!(lost, truth, "seed {seed}: {:?}", o.detections);
    }
}

#[test]
fn top_rotors_left_chattering_near_idle_after_two_failures_are_not_declared() {
    // After two top losses the saturated controller chatters the commands of the top rotors
    // left near idle: their small forces leave torque residuals that are a large share of
    // what they are asked for, and the ESC's unsigned current reads 0 while they regenerate
    // and for a sensor time constant after. Neither is a thrust loss.
    let mut healthy = Vec::new();
    for failure in [MotorFailure::Brake, MotorFailure::Seize] {
        for seed in 521..=535 {
            let mut s = Setup::hover(seed, 30.0);
            for (motor, t) in &PAPER_SEQUENCE[..2] {
                s = s.with_fault(
                    *t,
                    Fault::MotorFailure {
                        motor: *motor,
                        failure,
                    },
                );
            }
            let o = fly(&s);
            assert!(!o.crashed, "{failure:?} seed {seed}");
            healthy.extend(
                o.detections
                    .iter()
                    .filter(|d| d.kind == DetectionKind::Failed)
                    .filter(|d| !PAPER_SEQUENCE[..2].iter().any(|p| p.0 == d.motor))
                    .map(|d| (failure, seed, d.motor, d.time_s)),
            );
        }
    }
    assert!(healthy.is_empty(), "healthy motors declared: {healthy:?}");
}
