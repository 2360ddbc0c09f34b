//! The flight core against the acceptance: every strategy flies the paper's four
//! successive top-motor failures in both scenarios, with both FDI modes, on seeds 1-10; the FDI
//! detects each complete failure about half a second after it and never blames a healthy motor.
//! Flights run in lockstep simulation, two at a time (one per core).

mod common;

use common::paper_flight;
use octoftc::config::Config;
use octoftc::fdi::{DetectionKind, FdiMode};
use octoftc::flight::{fly, fly_for, FlightReport, FlightSpec};
use octoftc::ftc::StrategyKind;
use octoftc_mission::Scenario;

/// Bounds of the issue over 17-45 s.
const MAX_EZ_M: f64 = 0.25;
const MAX_EXY_M: f64 = 0.40;
const HOVER_RMS_M: f64 = 0.05;
const DETECTION_WITHIN_S: f64 = 0.6;

/// Flies the specs on two threads, in order.
fn fly_all(specs: Vec<FlightSpec>, duration_s: Option<f64>) -> Vec<FlightReport> {
    let config = Config::paper();
    let threads = 2;
    let chunks: Vec<Vec<(usize, FlightSpec)>> = (0..threads)
        .map(|k| {
            specs
                .iter()
                .cloned()
                .enumerate()
                .filter(|(i, _)| i % threads == k)
                .collect()
        })
        .collect();
    let mut out: Vec<(usize, FlightReport)> = std::thread::scope(|s| {
        let handles: Vec<_> = chunks
            .into_iter()
            .map(|chunk| {
                let config = &config;
                s.spawn(move || {
                    chunk
                        .into_iter()
                        .map(|(i, sp)| {
                            let f = match duration_s {
                                Some(d) => fly_for(config, &sp, d),
                                None => fly(config, &sp),
                            };
                            (i, f.unwrap().report)
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap())
            .collect()
    });
    out.sort_by_key(|(i, _)| *i);
    out.into_iter().map(|(_, r)| r).collect()
}

fn describe(r: &FlightReport) -> String {
    format!(
        "{} {} {:?} seed {}: survived {} max ex {:.3} ey {:.3} ez {:.3}",
        r.scenario, r.strategy, r.fdi, r.seed, r.survived, r.max.ex, r.max.ey, r.max.ez
    )
}

fn survives_the_papers_failures(strategy: StrategyKind) {
    let mut specs = Vec::new();
    for scenario in Scenario::ALL {
        for fdi in [FdiMode::Paper, FdiMode::Current] {
            for seed in 1..=10 {
                specs.push(paper_flight(scenario, strategy, fdi, seed, "paper"));
            }
        }
    }
    for r in fly_all(specs, None) {
        assert!(r.survived, "{}", describe(&r));
        assert!(r.max.ez <= MAX_EZ_M, "{}", describe(&r));
        assert!(
            r.max.ex <= MAX_EXY_M && r.max.ey <= MAX_EXY_M,
            "{}",
            describe(&r)
        );
    }
}

#[test]
fn stsmc_flies_both_scenarios_through_the_four_top_failures_on_seeds_1_to_10() {
    survives_the_papers_failures(StrategyKind::Stsmc);
}

#[test]
fn multiplexing_flies_both_scenarios_through_the_four_top_failures_on_seeds_1_to_10() {
    survives_the_papers_failures(StrategyKind::Multiplexing);
}

#[test]
fn adaptive_flies_both_scenarios_through_the_four_top_failures_on_seeds_1_to_10() {
    survives_the_papers_failures(StrategyKind::Adaptive);
}

#[test]
fn without_failures_all_three_hold_hover_within_5_cm_rms() {
    let specs = StrategyKind::ALL
        .iter()
        .map(|&s| paper_flight(Scenario::Hover, s, FdiMode::Current, 1, "none"))
        .collect();
    for r in fly_all(specs, None) {
        assert!(r.survived, "{}", describe(&r));
        let worst = r.rms.ex.max(r.rms.ey).max(r.rms.ez);
        assert!(worst < HOVER_RMS_M, "{}: rms {:?}", describe(&r), r.rms);
        assert!(r.detections.is_empty(), "{:?}", r.detections);
    }
}

/// The paper's FDI threshold (80 % drop) on the simulated current sensor puts the decision at
/// about the paper's 0.5 s, for the strategies that act on it.
#[test]
fn current_fdi_detects_each_top_failure_within_0_6_s_and_never_blames_a_healthy_motor() {
    let mut specs = Vec::new();
    for seed in 1..=100 {
        specs.push(paper_flight(
            Scenario::Hover,
            StrategyKind::Stsmc,
            FdiMode::Current,
            seed,
            "paper",
        ));
    }
    let failed = [6, 2, 4, 8];
    let injected = [18.28, 25.8, 32.8, 40.8];
    // The first failure, from a healthy hover, is where the sensor model alone sets the time;
    // later ones come sooner when the controller pushes the failing motor harder.
    let mut first = Vec::new();
    for r in fly_all(specs, None) {
        for d in &r.detections {
            assert!(
                failed.contains(&d.motor),
                "seed {}: healthy motor {} declared {:?}",
                r.seed,
                d.motor,
                d.kind
            );
        }
        for (m, t) in failed.iter().zip(injected) {
            let d = r
                .detections
                .iter()
                .find(|d| d.motor == *m && d.kind == DetectionKind::Failed)
                .unwrap_or_else(|| panic!("seed {}: motor {m} never detected", r.seed));
            let latency = d.detected_at_s - t;
            assert!(
                (0.0..=DETECTION_WITHIN_S).contains(&latency),
                "seed {}: motor {m} after {latency:.3} s",
                r.seed
            );
            if *m == 6 {
                first.push(latency);
            }
        }
    }
    let mean = first.iter().sum::<f64>() / first.len() as f64;
    // The sensor's lag alone puts an 80 % drop 0.5 s after a stop from a steady current; the
    // controller raising the failing motor's command (its expected current, acceleration
    // included) brings the crossing forward by a few tens of ms.
    assert!(
        (0.38..0.55).contains(&mean),
        "first-failure latency {mean:.3} s is not about the paper's 0.5 s"
    );
}

#[test]
fn a_hundred_fault_free_60_s_flights_with_noise_raise_no_detection() {
    let specs = (1..=100)
        .map(|seed| {
            paper_flight(
                if seed % 2 == 0 {
                    Scenario::Square
                } else {
                    Scenario::Hover
                },
                StrategyKind::Stsmc,
                FdiMode::Current,
                seed,
                "none",
            )
        })
        .collect();
    for r in fly_all(specs, Some(60.0)) {
        assert!(
            r.detections.is_empty(),
            "seed {}: {:?}",
            r.seed,
            r.detections
        );
    }
}
