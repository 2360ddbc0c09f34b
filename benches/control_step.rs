//! Cost of one control step of each strategy (estimator + position loop + SMC + FTC +
//! allocation + FDI), healthy and after the paper's four failures, and of a whole 50 s flight
//! in lockstep simulation. The physics step has its own bench in `sim/benches`.
//!
//! The control step is measured in closed loop: the simulator keeps flying the vehicle
//! between steps (untimed), so the controller sees what it sees in flight.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use octoftc::config::Config;
use octoftc::fdi::{FdiMode, ScheduledFault};
use octoftc::flight::{fly, parse_failures, FlightController, FlightSpec, Measurements};
use octoftc::ftc::StrategyKind;
use octoftc_hal::{EscTelemetry, Imu, MotorOutputs, PositionSource};
use octoftc_mission::{MissionFollower, Scenario};
use octoftc_sim::Simulator;
use std::time::{Duration, Instant};

/// A hover flight in lockstep, steppable one control period at a time.
struct ClosedLoop {
    sim: Simulator,
    ctl: FlightController,
    follower: MissionFollower,
    k: u64,
}

impl ClosedLoop {
    fn new(strategy: StrategyKind, failures: &str) -> Self {
        let config = Config::paper();
        let failures = parse_failures(failures, &config).unwrap();
        let mut sim = Simulator::new(config.airframe.clone(), config.sim.clone(), 1).unwrap();
        let mut schedule = Vec::new();
        for f in &failures {
            sim.injector_mut()
                .schedule(octoftc_sim::FailureEvent {
                    time_s: f.time_s,
                    fault: f.fault(),
                })
                .unwrap();
            schedule.push(ScheduledFault {
                motor: f.motor,
                injected_at_s: f.time_s,
                effectiveness: f.effectiveness(),
            });
        }
        let ctl = FlightController::new(&config, strategy, FdiMode::Paper, schedule);
        let follower = MissionFollower::new(Scenario::Hover.plan(config.trajectory), [0.0; 3]);
        Self {
            sim,
            ctl,
            follower,
            k: 0,
        }
    }

    /// One period; returns the time spent in the controller alone.
    fn step(&mut self) -> Duration {
        let t = self.k as f64 * self.ctl.period_s();
        self.k += 1;
        self.sim.step_to(t);
        let m = Measurements {
            imu: self.sim.read_imu().unwrap_or_default(),
            position: self.sim.read_position().unwrap_or(None),
            esc: self.sim.read_esc().unwrap_or_default(),
        };
        let (p, v) = self.ctl.estimate();
        let r = self.follower.update(t, p, v);
        let start = Instant::now();
        let out = self.ctl.step(t, black_box(&m), &r, 0.0, t >= 1.0);
        let spent = start.elapsed();
        self.sim.set_speeds(&black_box(out.command)).unwrap();
        spent
    }
}

fn control_steps(c: &mut Criterion) {
    for strategy in StrategyKind::ALL {
        for (label, failures) in [("healthy", "none"), ("four_failures", "paper")] {
            let mut cl = ClosedLoop::new(strategy, failures);
            while cl.k as f64 * cl.ctl.period_s() < 45.0 {
                cl.step();
            }
            c.bench_function(&format!("control_step/{strategy}/{label}"), |b| {
                b.iter_custom(|iters| (0..iters).map(|_| cl.step()).sum())
            });
        }
    }
}

fn whole_flight(c: &mut Criterion) {
    let config = Config::paper();
    let mut group = c.benchmark_group("flight_50s");
    group.sample_size(10);
    for strategy in StrategyKind::ALL {
        let spec = FlightSpec {
            scenario: Scenario::Square,
            strategy,
            seed: 1,
            fdi: FdiMode::Current,
            world: octoftc_sim::World::Paper,
            failures: parse_failures("paper", &config).unwrap(),
            trace_every: 0,
        };
        group.bench_function(strategy.name(), |b| {
            b.iter(|| black_box(fly(&config, &spec).unwrap().report.survived))
        });
    }
    group.finish();
}

/// The health assessment (exact LPs) a strategy runs on each FDI decision.
fn health_assessment(c: &mut Criterion) {
    use octoftc::allocation::{Allocator, Vector8};
    use octoftc::ftc::HealthAssessor;
    let a = octoftc_hal::Airframe::paper();
    let assessor = HealthAssessor::new(&a, Allocator::new(&a, Default::default()));
    for (label, failed) in [
        ("one_failure", &[6][..]),
        ("four_failures", &[6, 2, 4, 8][..]),
    ] {
        let mut eff = Vector8::repeat(1.0);
        for m in failed {
            eff[m - 1] = 0.0;
        }
        c.bench_function(&format!("health_assessment/{label}"), |b| {
            b.iter(|| black_box(assessor.assess(black_box(&eff))))
        });
    }
}

criterion_group!(benches, control_steps, whole_flight, health_assessment);
criterion_main!(benches);
