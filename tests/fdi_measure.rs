//! Measurements of the fused FDI over many seeds (not assertions): run with
//! `cargo test --release --test fdi_measure -- --ignored --nocapture`.
//! Tuning seeds are 1001 and up; the behaviour tests (`fdi_fused.rs`) accept on seeds 1-N.

mod fdi_common;

use fdi_common::{fly, stats, Setup};
use octoftc::fdi::DetectionKind;
use octoftc_sim::{Fault, MotorFailure};

fn seeds() -> std::ops::Range<u64> {
    let from: u64 = std::env::var("FDI_SEEDS_FROM")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1001);
    let n: u64 = std::env::var("FDI_SEEDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    from..from + n
}

#[test]
#[ignore]
fn measure_latencies_per_class() {
    let classes: [(&str, Fault); 4] = [
        (
            "stop",
            Fault::MotorFailure {
                motor: 6,
                failure: MotorFailure::Stop,
            },
        ),
        (
            "brake",
            Fault::MotorFailure {
                motor: 6,
                failure: MotorFailure::Brake,
            },
        ),
        (
            "seize",
            Fault::MotorFailure {
                motor: 6,
                failure: MotorFailure::Seize,
            },
        ),
        (
            "prop_loss",
            Fault::MotorFailure {
                motor: 6,
                failure: MotorFailure::PropLoss,
            },
        ),
    ];
    for (name, fault) in classes {
        let mut lat = Vec::new();
        let mut misses = 0;
        let mut wrong = 0;
        for seed in seeds() {
            let o = fly(&Setup::hover(seed, 16.0).with_fault(12.0, fault));
            let failed: Vec<_> = o
                .detections
                .iter()
                .filter(|d| d.kind == DetectionKind::Failed)
                .collect();
            wrong += failed.iter().filter(|d| d.motor != 6).count();
            match failed.iter().find(|d| d.motor == 6) {
                Some(d) => lat.push(d.time_s - 12.0),
                None => misses += 1,
            }
            for d in &o.detections {
                println!(
                    "  {name} seed {seed}: {:?} m{} {:?} at {:.3} ev {:?}",
                    d.kind,
                    d.motor,
                    d.class,
                    d.time_s - 12.0,
                    d.evidence
                );
            }
        }
        let (m, p, x) = stats(&mut lat);
        println!("{name}: median {m:.3} p95 {p:.3} max {x:.3} over {} detected, {misses} missed, {wrong} healthy declared failed", lat.len());
    }
}

#[test]
#[ignore]
fn measure_false_alarms() {
    let mut seconds = 0.0;
    let mut alarms = 0;
    let mut peaks = Vec::new();
    for seed in seeds() {
        for scenario in octoftc_mission::Scenario::ALL {
            let mut s = Setup::hover(seed, 50.0);
            s.scenario = scenario;
            let o = fly(&s);
            seconds += 49.0;
            peaks.push(o.peak_share);
            for d in &o.detections {
                alarms += 1;
                println!(
                    "  seed {seed} {scenario:?}: {:?} m{} {:?} at {:.3} ev {:?}",
                    d.kind, d.motor, d.class, d.time_s, d.evidence
                );
            }
        }
    }
    let (m, p, x) = stats(&mut peaks);
    println!("false alarms: {alarms} over {seconds} flight-seconds; peak missing share per flight: median {m:.3} p95 {p:.3} max {x:.3}");
}

#[test]
#[ignore]
fn measure_partial_losses() {
    for l in [0.3, 0.5, 0.7] {
        let mut est = Vec::new();
        let mut wrong = 0;
        for seed in seeds() {
            let o = fly(&Setup::hover(seed, 16.0).with_fault(
                12.0,
                Fault::MotorFailure {
                    motor: 6,
                    failure: MotorFailure::Partial { effectiveness: l },
                },
            ));
            wrong += o.detections.iter().filter(|d| d.motor != 6).count();
            for d in &o.detections {
                println!(
                    "  l {l} seed {seed}: {:?} m{} {:?} at {:.3} eff {:.2} arm {:.2}",
                    d.kind,
                    d.motor,
                    d.class,
                    d.time_s - 12.0,
                    d.effectiveness,
                    d.evidence.torque_missing_ratio
                );
            }
            if let Some(d) = o.detections.iter().rfind(|d| d.motor == 6) {
                est.push(if d.kind == DetectionKind::Failed {
                    0.0
                } else {
                    d.effectiveness
                });
            }
        }
        let n = est.len();
        let (m, _, _) = stats(&mut est);
        println!("partial {l}: {n} detected, median declared effectiveness {m:.2}, {wrong} decisions on other motors");
    }
}
